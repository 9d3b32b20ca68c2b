"""Bad input gets a clear ValueError naming the argument; a diverging problem returns a status."""
import numpy as np
import pytest

import locomo


def unicycle_problem(T=10):
    m = locomo.ActionModelUnicycle()
    return locomo.ShootingProblem(np.zeros(3), [m] * T, m)


def test_wrong_sizes():
    m = locomo.ActionModelUnicycle()
    d = m.createData()
    with pytest.raises(ValueError, match="x has size 2, expected 3"):
        m.calc(d, np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="u has size 3, expected 2"):
        m.calc(d, np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="x0 has size 4, expected 3"):
        locomo.ShootingProblem(np.zeros(4), [m], m)
    p = unicycle_problem()
    s = locomo.SolverFDDP(p)
    with pytest.raises(ValueError, match="init_xs \\(number of states\\) has size 3, expected 11"):
        s.solve([np.zeros(3)] * 3, [], 10)
    with pytest.raises(ValueError, match=r"init_us\[2\] has size 1, expected 2"):
        s.solve([], [np.zeros(2)] * 2 + [np.zeros(1)] + [np.zeros(2)] * 7, 10)
    with pytest.raises(ValueError, match="data was not created by this model"):
        m.calc(locomo.ActionModelLQR.random(3, 1).createData(), np.zeros(3), np.zeros(2))


def test_non_finite_inputs():
    m = locomo.ActionModelUnicycle()
    with pytest.raises(ValueError, match="x0 contains NaN or inf"):
        locomo.ShootingProblem(np.array([0.0, np.nan, 0.0]), [m], m)
    p = unicycle_problem()
    with pytest.raises(ValueError, match="x0 contains NaN or inf"):
        p.x0 = np.array([np.inf, 0, 0])
    s = locomo.SolverDDP(p)
    xs = [np.zeros(3)] * 11
    xs[4] = np.array([0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match=r"init_xs\[4\] contains NaN or inf"):
        s.solve(xs, [], 10)
    us = [np.zeros(2)] * 10
    us[9] = np.array([np.inf, 0.0])
    with pytest.raises(ValueError, match=r"init_us\[9\] contains NaN or inf"):
        s.solve([], us, 10)


def test_empty_and_null_models():
    m = locomo.ActionModelUnicycle()
    with pytest.raises(ValueError, match="running_models is empty"):
        locomo.ShootingProblem(np.zeros(3), [], m)
    with pytest.raises((ValueError, TypeError)):
        locomo.ShootingProblem(np.zeros(3), [m], None)


def test_mismatched_node_states():
    with pytest.raises(ValueError, match="different state"):
        locomo.ShootingProblem(np.zeros(3), [locomo.ActionModelUnicycle(), locomo.ActionModelLQR.random(4, 2)],
                               locomo.ActionModelUnicycle())


@pytest.mark.parametrize("dt", [0.0, -0.1, float("nan")])
def test_bad_time_step(dt):
    cp = locomo.DifferentialActionModelCartpole.with_default_costs(np.zeros(4), False)
    with pytest.raises(ValueError, match="dt must be > 0"):
        locomo.IntegratedActionModelEuler(cp, dt)
    with pytest.raises(ValueError, match="dt must be > 0"):
        locomo.IntegratedActionModelRK4(cp, dt)
    with pytest.raises(ValueError, match="dt must be > 0"):
        locomo.ActionModelUnicycle(dt)


def test_bounds():
    with pytest.raises(ValueError, match="lb > ub at index 1"):
        locomo.ActivationQuadraticBarrier(np.zeros(2), np.array([1.0, -1.0]))
    m = locomo.ActionModelUnicycle()
    with pytest.raises(ValueError, match="lb > ub at index 0"):
        m.set_control_bounds(np.array([1.0, 0.0]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="u_lb has size 1, expected 2"):
        m.set_control_bounds(np.array([1.0]), np.array([0.0, 1.0]))


def test_costs():
    state = locomo.StateVector(4)
    costs = locomo.CostSum(state, 1)
    costs.add("x", locomo.ResidualState(state, np.zeros(4), 1), 1.0)
    with pytest.raises(ValueError, match="cost 'x' already exists"):
        costs.add("x", locomo.ResidualState(state, np.zeros(4), 1), 1.0)
    with pytest.raises(ValueError, match="weight must be finite and ≥ 0"):
        costs.add("y", locomo.ResidualState(state, np.zeros(4), 1), -1.0)
    with pytest.raises(ValueError, match="unknown cost 'z' \\(known: x\\)"):
        costs.set_weight("z", 1.0)
    with pytest.raises(ValueError, match="reference has size 3, expected 4"):
        locomo.ResidualState(state, np.zeros(3), 1)
    with pytest.raises(ValueError, match="activation nr has size 2, expected 4"):
        costs.add("w", locomo.ResidualState(state, np.zeros(4), 1), 1.0, locomo.ActivationQuadratic(2))
    with pytest.raises(ValueError, match="residual nu has size 2, expected 1"):
        costs.add("u", locomo.ResidualControl(state, np.zeros(2)), 1.0)


def test_other_arguments():
    p = unicycle_problem()
    with pytest.raises(ValueError, match=r"nthreads must be in \[1, 256\]"):
        p.nthreads = 0
    with pytest.raises(ValueError, match="max_iter must be ≥ 0"):
        locomo.SolverFDDP(p).solve([], [], -1)
    with pytest.raises(ValueError, match="wrt must be 'first' or 'second'"):
        locomo.StateVector(2).Jdiff(np.zeros(2), np.zeros(2), "third")


def test_diverging_problem_returns_a_status():
    """Unstable dynamics with a concave (negative-definite) cost: no solver may hang or crash."""
    nx, nu = 2, 1
    A = 3.0 * np.eye(nx)
    B = np.ones((nx, nu))
    Q = -np.eye(nx)  # concave in x: unbounded below
    R = np.eye(nu)
    m = locomo.ActionModelLQR(A, B, Q, R, np.zeros((nx, nu)), np.zeros(nx), np.zeros(nx), np.zeros(nu))
    p = locomo.ShootingProblem(np.ones(nx), [m] * 30, m)
    for cls in (locomo.SolverDDP, locomo.SolverFDDP, locomo.SolverBoxFDDP):
        s = cls(p)
        assert s.solve(max_iter=50) is False
        assert s.status in ("regularization_limit", "line_search_failed", "non_finite", "max_iterations")
        assert s.status_message


def test_overflowing_rollout_is_non_finite():
    m = locomo.ActionModelLQR(1e200 * np.eye(1), np.eye(1), np.eye(1), np.eye(1), np.zeros((1, 1)), np.zeros(1),
                              np.zeros(1), np.zeros(1))
    p = locomo.ShootingProblem(np.ones(1), [m] * 5, m)
    s = locomo.SolverFDDP(p)
    assert s.solve(max_iter=10) is False
    assert s.status == "non_finite"


def test_avx2_build_refuses_a_cpu_without_avx2():
    assert locomo.SIMD in ("avx2", "baseline")
    with pytest.raises(ImportError, match="built for AVX2\\+FMA, which this CPU lacks"):
        locomo._check_cpu("avx2", {"sse2", "avx"})
    locomo._check_cpu("avx2", {"sse2", "avx", "avx2", "fma"})
    locomo._check_cpu("avx2", None)  # flags unreadable: no guess
    locomo._check_cpu("baseline", {"sse2"})
