"""Solvers against each other and against the KKT reference."""
import numpy as np
import pytest

import locomo

RNG = np.random.default_rng(1)


def lqr_problem(T=20, nx=6, nu=3, seed=0):
    model = locomo.ActionModelLQR.random(nx, nu, seed=seed)
    return locomo.ShootingProblem(np.ones(nx), [model] * T, model)


def unicycle_problem(T=30):
    model = locomo.ActionModelUnicycle()
    return locomo.ShootingProblem(np.array([-1.0, -1.0, 1.0]), [model] * T, model)


def cartpole_problem(T=100, dt=0.03, integrator=locomo.IntegratedActionModelEuler):
    target = np.array([0.0, np.pi, 0.0, 0.0])
    running = integrator(locomo.DifferentialActionModelCartpole.with_default_costs(target, False), dt)
    terminal = integrator(locomo.DifferentialActionModelCartpole.with_default_costs(target, True), dt)
    return locomo.ShootingProblem(np.zeros(4), [running] * T, terminal)


def stack(vs):
    return np.concatenate([np.ravel(v) for v in vs])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lqr_ddp_fddp_kkt_agree_and_ddp_takes_one_iteration(seed):
    problem = lqr_problem(seed=seed)
    solutions = {}
    for cls in (locomo.SolverDDP, locomo.SolverFDDP, locomo.SolverKKT, locomo.SolverBoxFDDP, locomo.SolverBoxDDP):
        solver = cls(problem)
        assert solver.solve(max_iter=5), (cls.__name__, solver.status_message)
        assert solver.iter == 1, cls.__name__
        solutions[cls.__name__] = solver
    ref = solutions["SolverKKT"]
    for name, s in solutions.items():
        np.testing.assert_allclose(stack(s.xs), stack(ref.xs), atol=1e-9, err_msg=name)
        np.testing.assert_allclose(stack(s.us), stack(ref.us), atol=1e-9, err_msg=name)
        assert s.cost == pytest.approx(ref.cost, rel=1e-12, abs=1e-9)


def test_ddp_value_function_matches_kkt_costates():
    """At the LQR optimum the DDP cost-to-go gradient Vx equals the KKT multiplier of each node's dynamics."""
    problem = lqr_problem()
    ddp, kkt = locomo.SolverDDP(problem), locomo.SolverKKT(problem)
    ddp.solve(max_iter=5)
    kkt.solve(max_iter=5)
    ddp.solve(list(ddp.xs), list(ddp.us), max_iter=0)  # backward pass at the optimum
    for vx, lam in zip(ddp.Vx, kkt.lambdas):
        np.testing.assert_allclose(vx, -lam, atol=1e-7)


@pytest.mark.parametrize("make", [unicycle_problem, cartpole_problem], ids=["unicycle", "cartpole"])
def test_nonlinear_problems_converge_from_zero_controls(make):
    problem = make()
    costs = {}
    for cls in (locomo.SolverDDP, locomo.SolverFDDP, locomo.SolverKKT):
        solver = cls(problem)
        assert solver.solve(max_iter=400), (cls.__name__, solver.status, solver.status_message)
        assert solver.status == "converged"
        assert solver.gap_norm < 1e-9
        costs[cls.__name__] = solver.cost
    # FDDP and DDP find the same local optimum; the KKT (Newton) reference agrees on the unicycle
    assert costs["SolverFDDP"] == pytest.approx(costs["SolverDDP"], rel=1e-8)
    if make is unicycle_problem:
        assert costs["SolverKKT"] == pytest.approx(costs["SolverDDP"], rel=1e-8)


def test_cartpole_swings_up():
    solver = locomo.SolverFDDP(cartpole_problem())
    assert solver.solve(max_iter=400)
    assert abs(solver.xs[-1][1] - np.pi) < 0.05
    assert abs(solver.xs[-1][3]) < 0.2


def test_rk4_cartpole_converges():
    solver = locomo.SolverFDDP(cartpole_problem(integrator=locomo.IntegratedActionModelRK4))
    assert solver.solve(max_iter=400), solver.status_message
    assert abs(solver.xs[-1][1] - np.pi) < 0.05


@pytest.mark.parametrize("make", [unicycle_problem, cartpole_problem], ids=["unicycle", "cartpole"])
def test_fddp_from_infeasible_warm_start_closes_gaps(make):
    problem = make()
    reference = locomo.SolverFDDP(problem)
    reference.solve(max_iter=400)
    # a fixed random start (state.rand() draws from the C library's global generator, which depends on
    # the tests run before; from some of its starts the cart-pole needs more than 400 iterations)
    rng = np.random.default_rng(3)
    nx = problem.running_models[0].state.nx
    xs = [problem.x0] + [rng.uniform(-1.0, 1.0, nx) for _ in range(problem.T)]
    solver = locomo.SolverFDDP(problem)
    logger = locomo.CallbackLogger()
    solver.set_callbacks([logger])
    assert solver.solve(xs, [], max_iter=400), solver.status_message
    assert logger.gaps[0] > 0.1  # it really started infeasible
    assert solver.gap_norm < 1e-9
    assert solver.is_feasible
    # the final trajectory is a rollout of its controls
    np.testing.assert_allclose(stack(problem.rollout(list(solver.us))), stack(solver.xs), atol=1e-8)
    assert solver.cost == pytest.approx(reference.cost, rel=1e-6)


def bounded_cartpole(bound):
    problem = cartpole_problem()
    for m in problem.running_models:
        m.set_control_bounds(np.array([-bound]), np.array([bound]))
    return problem


@pytest.mark.parametrize("cls", [locomo.SolverBoxFDDP, locomo.SolverBoxDDP])
def test_box_solvers_respect_bounds(cls):
    problem = bounded_cartpole(2.0)
    solver = cls(problem)
    solver.solve(max_iter=400)
    us = stack(solver.us)
    assert np.all(us <= 2.0 + 1e-12) and np.all(us >= -2.0 - 1e-12)
    assert np.max(np.abs(us)) == pytest.approx(2.0)  # the bound is active somewhere
    unbounded = locomo.SolverFDDP(cartpole_problem())
    unbounded.solve(max_iter=400)
    assert np.max(np.abs(stack(unbounded.us))) > 2.5  # so the bound matters


def test_box_solvers_with_inactive_bounds_equal_unbounded():
    free = locomo.SolverFDDP(cartpole_problem())
    free.solve(max_iter=400)
    boxed = locomo.SolverBoxFDDP(bounded_cartpole(1e3))
    boxed.solve(max_iter=400)
    assert boxed.iter == free.iter
    np.testing.assert_allclose(stack(boxed.us), stack(free.us), atol=1e-10)
    assert boxed.cost == pytest.approx(free.cost, rel=1e-12)


def test_box_qp_clamps_and_solves():
    """One box-DDP step on a bounded LQR equals the bound-constrained QP solved by scipy."""
    scipy_opt = pytest.importorskip("scipy.optimize")
    model = locomo.ActionModelLQR.random(2, 2, seed=3)
    model.set_control_bounds(np.array([-0.05, -0.05]), np.array([0.05, 0.05]))
    problem = locomo.ShootingProblem(np.array([3.0, -2.0]), [model], model)
    solver = locomo.SolverBoxDDP(problem)
    solver.solve(max_iter=50)

    def cost(u):
        return problem.calc(problem.rollout([u]), [u])

    ref = scipy_opt.minimize(cost, np.zeros(2), bounds=[(-0.05, 0.05)] * 2, method="L-BFGS-B", options={"ftol": 1e-15})
    np.testing.assert_allclose(solver.us[0], ref.x, atol=1e-6)


def test_threads_give_the_same_results():
    """Same iterates at 1 and 2 threads, to rounding: with AVX2, Eigen's vectorized sums start at the first
    32-byte aligned entry, and buffers (16-byte aligned, as libpinocchio's ABI requires) land differently."""
    p1, p2 = cartpole_problem(), cartpole_problem()
    p2.nthreads = 2
    s1, s2 = locomo.SolverFDDP(p1), locomo.SolverFDDP(p2)
    s1.solve(max_iter=50)
    s2.solve(max_iter=50)
    assert s1.iter == s2.iter
    np.testing.assert_allclose(stack(s1.xs), stack(s2.xs), rtol=1e-10, atol=1e-12)
    assert s1.cost == pytest.approx(s2.cost, rel=1e-12)


@pytest.mark.parametrize("threads", [2, 3])
def test_pipelined_backward_pass_equals_serial(threads):
    """On several threads the nodes' calcDiff overlaps the backward pass; the iterates equal the one-thread
    solve on a contact problem with impulse nodes, also with more threads than nodes to wait for. To rounding,
    amplified by the problem: two one-thread solves of separately built copies already differ by ~1e-8
    (AVX2 sums depend on where buffers land); a derivative read too early would be off by far more."""
    from locomo import scenarios

    def solve(n):
        sc = scenarios.build("anymal_trot", knots=6)
        sc.problem.nthreads = n
        solver = locomo.SolverFDDP(sc.problem)
        solver.solve(sc.init_xs, sc.init_us, 4)
        return solver

    a, b = solve(1), solve(threads)
    assert a.iter == b.iter == 4
    np.testing.assert_allclose(stack(b.xs), stack(a.xs), rtol=0, atol=1e-6)
    np.testing.assert_allclose(stack(b.us), stack(a.us), rtol=1e-6, atol=1e-5)
    assert b.cost == pytest.approx(a.cost, rel=1e-9)


def test_failed_pipelined_backward_pass_retries_like_serial():
    """A node whose Quu is indefinite makes the (pipelined) backward pass fail midway: every node still gets
    its derivatives and the retry with more regularization follows the one-thread solve exactly."""
    rng = np.random.default_rng(0)
    nx, nu = 4, 2
    models = []
    for t in range(12):
        A = np.eye(nx) + 0.1 * rng.standard_normal((nx, nx))
        B = 0.1 * rng.standard_normal((nx, nu))
        R = -0.2 * np.eye(nu) if t == 7 else np.eye(nu)  # Quu = R + Bᵀ V' B indefinite unless regularized
        models.append(locomo.ActionModelLQR(A, B, np.eye(nx), R, np.zeros((nx, nu)), np.zeros(nx), np.zeros(nx),
                                            np.zeros(nu)))
    terminal = locomo.ActionModelLQR(np.eye(nx), np.zeros((nx, 0)), np.eye(nx), np.zeros((0, 0)), np.zeros((nx, 0)),
                                     np.zeros(nx), np.zeros(nx), np.zeros(0))
    solvers = []
    for threads in (1, 2):
        problem = locomo.ShootingProblem(np.ones(nx), models, terminal)
        problem.nthreads = threads
        solvers.append(locomo.SolverFDDP(problem))
        solvers[-1].solve(max_iter=3)
    a, b = solvers
    assert a.regularization > a.reg_min  # the indefinite node forced retries
    assert (a.iter, a.regularization) == (b.iter, b.regularization)
    np.testing.assert_allclose(stack(b.xs), stack(a.xs), rtol=1e-12, atol=1e-12)


def test_line_search_stops_rejected_trials_early():
    """With nonnegative node costs (every CostSum-based model), a trial whose cost so far already reaches
    what the step may cost stops there: the same iterates from fewer node evaluations (the jump rejects
    a third of its trials)."""
    from locomo import scenarios

    sc = scenarios.build("anymal_jump")
    assert all(m.nonnegative_cost for m in sc.problem.running_models) and sc.problem.terminal_model.nonnegative_cost
    T = len(sc.problem.running_models)

    def solve(early):
        solver = locomo.SolverFDDP(sc.problem)
        solver.stop_rejected_trials = early
        solver.solve(sc.init_xs, sc.init_us, 100)
        return solver, solver.timings

    (a, ta), (b, tb) = solve(True), solve(False)
    assert a.status == b.status == "converged"
    assert a.iter == b.iter and ta["forward_passes"] == tb["forward_passes"] > a.iter
    assert tb["forward_nodes"] <= tb["forward_passes"] * T  # (a non-finite trial stops anyway)
    assert ta["forward_nodes"] < 0.9 * tb["forward_nodes"]
    assert a.cost == pytest.approx(b.cost, rel=1e-10)
    np.testing.assert_allclose(stack(a.xs), stack(b.xs), rtol=0, atol=1e-6)


def test_nonnegative_cost_flags():
    """Only models whose cost is known to be ≥ 0 let the line search stop early: an LQR node (linear cost
    terms) does not, and every one of its trials runs to the end."""
    assert not locomo.ActionModelLQR.random(4, 2).nonnegative_cost
    assert locomo.ActionModelUnicycle().nonnegative_cost
    assert cartpole_problem(T=2).running_models[0].nonnegative_cost
    assert locomo.ActivationSmoothAbs(3).nonnegative and locomo.ActivationQuadratic(3).nonnegative
    problem = lqr_problem(T=10)
    solver = locomo.SolverFDDP(problem)
    solver.solve(max_iter=5)
    t = solver.timings
    assert t["forward_passes"] > 0 and t["forward_nodes"] == t["forward_passes"] * 10


def test_logger_and_verbose(capfd):
    solver = locomo.SolverFDDP(unicycle_problem())
    logger = locomo.CallbackLogger()
    solver.set_callbacks([locomo.CallbackVerbose(), logger])
    solver.solve(max_iter=100)
    out = capfd.readouterr().out
    assert "iter" in out and "|gaps|" in out
    assert len(logger.costs) == solver.iter + 1
    assert logger.costs[-1] == pytest.approx(solver.cost)
    assert all(a >= b - 1e-12 for a, b in zip(logger.costs, logger.costs[1:]))  # feasible FDDP descends


def test_change_x0_and_resolve():
    problem = unicycle_problem()
    solver = locomo.SolverFDDP(problem)
    solver.solve(max_iter=100)
    problem.x0 = np.array([1.0, 2.0, 0.0])
    assert solver.solve(max_iter=100)
    np.testing.assert_allclose(solver.xs[0], [1.0, 2.0, 0.0])


@pytest.mark.parametrize("name, threads, bounded", [("anymal_trot", 1, False), ("anymal_trot", 1, True),
                                                   ("talos_legs_walk", 1, False), ("talos_walk", 2, False)])
def test_structured_riccati_equals_dense(name, threads, bounded):
    """The structured Euler Q-function (Fx = E + B A) gives the dense backward pass's Vxx, K, k and the
    same iterates, on contact problems with impulse nodes, at 1 and 2 threads, and with active control
    bounds (Box-FDDP)."""
    from locomo import scenarios

    def solve(structured, max_iter):
        sc = scenarios.build(name, knots=6) if name != "talos_walk" else scenarios.build(name, knots=5)
        sc.problem.nthreads = threads
        us = sc.init_us
        if bounded:  # tight enough to clamp the quasi-static torques
            for m in sc.problem.running_models:
                if m.nu:
                    m.set_control_bounds(-8.0 * np.ones(m.nu), 8.0 * np.ones(m.nu))
            us = [np.clip(u, -8.0, 8.0) for u in us]
        solver = (locomo.SolverBoxFDDP if bounded else locomo.SolverFDDP)(sc.problem)
        solver.use_structure = structured
        solver.solve(sc.init_xs, us, max_iter)
        return solver

    def close(xs, ys, tol):
        return all(x.size == 0 or np.abs(x - y).max() <= tol * max(1.0, np.abs(y).max()) for x, y in zip(xs, ys))

    # one backward pass at the warm start. Two solves with the same products already differ by up to
    # ~1e-10 relative in K (AVX sums depend on the alignment of the solver's buffers; Quu is poorly
    # conditioned), so the two algorithms are compared at 1e-9.
    a, b = solve(True, 0), solve(False, 0)
    assert close(a.Vxx, b.Vxx, 1e-9) and close(a.K, b.K, 1e-9) and close(a.k, b.k, 1e-9)
    a, b = solve(True, 3), solve(False, 3)
    assert a.iter == b.iter == 3
    assert close(a.xs, b.xs, 1e-8) and a.cost == pytest.approx(b.cost, rel=1e-8)
