"""One DDP / FDDP iteration against a plain-numpy reference built from the nodes' derivatives:

- the Riccati recursion (DESIGN.md's backward pass): V'x taken at the end of the gap (FDDP),
  Qxx = ℓxx + Fxᵀ V' Fx, Qux = ℓux + Fuᵀ V' Fx, Quu = ℓuu + Fuᵀ V' Fu + μ I, Qx, Qu through V'x,
  k = −Quu⁻¹ Qu, K = −Quu⁻¹ Qux, Vx = Qx + Quxᵀ k, Vxx = Qxx + Quxᵀ K + μ I;
- the expected improvement d1, d2 of the linear rollout δx₀ = f̄₀, δu = k + K δx,
  δx' = Fx δx + Fu δu + f̄' (Mastalli et al. 2020, eq. 19–20);
- the line search: the first α of solver.alphas whose trial (FDDP: gaps closed as (1 − α) f̄) costs
  less than the acceptance limit cost − th_acceptstep · ΔJ(α), ΔJ(α) = −α (d1 + ½ α d2).

The gains are compared in the solver's own sign convention, read off k (u = u* + k + K δx or
u = u* − k − K δx): k and K must agree with it, so a sign slip in one of them still fails."""
import numpy as np
import pytest

import locomo
from locomo import gaits, robots

TH_ACCEPTNEGSTEP = 2.0   # SolverDDP defaults not exposed to Python (solvers.hpp)
TH_GRAD = 1e-12
REG = 1e-2               # init_reg: large enough that a wrong regularization shows
RNG = np.random.default_rng(5)


def cartpole(integrator, T=25):
    target = np.array([0.0, np.pi, 0.0, 0.0])
    running = integrator(locomo.DifferentialActionModelCartpole.with_default_costs(target, False), 0.05)
    terminal = integrator(locomo.DifferentialActionModelCartpole.with_default_costs(target, True), 0.05)
    problem = locomo.ShootingProblem(np.zeros(4), [running] * T, terminal)
    xs = [0.3 * RNG.standard_normal(4) for _ in range(T + 1)]
    us = [RNG.standard_normal(1) for _ in range(T)]
    return problem, xs, us


def anymal_trot():
    """A short ANYmal trot: Euler contact nodes (the structured Riccati path) and touchdown nodes."""
    builder = gaits.QuadrupedGait(robots.load("anymal"))
    x0 = builder.x_default
    problem = builder.problem(x0, builder.trotting(x0, 0.1, 0.05, dt=0.02, step_knots=4, support_knots=1))
    state = builder.state
    xs = [state.integrate(x0, 0.02 * RNG.standard_normal(state.ndx)) for _ in range(problem.T + 1)]
    return problem, xs, problem.quasi_static(xs[:-1])


PROBLEMS = {"cartpole-euler": lambda: cartpole(locomo.IntegratedActionModelEuler),
            "cartpole-rk4": lambda: cartpole(locomo.IntegratedActionModelRK4),
            "anymal-trot": anymal_trot}


def riccati(problem, fs, feasible, reg):
    """(Vx, Vxx, Qu, k, K) of the backward pass at the nodes' current derivatives."""
    T, rd, td = problem.T, problem.running_datas, problem.terminal_data
    V = td.Lxx + reg * np.eye(len(td.Lx))
    v = np.array(td.Lx)
    Vx, Vxx, Qus, ks, Ks = [v], [V], [], [], []
    for t in reversed(range(T)):
        d = rd[t]
        vp = v if feasible else v + V @ fs[t + 1]
        Qxx = d.Lxx + d.Fx.T @ V @ d.Fx
        Qux = d.Lxu.T + d.Fu.T @ V @ d.Fx
        Quu = d.Luu + d.Fu.T @ V @ d.Fu + reg * np.eye(d.Fu.shape[1])
        Qx = d.Lx + d.Fx.T @ vp
        Qu = d.Lu + d.Fu.T @ vp
        k = -np.linalg.solve(Quu, Qu)
        K = -np.linalg.solve(Quu, Qux)
        v = Qx + Qux.T @ k
        V = Qxx + Qux.T @ K
        V = 0.5 * (V + V.T) + reg * np.eye(len(v))
        Vx.insert(0, v)
        Vxx.insert(0, V)
        Qus.insert(0, Qu)
        ks.insert(0, k)
        Ks.insert(0, K)
    return Vx, Vxx, Qus, ks, Ks


def expected_improvement(problem, fs, ks, Ks):
    rd, td = problem.running_datas, problem.terminal_data
    dx, d1, d2 = np.array(fs[0]), 0.0, 0.0
    for t, d in enumerate(rd):
        du = ks[t] + Ks[t] @ dx
        d1 += d.Lx @ dx + d.Lu @ du
        d2 += dx @ d.Lxx @ dx + 2 * dx @ d.Lxu @ du + du @ d.Luu @ du
        dx = fs[t + 1] + d.Fx @ dx + d.Fu @ du
    return d1 + td.Lx @ dx, d2 + dx @ td.Lxx @ dx


def trial(problem, xs, us, fs, ks, Ks, alpha, close_all):
    """The forward pass of step α: (cost, xs, us)."""
    models = list(problem.running_models) + [problem.terminal_model]
    xnext, cost, xs_t, us_t = problem.x0, 0.0, [], []
    for t, m in enumerate(models):
        state = m.state
        x = xnext if close_all else state.integrate(xnext, (alpha - 1.0) * fs[t])
        xs_t.append(x)
        d = m.createData()
        if t == problem.T:
            m.calc(d, x)
            return cost + d.cost, xs_t, us_t
        u = us[t] + alpha * ks[t] + Ks[t] @ state.diff(xs[t], x)
        us_t.append(u)
        m.calc(d, x, u)
        cost += d.cost
        xnext = d.xnext


def rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    if b.size == 0:  # impulse nodes have no control
        return 0.0 if a.size == 0 else np.inf
    return float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b))))


@pytest.mark.parametrize("cls", [locomo.SolverDDP, locomo.SolverFDDP])
@pytest.mark.parametrize("name", list(PROBLEMS))
def test_one_iteration_against_reference(name, cls):
    problem, xs, us = PROBLEMS[name]()
    solver = cls(problem)
    solver.solve(xs, us, 0, False, REG)  # evaluate + backward pass + expected improvement at the warm start
    assert solver.regularization == REG
    feasible = solver.is_feasible
    assert feasible == (cls is locomo.SolverDDP)  # DDP rolls the warm start out; FDDP keeps the gaps
    xs0, us0, fs, cost0 = list(solver.xs), list(solver.us), [np.array(f) for f in solver.fs], solver.cost
    if not feasible:
        assert max(np.abs(f).max() for f in fs) > 1e-2
    Vx, Vxx, Qu, ks, Ks = riccati(problem, fs, feasible, REG)
    sign = np.sign(sum(float(a @ b) for a, b in zip(solver.k, ks)))  # the solver's convention for k, K
    assert sign != 0
    tol = 1e-8
    for t in range(problem.T):
        assert rel(sign * solver.k[t], ks[t]) < tol, ("k", t)
        assert rel(sign * solver.K[t], Ks[t]) < tol, ("K", t)
        assert rel(solver.Qu[t], Qu[t]) < tol, ("Qu", t)
    for t in range(problem.T + 1):
        assert rel(solver.Vx[t], Vx[t]) < tol, ("Vx", t)
        assert rel(solver.Vxx[t], Vxx[t]) < tol, ("Vxx", t)
    assert solver.stop == pytest.approx(sum(q @ q for q in Qu), rel=1e-8)  # stopping criterion Σ ‖Qu‖²
    d1, d2 = expected_improvement(problem, fs, ks, Ks)
    assert solver.d1 == pytest.approx(d1, rel=1e-8, abs=1e-10)
    assert solver.d2 == pytest.approx(d2, rel=1e-8, abs=1e-10)

    # one more iteration from the same start: the first α accepted by the reference's rule
    solver = cls(problem)
    solver.solve(xs, us, 1, False, REG)
    for alpha in solver.alphas:
        close_all = cls is locomo.SolverDDP or feasible or alpha == 1.0
        cost, xs_t, us_t = trial(problem, xs0, us0, fs, ks, Ks, alpha, close_all)
        dvexp = -alpha * (d1 + 0.5 * alpha * d2)
        if dvexp >= 0:
            limit = np.inf if abs(d1) < TH_GRAD else cost0 - solver.th_acceptstep * dvexp
        else:
            limit = cost0 - TH_ACCEPTNEGSTEP * dvexp if not feasible else -np.inf
        if cost < limit:
            break
    else:
        pytest.fail("the reference accepts no step")
    assert solver.step_length == alpha
    # regularization after the step: ÷ reg_factor (10) after a long step, × 10 after a tiny one
    assert solver.regularization == pytest.approx(REG / 10 if alpha > 0.5 else REG * 10 if alpha <= 0.01 else REG)
    assert solver.cost == pytest.approx(cost, rel=1e-9)
    assert rel(np.concatenate(solver.xs), np.concatenate(xs_t)) < 1e-8
    assert rel(np.concatenate(solver.us), np.concatenate(us_t)) < 1e-8


def box_riccati(problem, us, fs, reg):
    """Box-(F)DDP's backward pass on one-control nodes (Tassa et al. 2014): k = the box-clamped Newton
    step (exact for nu = 1), K = 0 where k is clamped with Qu pushing outwards, and the value update
    for a general (k, K): Vx = Qx + Kᵀ Quu k + Kᵀ Qu + Quxᵀ k, Vxx = Qxx + Kᵀ Quu K + Kᵀ Qux + Quxᵀ K.
    Also the stopping criterion: Σ Qu² over the rows not pushed against a bound."""
    T, rd, td = problem.T, problem.running_datas, problem.terminal_data
    V = td.Lxx + reg * np.eye(len(td.Lx))
    v = np.array(td.Lx)
    Vxx, ks, Ks, stop, clamped = [V], [], [], 0.0, 0
    for t in reversed(range(T)):
        d, m = rd[t], problem.running_models[t]
        vp = v + V @ fs[t + 1]
        Qxx = d.Lxx + d.Fx.T @ V @ d.Fx
        Qux = d.Lxu.T + d.Fu.T @ V @ d.Fx
        Quu = d.Luu + d.Fu.T @ V @ d.Fu + reg * np.eye(1)
        Qx, Qu = d.Lx + d.Fx.T @ vp, d.Lu + d.Fu.T @ vp
        lo, hi = m.u_lb - us[t], m.u_ub - us[t]
        k = np.clip(-Qu / Quu[0, 0], lo, hi)
        g = Quu @ k + Qu
        on_bound = bool((k[0] <= lo[0] and g[0] > 0) or (k[0] >= hi[0] and g[0] < 0))
        K = np.zeros_like(Qux) if on_bound else -Qux / Quu[0, 0]
        clamped += int(on_bound)
        pushed = bool((lo[0] >= 0 and Qu[0] > 0) or (hi[0] <= 0 and Qu[0] < 0))
        stop += 0.0 if pushed else float(Qu @ Qu)
        v = Qx + K.T @ Quu @ k + K.T @ Qu + Qux.T @ k
        V = Qxx + K.T @ Quu @ K + K.T @ Qux + Qux.T @ K
        V = 0.5 * (V + V.T) + reg * np.eye(len(v))
        Vxx.insert(0, V)
        ks.insert(0, k)
        Ks.insert(0, K)
    return Vxx, ks, Ks, stop, clamped


@pytest.mark.parametrize("cls", [locomo.SolverBoxFDDP, locomo.SolverBoxDDP])
def test_box_iteration_against_reference(cls):
    """Box-(F)DDP on the cart-pole with |u| ≤ 0.4: some steps clamp at the lower, some at the upper bound."""
    problem, xs, us = cartpole(locomo.IntegratedActionModelEuler)
    for m in problem.running_models:
        m.set_control_bounds(np.array([-0.4]), np.array([0.4]))
    solver = cls(problem)
    solver.solve(xs, us, 0, False, REG)
    us0, fs = [np.array(u) for u in solver.us], [np.array(f) for f in solver.fs]
    if solver.is_feasible:
        fs = [np.zeros_like(f) for f in fs]
    Vxx, ks, Ks, stop, clamped = box_riccati(problem, us0, fs, REG)
    ks_solver = np.concatenate(solver.k)
    sign = np.sign(ks_solver @ np.concatenate(ks))
    assert clamped >= 2 and sign != 0
    for t in range(problem.T):
        assert rel(sign * solver.k[t], ks[t]) < 1e-8, ("k", t)
        assert rel(sign * solver.K[t], Ks[t]) < 1e-8, ("K", t)
    for t in range(problem.T + 1):
        assert rel(solver.Vxx[t], Vxx[t]) < 1e-8, ("Vxx", t)
    assert solver.stop == pytest.approx(stop, rel=1e-8)
    k_all = np.concatenate(ks)
    assert np.any(k_all <= -0.4 - np.concatenate(us0) + 1e-12) and np.any(k_all >= 0.4 - np.concatenate(us0) - 1e-12)
