"""Independent references for the cost Hessians (Lxx, Lxu, Luu) of every node type.

The nodes use the Gauss–Newton Hessian: for a cost sum ℓ = Σₜ wₜ aₜ(rₜ(x, u)),
    H_GN = Σₜ wₜ [Rx Ru]ᵀ ∂²aₜ/∂r² [Rx Ru]          (thesis §2.3; Crocoddyl's convention)
Here [Rx Ru] are finite-difference Jacobians of each term's residual value (read back through
`cost_residual_data` after the model's own calc, so no analytic Rx/Ru is reused) and ∂²a/∂r² is the
activation's Arr (checked against finite differences of Ar in test_core_derivatives).

Integrated nodes propagate it through the integrator with the same (exact) Gauss–Newton definition:
    Euler: H = dt · H_GN(x, u)
    RK4:   H = Σᵢ (wᵢ dt/6) Ȳᵢᵀ H_GN(yᵢ, u) Ȳᵢ,   Ȳᵢ = [[∂yᵢ/∂x, ∂yᵢ/∂u], [0, I]]
with the stage points yᵢ = x ⊕ cᵢ dt kᵢ₋₁ rebuilt here from the differential model (c = 0, ½, ½, 1;
w = 1, 2, 2, 1; a free flyer's third stage and step add RKMK4's brackets dt²/8 [k₁, k₂] and
dt²/12 [k₁, k₄], Pinocchio's se(3) cross product) and ∂yᵢ/∂(x, u) by finite differences of that
chain (the stage chain rule).
"""
import numpy as np
import pinocchio as pin

import locomo
from fd import jacobian_u, jacobian_x

RK4_POINTS = (0.0, 0.5, 0.5, 1.0)
RK4_WEIGHTS = (1.0, 2.0, 2.0, 1.0)


def _jacobians(fun, state, x, u, eps):
    """[∂f/∂x, ∂f/∂u] of a vector function f(x, u); x on the manifold, u Euclidean."""
    Jx = jacobian_x(lambda xx: fun(xx, u), state, x, eps)
    Ju = jacobian_u(lambda uu: fun(x, uu), u, eps) if len(u) else np.zeros((Jx.shape[0], 0))
    return np.hstack([Jx, Ju])


def gauss_newton(costs, evaluate, state, x, u, eps=1e-6):
    """H_GN (ndx+nu square) of a cost sum whose data `evaluate(x, u)` returns after a calc."""
    names = [n for n in costs.names if costs[n].active]

    def residuals(xx, uu):
        d = evaluate(xx, uu)
        return np.concatenate([locomo.cost_residual_data(costs, d, n).r for n in names] + [np.zeros(0)])

    r0 = residuals(x, u)
    J = _jacobians(residuals, state, x, u, eps)
    H = np.zeros((J.shape[1], J.shape[1]))
    row = 0
    for n in names:
        term = costs[n]
        nr = term.residual.nr
        r, Jr = r0[row:row + nr], J[row:row + nr]
        row += nr
        ad = term.activation.createData()
        term.activation.calc(ad, r)
        term.activation.calcDiff(ad, r)
        H += term.weight * Jr.T @ ad.Arr @ Jr
    return H


def differential_gauss_newton(dmodel, x, u=None, eps=1e-6):
    """H_GN of a differential model's costs at (x, u); terminal (u = None) evaluates at u = 0."""
    terminal = u is None
    uu0 = np.zeros(dmodel.nu) if terminal else u

    def evaluate(xx, uu):
        d = dmodel.createData()
        if terminal:
            dmodel.calc(d, xx)
        else:
            dmodel.calc(d, xx, uu)
        return d.costs

    if terminal:  # no dependence on u: differentiate in x only
        H = gauss_newton(dmodel.costs, lambda xx, _: evaluate(xx, uu0), dmodel.state, x, np.zeros(0), eps)
        return H
    return gauss_newton(dmodel.costs, evaluate, dmodel.state, x, uu0, eps)


def impulse_gauss_newton(model, x, eps=1e-6):
    """H_GN (ndx square) of an impulse node's costs, evaluated at the pre-impulse state x."""
    def evaluate(xx, _):
        d = model.createData()
        model.calc(d, xx)
        return d.costs

    return gauss_newton(model.costs, evaluate, model.state, x, np.zeros(0), eps)


def _bracket(state, a, b):
    """[a, b] of two state tangents' configuration parts: the root free flyer's se(3) cross product."""
    out = np.zeros(state.ndx)
    robot = getattr(state, "robot", None)
    if robot is not None and robot.floating_base:
        out[:6] = pin.Motion(a[:6]).cross(pin.Motion(b[:6])).vector
    return out


def rk4_stages(dmodel, x, u, dt):
    """The stage points y₀..y₃ of RK4 on the tangent bundle and the next state
    x ⊕ (dt/6 Σ wᵢ kᵢ + dt²/12 [k₁, k₄])."""
    state = dmodel.state
    nq = state.nq
    ys, ks = [], []
    for i, c in enumerate(RK4_POINTS):
        if i == 0:
            y = x.copy()
        else:
            step = c * dt * ks[-1] + (dt * dt / 8 * _bracket(state, ks[0], ks[1]) if i == 2 else 0.0)
            y = state.integrate(x, step)
        d = dmodel.createData()
        dmodel.calc(d, y, u)
        ys.append(y)
        ks.append(np.concatenate([y[nq:], d.xout]))
    step = dt / 6.0 * sum(w * k for w, k in zip(RK4_WEIGHTS, ks)) + dt * dt / 12 * _bracket(state, ks[0], ks[3])
    return ys, state.integrate(x, step)


def rk4_stage_jacobians(dmodel, x, u, dt, eps=1e-6):
    """[∂yᵢ/∂x, ∂yᵢ/∂u] (ndx × (ndx+nu)) for each stage, by finite differences of the stage chain."""
    state = dmodel.state
    y0, _ = rk4_stages(dmodel, x, u, dt)

    def stacked(xx, uu):
        ys, _ = rk4_stages(dmodel, xx, uu, dt)
        return np.concatenate([state.diff(a, b) for a, b in zip(y0, ys)])

    J = _jacobians(stacked, state, x, u, eps)
    n = state.ndx
    return [J[i * n:(i + 1) * n] for i in range(4)]


def integrated_gauss_newton(model, x, u=None, eps=1e-6, parts=False):
    """H (ndx+nu square; ndx square for a terminal node) of an Euler or RK4 node, by the definitions
    of the module docstring. parts=True also returns the RK4 stage pieces (Ȳᵢ, H_GN(yᵢ), weights)."""
    dmodel, dt = model.differential, model.dt
    if u is None:  # terminal: both integrators take the differential model's cost at x
        return differential_gauss_newton(dmodel, x, None, eps)
    if isinstance(model, locomo.IntegratedActionModelEuler):
        return dt * differential_gauss_newton(dmodel, x, u, eps)
    assert isinstance(model, locomo.IntegratedActionModelRK4), type(model)
    n, nu = model.state.ndx, model.nu
    ys, _ = rk4_stages(dmodel, x, u, dt)
    H = np.zeros((n + nu, n + nu))
    pieces = []
    for w, y, Y in zip(RK4_WEIGHTS, ys, rk4_stage_jacobians(dmodel, x, u, dt, eps)):
        Ybar = np.vstack([Y, np.hstack([np.zeros((nu, n)), np.eye(nu)])])
        Hs = differential_gauss_newton(dmodel, y, u, eps)
        H += (w * dt / 6.0) * Ybar.T @ Hs @ Ybar
        pieces.append((Ybar, Hs, w * dt / 6.0))
    return (H, pieces) if parts else H


def blocks(H, ndx):
    """(Lxx, Lxu, Luu) of a stacked Hessian."""
    return H[:ndx, :ndx], H[:ndx, ndx:], H[ndx:, ndx:]


def node_hessian(data, terminal=False):
    """The node's own stacked Hessian [[Lxx, Lxu], [Lxuᵀ, Luu]] (Lxx alone for a terminal node)."""
    if terminal:
        return np.array(data.Lxx)
    return np.block([[data.Lxx, data.Lxu], [np.array(data.Lxu).T, data.Luu]])
