"""No crash, no hang, no silent wrong answer: data and parts belong to their model and robot, one solve
per problem at a time, Ctrl-C, bounded settings, honest status, the KKT solver's line search."""
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import locomo
from locomo import robots

from test_solvers import cartpole_problem, lqr_problem, unicycle_problem


# ------------------------------------------------------------------ data belongs to its model
def test_foreign_data_is_refused():
    cp = locomo.DifferentialActionModelCartpole.with_default_costs(np.zeros(4), False)
    euler, rk4 = locomo.IntegratedActionModelEuler(cp, 0.01), locomo.IntegratedActionModelRK4(cp, 0.01)
    x, u = np.zeros(4), np.zeros(1)
    with pytest.raises(ValueError, match="data was not created by this model"):
        euler.calc(rk4.createData(), x, u)
    with pytest.raises(ValueError, match="data was not created by this model"):
        rk4.calcDiff(euler.createData(), x, u)
    other = locomo.IntegratedActionModelEuler(cp, 0.01)  # same type and sizes, another model object
    with pytest.raises(ValueError, match="data was not created by this model"):
        euler.calc(other.createData(), x, u)
    with pytest.raises(ValueError, match="data was not created by this model"):
        cp.calc(locomo.DifferentialActionModelCartpole.with_default_costs(np.zeros(4), False).createData(), x, u)
    euler.calc(euler.createData(), x, u)  # its own data works


def test_activation_data_of_another_size_is_refused():
    a3, a5 = locomo.ActivationQuadratic(3), locomo.ActivationQuadratic(5)
    with pytest.raises(ValueError, match="data"):
        a3.calcDiff(a5.createData(), np.zeros(3))
    d = a3.createData()
    a3.calc(d, np.ones(3))
    a3.calcDiff(d, np.ones(3))
    assert d.a == pytest.approx(1.5)
    np.testing.assert_allclose(d.Ar, np.ones(3))


# ------------------------------------------------------------------ parts belong to their robot
@pytest.mark.parametrize("other", ["hyq", "solo12", "talos_legs"])
def test_parts_of_another_robot_with_the_same_sizes_are_refused(other):
    anymal = locomo.StateMultibody(robots.load("anymal"))
    foreign = locomo.StateMultibody(robots.load(other))
    assert (anymal.nq, anymal.nv) == (foreign.nq, foreign.nv)
    assert not anymal.compatible_with(foreign)
    assert anymal.compatible_with(locomo.StateMultibody(robots.load("anymal")))
    actuation = locomo.Actuation.floating_base(anymal)
    with pytest.raises(ValueError, match="another robot|not on robot 'anymal'"):
        locomo.DifferentialActionModelFreeFwdDynamics(anymal, locomo.Actuation.floating_base(foreign),
                                                      locomo.CostSum(anymal, actuation.nu))
    with pytest.raises(ValueError, match="not on robot 'anymal'"):
        locomo.DifferentialActionModelFreeFwdDynamics(anymal, actuation, locomo.CostSum(foreign, actuation.nu))
    costs = locomo.CostSum(anymal, actuation.nu)
    with pytest.raises(ValueError, match="not on robot 'anymal'"):
        costs.add("posture", locomo.ResidualState(foreign, foreign.zero(), actuation.nu), 1.0)
    contacts = locomo.ContactSet(anymal, actuation.nu)
    frame = robots.load(other).frame_names[-1]
    with pytest.raises(ValueError, match="another robot"):
        contacts.add("foot", locomo.ContactModel3D(foreign, frame, np.zeros(3), [0.0, 0.0], actuation.nu))


def test_problem_nodes_of_two_robots_are_refused():
    def node(name):
        state = locomo.StateMultibody(robots.load(name))
        actuation = locomo.Actuation.floating_base(state)
        dam = locomo.DifferentialActionModelFreeFwdDynamics(state, actuation, locomo.CostSum(state, actuation.nu))
        return locomo.IntegratedActionModelEuler(dam, 0.01), state
    a, sa = node("anymal")
    h, _ = node("hyq")
    with pytest.raises(ValueError, match="different state"):
        locomo.ShootingProblem(sa.zero(), [a, h], a)
    problem = locomo.ShootingProblem(sa.zero(), [a, a], a)
    with pytest.raises(ValueError, match="robot 'hyq'"):
        problem.update_model(1, h)
    with pytest.raises(ValueError, match="robot 'hyq'"):
        problem.circular_append(h)


# ------------------------------------------------------------------ settings, callbacks, threads
@pytest.mark.parametrize("setting,value,message", [
    ("th_stop", float("nan"), "th_stop must be finite and ≥ 0"),
    ("th_stop", -1.0, "th_stop must be finite and ≥ 0"),
    ("th_gaps", float("inf"), "th_gaps must be finite"),
    ("reg_min", 0.0, "reg_min must be finite and > 0"),
    ("reg_max", 1e-12, "reg_max must be finite and ≥ reg_min"),
    ("reg_factor", 1.0, "reg_factor must be finite and > 1"),
    ("th_acceptstep", 2.0, "th_acceptstep must be in"),
    ("alphas", [], "alphas must not be empty"),
    ("alphas", [1.0, 0.0], r"alphas\[1\] must be in \(0, 1\]"),
    ("alphas", [2.0], r"alphas\[0\] must be in \(0, 1\]"),
])
def test_bad_settings_raise_instead_of_hanging(setting, value, message):
    for cls in (locomo.SolverFDDP, locomo.SolverKKT):
        solver = cls(unicycle_problem())
        if not hasattr(solver, setting):
            continue
        setattr(solver, setting, value)
        with pytest.raises(ValueError, match=message):
            solver.solve(max_iter=10)
        with pytest.raises(ValueError, match=message):
            solver.check_settings()


def test_regularization_loop_is_bounded():
    """A problem whose Quu is never positive definite ends with a status, not a hang."""
    p = lqr_problem()
    solver = locomo.SolverFDDP(p)
    solver.reg_max = 1e-6
    t0 = time.perf_counter()
    solver.solve(max_iter=1000)
    assert time.perf_counter() - t0 < 10.0


def test_callbacks_and_threads_are_validated():
    solver = locomo.SolverFDDP(unicycle_problem())
    with pytest.raises(ValueError, match=r"callbacks\[1\] is None"):
        solver.set_callbacks([locomo.CallbackLogger(), None])
    p = unicycle_problem()
    for n in (0, -3, 257, 100000):
        with pytest.raises(ValueError, match=r"nthreads must be in \[1, 256\]"):
            p.nthreads = n


# ------------------------------------------------------------------ honest status
def test_declared_feasible_warm_start_is_rolled_out():
    """is_feasible=True with states that don't start at x0 can't report convergence at them."""
    p = unicycle_problem()
    solver = locomo.SolverFDDP(p)
    assert solver.solve(max_iter=100)
    xs, us = list(solver.xs), list(solver.us)
    p.x0 = np.array([1.0, 0.5, -0.5])
    solver.solve(xs, us, 100, is_feasible=True)
    np.testing.assert_allclose(solver.xs[0], p.x0, atol=1e-12)
    assert solver.status == "converged"
    rollout = p.rollout(list(solver.us))
    np.testing.assert_allclose(np.array(solver.xs), np.array(rollout), atol=1e-9)


# ------------------------------------------------------------------ concurrency
def test_two_problems_solve_in_two_python_threads_like_serial():
    serial = []
    for _ in range(2):
        s = locomo.SolverFDDP(cartpole_problem())
        s.solve(max_iter=50)
        serial.append(s.cost)
    solvers = [locomo.SolverFDDP(cartpole_problem()) for _ in range(2)]
    threads = [threading.Thread(target=s.solve, kwargs=dict(max_iter=50)) for s in solvers]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    # two solves of one problem agree to ~1e-9 after unconverged iterations (alignment-dependent
    # vectorization), a data race by far more
    assert [s.cost for s in solvers] == pytest.approx(serial, rel=1e-7)


def test_one_problem_is_solved_by_one_thread_at_a_time():
    p = cartpole_problem(T=3000)
    first, second = locomo.SolverFDDP(p), locomo.SolverFDDP(p)
    first.th_stop = 0.0  # keeps it busy for its whole budget
    errors = []
    runner = threading.Thread(target=first.solve, kwargs=dict(max_iter=300))
    runner.start()
    time.sleep(0.05)
    assert runner.is_alive()
    while runner.is_alive() and not errors:
        for attempt in (lambda: second.solve(max_iter=5), lambda: setattr(p, "x0", np.ones(4)),
                        lambda: p.calc([np.zeros(4)] * (p.T + 1), [np.zeros(1)] * p.T),
                        lambda: p.circular_append(p.running_models[0])):
            try:
                attempt()
            except RuntimeError as e:
                errors.append(str(e))
        break
    runner.join(timeout=120)
    assert len(errors) == 4 and all("being solved" in e for e in errors), errors
    assert second.solve(max_iter=5) in (True, False)  # free again afterwards


# ------------------------------------------------------------------ Ctrl-C
LONG_SOLVE = textwrap.dedent("""
    import sys, time, numpy as np, locomo
    sys.path.insert(0, {tests!r})
    from test_solvers import cartpole_problem
    p = cartpole_problem(T=3000)
    s = locomo.SolverFDDP(p)
    s.th_stop = 0.0
    print("ready", flush=True)
    t0 = time.perf_counter()
    try:
        s.solve(max_iter=100000)
        print("finished", flush=True)
    except KeyboardInterrupt:
        print("interrupted", s.status, s.iter, len(s.xs), int(np.all(np.isfinite(np.array(s.xs)))), flush=True)
""")


def _interrupt_after(cmd, seconds, **kwargs):
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)
    assert proc.stdout.readline().strip().startswith(("ready", "locomo solve")), proc.stderr.read()
    time.sleep(seconds)
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    return proc.returncode, out, err, time.perf_counter() - t0


def test_ctrl_c_interrupts_a_long_solve():
    code, out, err, latency = _interrupt_after(
        [sys.executable, "-c", LONG_SOLVE.format(tests=os.path.dirname(__file__))], 1.0)
    assert "interrupted interrupted" in out, (out, err)
    _, status, iters, nodes, finite = out.split()
    assert int(iters) >= 1 and int(nodes) == 3001 and finite == "1"
    assert latency < 0.5 + 0.5  # the signal is seen within an iteration (plus the process exit)


def test_ctrl_c_in_the_cli_exits_130_without_results(tmp_path):
    code, out, err, _ = _interrupt_after(
        [sys.executable, "-m", "locomo", "solve", "cartpole", "--knots", "3000", "--max-iter", "100000",
         "--quiet", "--out", str(tmp_path)], 1.0)
    assert code == 130, (out, err)
    assert "interrupted" in err
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ feedback gains and policy
def test_policy_is_crocoddyls_convention():
    p = cartpole_problem()
    s = locomo.SolverFDDP(p)
    assert s.solve(max_iter=300)
    t = 10
    x = s.xs[t] + 1e-3 * np.array([1.0, -1.0, 0.5, 0.2])
    u = s.policy(t, x)
    np.testing.assert_allclose(u, s.us[t] - s.K[t] @ (x - s.xs[t]), atol=1e-12)
    # with the right sign the feedback rejects a perturbation: closed loop from a perturbed x0 costs less
    # than the plan's controls open loop (the wrong sign makes it diverge)
    x0 = p.x0 + np.array([0.0, 0.1, 0.0, 0.0])
    m, d = p.running_models[0], p.running_models[0].createData()
    def rollout(feedback):
        x, cost = x0, 0.0
        for t_ in range(p.T):
            u = s.policy(t_, x) if feedback else s.us[t_]
            m.calc(d, x, u)
            cost, x = cost + d.cost, d.xnext.copy()
        return cost
    assert rollout(True) < rollout(False)
    with pytest.raises(ValueError, match="t must be < T"):
        s.policy(p.T, x)
    with pytest.raises(ValueError, match="x has size 3, expected 4"):
        s.policy(0, np.zeros(3))


# ------------------------------------------------------------------ reproducible randomness
def test_seeded_random_states():
    for state in (locomo.StateVector(6), locomo.StateMultibody(robots.load("anymal"))):
        a, b, c = state.rand(seed=3), state.rand(seed=3), state.rand(seed=4)
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, c)
    x = locomo.StateMultibody(robots.load("anymal")).rand(seed=1)
    assert np.linalg.norm(x[3:7]) == pytest.approx(1.0)


# ------------------------------------------------------------------ KKT solver's line search
def test_kkt_converges_on_a_small_biped_walk():
    """Full Newton steps diverged here even from FDDP's optimum; the merit line search converges to it,
    from there and from the quasi-static warm start."""
    from locomo import scenarios

    sc = scenarios.build("talos_legs_walk", knots=4)
    fddp = locomo.SolverFDDP(sc.problem)
    assert fddp.solve(sc.init_xs, sc.init_us, 200)
    kkt = locomo.SolverKKT(sc.problem)
    assert kkt.solve(list(fddp.xs), list(fddp.us), 50), kkt.status_message
    assert kkt.cost == pytest.approx(fddp.cost, rel=1e-7)
    kkt = locomo.SolverKKT(sc.problem)
    assert kkt.solve(sc.init_xs, sc.init_us, 200), kkt.status_message
    assert kkt.cost == pytest.approx(fddp.cost, rel=1e-6)
    assert kkt.gap_norm < 1e-9


# ------------------------------------------------------------------ per-node references
@pytest.mark.parametrize("name", ["anymal_walk", "talos_legs_walk"])
def test_every_gait_node_has_its_own_models(name):
    """Setting one node's reference (MPC, ADMM) never changes another node's."""
    from locomo import scenarios

    p = scenarios.build(name).problem
    models = list(p.running_models) + [p.terminal_model]
    assert len({id(m) for m in models}) == len(models)
    costs = [getattr(getattr(m, "differential", None), "costs", None) for m in models]
    costs = [c for c in costs if c is not None]
    assert len({id(c) for c in costs}) == len(costs)
    residual = costs[7]["stateReg"].residual
    other = costs[8]["stateReg"].residual
    before = np.array(other.reference)
    changed = np.array(residual.reference)
    changed[-1] += 0.01  # a joint velocity
    residual.reference = changed
    np.testing.assert_array_equal(residual.reference, changed)
    np.testing.assert_array_equal(other.reference, before)


def test_receding_horizon_reuses_buffers_and_data():
    cp = locomo.DifferentialActionModelCartpole.with_default_costs(np.array([0.0, np.pi, 0.0, 0.0]), False)
    cycle = [locomo.IntegratedActionModelEuler(cp, 0.03) for _ in range(3)]
    p = locomo.ShootingProblem(np.zeros(4), cycle * 10, cycle[0])
    s = locomo.SolverFDDP(p)
    s.solve(max_iter=20)
    data0 = p.running_datas[0]
    rev = p.revision
    p.circular_append(cycle[0])
    assert p.revision == rev + 1 and p.running_datas[-1] is data0 and p.running_models[0] is cycle[1]
    s.solve(list(s.xs[1:]) + [s.xs[-1]], list(s.us[1:]) + [s.us[-1]], 5)
    p.update_model(3, cycle[2])
    assert p.running_models[3] is cycle[2]
    with pytest.raises(ValueError, match="data was not created by this model"):
        p.update_model(4, cycle[0], cycle[1].createData())
    with pytest.raises(ValueError, match="t must be < T"):
        p.update_model(p.T, cycle[0])


def test_two_contacts_on_one_frame_are_refused_without_damping():
    state = locomo.StateMultibody(robots.load("anymal"))
    actuation = locomo.Actuation.floating_base(state)
    contacts = locomo.ContactSet(state, 12)
    contacts.add("a", locomo.ContactModel3D(state, "LF_FOOT", np.zeros(3), [0.0, 0.0], 12))
    contacts.add("b", locomo.ContactModel3D(state, "LF_FOOT", np.zeros(3), [0.0, 0.0], 12))
    with pytest.raises(ValueError, match="contacts 'a' and 'b' are both on frame 'LF_FOOT'"):
        locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts)


def test_unnormalized_quaternions_are_refused():
    state = locomo.StateMultibody(robots.load("anymal"))
    x = state.zero()
    x[3:7] = 0.0
    with pytest.raises(ValueError, match="reference: its configuration is not normalized"):
        locomo.ResidualState(state, x, 12)
    sc_problem = __import__("locomo.scenarios", fromlist=["build"]).build("anymal_trot").problem
    with pytest.raises(ValueError, match="x0: its configuration is not normalized"):
        sc_problem.x0 = x
    with pytest.raises(ValueError, match=r"init_xs\[0\]: its configuration is not normalized"):
        locomo.SolverFDDP(sc_problem).solve([x] * (sc_problem.T + 1), [], 1)


def test_a_robot_without_joints_is_refused():
    import os

    fixed = robots.load_urdf(os.path.join(robots.robots_dir(), robots.info("anymal").urdf), floating_base=False)
    with pytest.raises(ValueError, match="no joint left"):
        fixed.reduced(list(fixed.joint_names), np.zeros(fixed.nq))


# ------------------------------------------------------------------ the workspace contract
def test_derivatives_hold_with_a_poisoned_workspace():
    """With LOCOMO_POISON_WORKSPACE=1 the per-thread Pinocchio data is overwritten with NaN at the start of
    every node's calc and calcDiff: a residual reading what another node (or its own calc) left there
    would give NaN and fail these finite-difference tests (hard constraints' rows included: an RK4 node's
    constraints read its first stage, which its calc left behind the last one)."""
    here = os.path.dirname(__file__)
    env = dict(os.environ, LOCOMO_POISON_WORKSPACE="1")
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                          os.path.join(here, "test_multibody_dynamics.py"),
                          os.path.join(here, "test_multibody_residuals.py"),
                          os.path.join(here, "test_constraints.py") + "::test_constraint_jacobians_match_finite_differences"],
                         capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:]
    assert " passed" in out.stdout.splitlines()[-1]


def test_nan_in_model_matrices_is_refused():
    A = np.eye(2)
    A[0, 1] = np.nan
    with pytest.raises(ValueError, match="A contains NaN or inf"):
        locomo.ActionModelLQR(A, np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2)), np.zeros(2), np.zeros(2),
                              np.zeros(2))
    state = locomo.StateMultibody(robots.load("anymal"))
    with pytest.raises(ValueError, match="actuation selection contains NaN or inf"):
        locomo.Actuation(state, np.full((18, 12), np.nan))


def test_type_errors_name_the_argument():
    m = locomo.ActionModelUnicycle()
    d = m.createData()
    m.calc(d, [0, 0, 0], [0, 0])  # lists of numbers are arrays
    with pytest.raises(TypeError, match=r"calc\(\): argument 'x' must be a 1-D float array, got None"):
        m.calc(d, None, np.zeros(2))
    with pytest.raises(TypeError, match=r"argument 'x' must be a 1-D float array, got a 2-D float64 array of shape \(3, 1\)"):
        m.calc(d, np.zeros((3, 1)), np.zeros(2))
    # constructors too: lists accepted, implicit conversions kept (int for a float), clear errors
    p = locomo.ShootingProblem([0, 0, 0], [m] * 3, m)
    np.testing.assert_array_equal(p.x0, np.zeros(3))
    cp = locomo.DifferentialActionModelCartpole.with_default_costs(np.zeros(4), False)
    assert locomo.IntegratedActionModelEuler(cp, 1).dt == 1.0
    with pytest.raises(TypeError, match=r"ShootingProblem\(\): argument 'running_models' must be a list"):
        locomo.ShootingProblem(np.zeros(3), m, m)
    with pytest.raises(TypeError, match=r"ActionModelUnicycle\(\): argument 'dt' must be a number, got the string 'a'"):
        locomo.ActionModelUnicycle("a")
    with pytest.raises(TypeError, match=r"argument 'init_xs' must be a list of 1-D float arrays"):
        locomo.SolverFDDP(p).solve("xs", [], 1)
