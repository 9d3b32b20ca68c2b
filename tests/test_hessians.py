"""Cost Hessians (Lxx, Lxu, Luu) of every node type against an independent reference.

The nodes' Hessians are Gauss–Newton; the reference (tests/support/hessians.py) rebuilds the same
definition from finite-difference Jacobians of each cost term's residual value and the activation's
Arr, propagated through the integrator: dt · H for Euler, Σᵢ (wᵢ dt/6) Ȳᵢᵀ H(yᵢ) Ȳᵢ through RK4's
stages. So a dropped, scaled or transposed term in the cost sum or in an integrator's chain rule fails
here even where it would only slow a solve. Where a model's Hessian is exact (quadratic costs of the
LQR and unicycle models, activations), it is compared with finite differences of its gradient."""
import numpy as np
import pytest

import fd
import hessians as hs
import locomo
from locomo import gaits, robots
from test_core_derivatives import ACTIVATIONS, rich_costs_model
from test_multibody_dynamics import impulse_model
from test_multibody_residuals import aim_costs_near, contact_model, kinematic_residuals, setup

TOL = 1e-6  # observed max relative errors ≤ 7e-8 (central differences, eps = 1e-6)
INTEGRATORS = {"euler": locomo.IntegratedActionModelEuler, "rk4": locomo.IntegratedActionModelRK4}


@pytest.fixture(autouse=True)
def seed():
    np.random.seed(11)


def free_model(name):
    """Free dynamics whose costs hold every kinematic residual, a state and a control cost."""
    _, state, actuation = setup(name)
    costs = locomo.CostSum(state, actuation.nu)
    for kind, res in kinematic_residuals(name).items():
        costs.add(kind, res, 1.0)
    costs.add("state", locomo.ResidualState(state, state.rand(), actuation.nu), 0.5,
              locomo.ActivationWeightedQuadratic(np.random.rand(state.ndx) + 0.1))
    costs.add("control", locomo.ResidualControl(state, np.random.randn(actuation.nu)), 0.1)
    return locomo.DifferentialActionModelFreeFwdDynamics(state, actuation, costs), state, costs


def add_activation_kinds(costs, state, foot):
    """Multibody residuals under non-unit activations: weighted (the stacked rows √(w Arrᵢᵢ) R),
    weighted barrier, and smooth abs (a dense Arr)."""
    nu = costs.nu
    costs.add("weighted_com", locomo.ResidualCoMPosition(state, np.random.randn(3), nu), 0.7,
              locomo.ActivationWeightedQuadratic(np.array([1.0, 2.5, 4.0])))
    costs.add("barrier_foot", locomo.ResidualFrameTranslation(state, foot, np.zeros(3), nu), 2.0,
              locomo.ActivationWeightedQuadraticBarrier(-0.2 * np.ones(3), 0.2 * np.ones(3), np.array([3.0, 1.0, 2.0])))
    costs.add("smooth_momentum", locomo.ResidualCentroidalMomentum(state, np.random.randn(6), nu), 0.3,
              locomo.ActivationSmoothAbs(6))


def differential(kind):
    """(differential model, x, u): cost sums with every residual and activation kind."""
    if kind == "cartpole":
        model = rich_costs_model()
        return model, model.state.rand(), np.random.randn(1)
    build, robot = kind.split("-")
    model, state, costs = (contact_model if build == "contact" else free_model)(robot)
    add_activation_kinds(costs, state, robots.feet(robot)[-1])
    if build == "contact":  # a dense Arr on a residual of both x and u (the cost sum's dense path, Lxu)
        foot = robots.feet(robot)[0]
        costs.add("smooth_force", locomo.ResidualContactForce(state, foot, np.random.randn(6 if robot == "talos" else 3),
                                                              model.nu), 0.4,
                  locomo.ActivationSmoothAbs(6 if robot == "talos" else 3, 0.1))
    x = state.rand()
    aim_costs_near(costs, x)
    return model, x, np.random.randn(model.nu)


DIFFERENTIAL = ["cartpole", "contact-anymal", "contact-talos", "free-anymal"]


def assert_close(analytic, reference, what):
    err = fd.rel_err(analytic, reference)
    assert err < TOL, f"{what}: relative error {err:.2e}"


@pytest.mark.parametrize("kind", DIFFERENTIAL)
def test_differential_gauss_newton(kind):
    """Σ w Rᵀ Arr R of the differential model's cost sum, running and terminal."""
    model, x, u = differential(kind)
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    assert_close(hs.node_hessian(data), hs.differential_gauss_newton(model, x, u), kind)
    if kind.startswith("contact"):
        assert np.abs(data.Lxu).max() > 1e-3  # force costs couple x and u
    model.calc(data, x)
    model.calcDiff(data, x)
    assert_close(data.Lxx, hs.differential_gauss_newton(model, x), kind + " terminal")


@pytest.mark.parametrize("integrator", list(INTEGRATORS))
@pytest.mark.parametrize("kind", DIFFERENTIAL)
def test_integrated_gauss_newton(kind, integrator):
    """Euler and RK4 nodes: Lxx, Lxu, Luu of the node against the Gauss–Newton definition propagated
    through the integrator (for RK4 through each stage's ∂yᵢ/∂(x, u)); terminal nodes too."""
    dmodel, x, u = differential(kind)
    model = INTEGRATORS[integrator](dmodel, 0.05)
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    ref = hs.integrated_gauss_newton(model, x, u)
    for got, want, what in zip(hs.blocks(hs.node_hessian(data), model.state.ndx),
                               hs.blocks(ref, model.state.ndx), ("Lxx", "Lxu", "Luu")):
        assert_close(got, want, f"{kind} {integrator} {what}")
    model.calc(data, x)
    model.calcDiff(data, x)
    assert_close(data.Lxx, hs.integrated_gauss_newton(model, x), f"{kind} {integrator} terminal Lxx")


@pytest.mark.parametrize("robot", ["anymal", "talos"])
def test_rk4_stage_terms_are_exercised(robot):
    """The RK4 reference is sensitive to each term of the stage chain rule at this point: the cross
    terms ℓxuᵀ Yu (in Luu) and Yxᵀ ℓxu (in Lxu) and Yuᵀ ℓxx Yu each change the node's Hessian by
    more than 100 TOL (observed: 2e-2, 1e-1, 2e-4 on ANYmal), so halving any of them fails test_integrated_gauss_newton (the bug that once
    survived the whole suite: half of ℓxuᵀ Yu in Luu)."""
    dmodel, x, u = differential("contact-" + robot)
    model = locomo.IntegratedActionModelRK4(dmodel, 0.05)
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    ref, parts = hs.integrated_gauss_newton(model, x, u, parts=True)
    ys, xnext = hs.rk4_stages(dmodel, x, u, model.dt)
    np.testing.assert_allclose(model.state.diff(xnext, data.xnext), 0.0, atol=1e-12)  # same stages as the node
    n = model.state.ndx
    Lxx, Lxu, Luu = hs.blocks(ref, n)
    cross_uu = sum(w * Hs[:n, n:].T @ Y[:n, n:] for Y, Hs, w in parts)    # ℓxuᵀ Yu
    cross_xu = sum(w * Y[:n, :n].T @ Hs[:n, n:] for Y, Hs, w in parts)    # Yxᵀ ℓxu
    quad_uu = sum(w * Y[:n, n:].T @ Hs[:n, :n] @ Y[:n, n:] for Y, Hs, w in parts)  # Yuᵀ ℓxx Yu
    assert fd.rel_err(Luu - 0.5 * cross_uu, Luu) > 1e2 * TOL
    assert fd.rel_err(Lxu - 0.5 * cross_xu, Lxu) > 1e2 * TOL
    assert fd.rel_err(Luu - 0.5 * quad_uu, Luu) > 1e2 * TOL
    assert fd.rel_err(data.Luu, Luu) < TOL


def impulse_costs(state, foot):
    """A cost sum without control on an impulse node: state, kinematics and the impulse itself."""
    costs = locomo.CostSum(state, 0)
    costs.add("state", locomo.ResidualState(state, state.rand(), 0), 1.0,
              locomo.ActivationWeightedQuadratic(np.random.rand(state.ndx) + 0.1))
    costs.add("com", locomo.ResidualCoMPosition(state, np.random.randn(3), 0), 2.0)
    costs.add("translation", locomo.ResidualFrameTranslation(state, foot, np.random.randn(3), 0), 3.0)
    costs.add("velocity", locomo.ResidualFrameVelocity(state, foot, np.random.randn(6), "world_aligned", 0), 0.5)
    costs.add("momentum", locomo.ResidualCentroidalMomentum(state, np.random.randn(6), 0), 0.2)
    costs.add("smooth", locomo.ResidualCoMPosition(state, np.random.randn(3), 0), 1.0, locomo.ActivationSmoothAbs(3))
    return costs


@pytest.mark.parametrize("robot", ["anymal", "talos"])
def test_impulse_gauss_newton(robot):
    """Impulse nodes: Lxx of the cost sum at the pre-impulse state (no control)."""
    bare, state = impulse_model(robot, costs=False)
    model = locomo.ActionModelImpulseFwdDynamics(state, bare.impulses, impulse_costs(state, robots.feet(robot)[0]))
    x = state.rand()
    data = model.createData()
    model.calc(data, x, np.zeros(0))
    model.calcDiff(data, x, np.zeros(0))
    assert_close(data.Lxx, hs.impulse_gauss_newton(model, x), robot + " impulse")
    assert data.Lxu.shape == (state.ndx, 0) and data.Luu.shape == (0, 0)


def gait_nodes(robot, integrator):
    """One node of each kind in a jump (support, flight, touchdown, terminal) with the gait's costs."""
    builder = (gaits.QuadrupedGait if robot == "anymal" else gaits.BipedGait)(robots.load(robot), integrator=integrator)
    x0 = builder.x_default
    problem = builder.problem(x0, builder.jumping(x0, 0.1, (0.2, 0.0, 0.0) if robot == "anymal" else (0.0, 0.2, 0.0),
                                                 dt=0.02, ground_knots=3, flying_knots=3))
    kinds = {}
    for m in problem.running_models:
        nc = len(m.differential.contacts) if hasattr(m, "differential") else -1
        kinds.setdefault((type(m).__name__, nc), m)
    return builder, x0, list(kinds.values()), problem.terminal_model


@pytest.mark.parametrize("integrator", list(INTEGRATORS))
@pytest.mark.parametrize("robot", ["anymal", "talos"])
def test_gait_node_hessians(robot, integrator):
    """The nodes the gaits build (friction-cone barriers, foot tracking, state and control costs),
    near the standing state with random velocities and controls around the quasi-static torques."""
    builder, x0, nodes, terminal = gait_nodes(robot, integrator)
    state = builder.state
    assert any(isinstance(m, locomo.ActionModelImpulseFwdDynamics) for m in nodes)
    for m in nodes:
        x = state.integrate(x0, 0.1 * np.random.randn(state.ndx))
        data = m.createData()
        if isinstance(m, locomo.ActionModelImpulseFwdDynamics):
            m.calc(data, x)
            m.calcDiff(data, x)
            assert_close(data.Lxx, hs.impulse_gauss_newton(m, x), "touchdown")
            continue
        u = m.quasi_static(data, x) + 5.0 * np.random.randn(m.nu)
        m.calc(data, x, u)
        m.calcDiff(data, x, u)
        assert_close(hs.node_hessian(data), hs.integrated_gauss_newton(m, x, u), type(m).__name__)
    x = state.integrate(x0, 0.1 * np.random.randn(state.ndx))
    data = terminal.createData()
    terminal.calc(data, x)
    terminal.calcDiff(data, x)
    assert_close(data.Lxx, hs.integrated_gauss_newton(terminal, x), "terminal")


# ------------------------------------------------------------------ exact second derivatives
def exact_hessian(model, x, u=None):
    """FD of the analytic gradient (Lx, Lu), itself checked against FD of the cost elsewhere."""
    def grad(xx, uu):
        d = model.createData()
        if uu is None:
            model.calc(d, xx)
            model.calcDiff(d, xx)
            return np.array(d.Lx)
        model.calc(d, xx, uu)
        model.calcDiff(d, xx, uu)
        return np.concatenate([d.Lx, d.Lu])

    Hx = fd.jacobian_x(lambda xx: grad(xx, u), model.state, x)
    if u is None:
        return Hx
    return np.hstack([Hx, fd.jacobian_u(lambda uu: grad(x, uu), u)])


@pytest.mark.parametrize("name", ["lqr", "unicycle", "euler-cartpole"])
def test_exact_hessians(name):
    """Models whose costs are quadratic in (x, u): their Hessian is exact, running and terminal."""
    model = {"lqr": lambda: locomo.ActionModelLQR.random(6, 3, seed=4),
             "unicycle": lambda: locomo.ActionModelUnicycle(0.1, 3.0, 0.7),
             "euler-cartpole": lambda: locomo.IntegratedActionModelEuler(
                 locomo.DifferentialActionModelCartpole.with_default_costs(np.array([0.0, np.pi, 0.0, 0.0]), False),
                 0.05)}[name]()
    for _ in range(3):
        x, u = model.state.rand(), np.random.randn(model.nu)
        data = model.createData()
        model.calc(data, x, u)
        model.calcDiff(data, x, u)
        assert_close(hs.node_hessian(data), exact_hessian(model, x, u), name)
        model.calc(data, x)
        model.calcDiff(data, x)
        assert_close(data.Lxx, exact_hessian(model, x), name + " terminal")


@pytest.mark.parametrize("name", list(ACTIVATIONS))
@pytest.mark.parametrize("scale", [0.05, 0.4, 3.0])
def test_activation_second_derivatives(name, scale):
    """Arr is the exact Hessian of a(r): FD of Ar at small, bound-straddling and large residuals
    (the barriers' rows then lie inside, at either side and far outside their bounds)."""
    act = ACTIVATIONS[name]()

    def grad(r):
        d = act.createData()
        act.calc(d, r)
        act.calcDiff(d, r)
        return np.array(d.Ar)

    for _ in range(4):
        r = scale * np.random.randn(act.nr)
        # stay off the barriers' kinks (|r| = 0.5), where Arr jumps
        r[np.abs(np.abs(r) - 0.5) < 1e-3] += 1e-2
        d = act.createData()
        act.calc(d, r)
        act.calcDiff(d, r)
        assert fd.rel_err(d.Arr, fd.jacobian_u(grad, r)) < TOL
