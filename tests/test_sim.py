"""locomo.sim: MuJoCo models generated from the Pinocchio models, controllers, MPC, `locomo simulate`."""
import json

import numpy as np
import pytest

import locomo
from locomo import cli, gaits, robots
from locomo.sim import controllers, model as sim_model, plan as sim_plan, run as sim_run  # before mujoco: MUJOCO_GL

import mujoco  # noqa: E402


@pytest.fixture(scope="module")
def trot_plan():
    return sim_plan.solve_scenario("anymal_trot")


@pytest.mark.parametrize("name", robots.names())
def test_free_fall_parity(name):
    """MuJoCo's forward dynamics of the generated model = locomo's (Pinocchio ABA with armature), free
    floating, no contact, at random states and torques: accelerations ≤ 1e-9 relative (measured over
    60 states: ≤ 4e-14). iCub's point-mass links get MuJoCo's smallest inertia (2e-15 kg m²) and make
    its mass matrix nearly singular (accelerations off by up to 4e-4 relative over 200 states), so
    there the test checks that MuJoCo's accelerations satisfy Pinocchio's inverse dynamics (RNEA)
    to 1e-5 of the gravity / torque scale (measured ≤ 1e-6)."""
    import pinocchio as pin

    sim = sim_model.build(name)
    m = sim.mj_model
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
    d = mujoco.MjData(m)
    robot = robots.load(name)
    state = locomo.StateMultibody(robot)
    actuation = locomo.Actuation.floating_base(state)
    dam = locomo.DifferentialActionModelFreeFwdDynamics(state, actuation, locomo.CostSum(state, actuation.nu))
    data = dam.createData()
    rng = np.random.default_rng(3)
    lo, hi = np.array(robot.lower_position_limit), np.array(robot.upper_position_limit)
    worst = 0.0
    for _ in range(3):
        x = np.array(state.rand())
        q = x[:robot.nq]
        finite = np.isfinite(lo) & np.isfinite(hi) & (np.arange(robot.nq) >= 7)
        q[finite] = rng.uniform(lo[finite], hi[finite])
        x[:robot.nq] = q
        x[robot.nq:] = rng.normal(size=robot.nv)
        u = rng.normal(size=actuation.nu) * 5
        dam.calc(data, x, u)
        a = np.array(data.xout)
        qpos, qvel = sim_model.to_mujoco(x, robot.nq)
        d.qpos[:], d.qvel[:] = qpos, qvel
        d.ctrl[:] = 0
        d.qfrc_applied[:] = 0
        d.qfrc_applied[6:] = u
        mujoco.mj_forward(m, d)
        a_mj = sim_model.acceleration_from_mujoco(qpos, qvel, d.qacc)
        if name == "icub":
            pm, pd = sim.pin_model, sim.pin_model.createData()
            tau = pin.rnea(pm, pd, x[:robot.nq], x[robot.nq:], a_mj)
            scale = max(1.0, np.abs(pin.computeGeneralizedGravity(pm, pd, x[:robot.nq])).max(), np.abs(u).max())
            worst = max(worst, np.abs(tau - np.concatenate([np.zeros(6), u])).max() / scale)
        else:
            worst = max(worst, np.abs(a - a_mj).max() / max(1.0, np.abs(a).max()))
        # the state conversion goes both ways
        assert np.allclose(sim_model.from_mujoco(qpos, qvel), x, atol=1e-12) or \
            np.allclose(state.diff(x, sim_model.from_mujoco(qpos, qvel)), 0, atol=1e-12)
    assert worst <= (1e-5 if name == "icub" else 1e-9), worst


@pytest.mark.parametrize("name", ["anymal", "solo12", "talos_legs"])
def test_feet_touch_the_floor_at_x0(name):
    sim = sim_model.build(name)
    d = mujoco.MjData(sim.mj_model)
    robot = robots.load(name)
    x0 = np.concatenate([robot.reference_configuration(robots.info(name).reference), np.zeros(robot.nv)])
    d.qpos[:], d.qvel[:] = sim_model.to_mujoco(x0, robot.nq)
    mujoco.mj_forward(sim.mj_model, d)
    floor = mujoco.mj_name2id(sim.mj_model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    for foot in robots.feet(name):
        geom = mujoco.mj_name2id(sim.mj_model, mujoco.mjtObj.mjOBJ_GEOM, f"{foot}_geom")
        distance = mujoco.mj_geomDistance(sim.mj_model, d, floor, geom, 1.0, None)
        assert abs(distance) < 1e-6, (foot, distance)
    assert max(abs(v) for v in sim.foot_offsets.values()) < 1e-3


def test_policy_sign_matches_a_resolve():
    """The Riccati policy predicts the re-solved control from a perturbed start (LQR: exact)."""
    model = locomo.ActionModelLQR.random(12, 6, seed=0)
    x0 = np.zeros(12)
    problem = locomo.ShootingProblem(x0, [model] * 20, model)
    solver = locomo.SolverDDP(problem)
    solver.solve([x0] * 21, [np.zeros(6)] * 20, 10)
    dx = np.random.default_rng(0).normal(size=12) * 1e-2
    predicted = controllers.policy(solver, 0, x0 + dx)
    problem2 = locomo.ShootingProblem(x0 + dx, [model] * 20, model)
    solver2 = locomo.SolverDDP(problem2)
    solver2.solve([x0 + dx] * 21, [np.zeros(6)] * 20, 10)
    assert np.allclose(predicted, solver2.us[0], atol=1e-8), (predicted, solver2.us[0])
    assert np.abs(predicted - solver.us[0]).max() > 1e-4  # the feedback does something


def test_standing_robot_stays_up():
    """The standing controller (joint PD around the final state + the torques that hold it still) keeps
    ANYmal and Talos' legs standing still 0.5 s past a short standing plan."""
    for name in ("anymal", "talos_legs"):
        plan = sim_plan.standing_plan(name, duration=0.1, dt=0.01)
        arrays, summary = sim_run.simulate(plan, "pd", duration=0.6)
        assert not summary["fell"], summary
        assert summary["final_base_error_m"] < 5e-3, summary
        assert summary["max_slip_m"] < 5e-3, summary
        assert summary["max_torque_ratio"] < 1.0
        assert np.abs(arrays["xs"][-1][plan.state.nq:]).max() < 0.05  # at rest
        # standing still stays inside the friction cone (the splayed legs push the feet apart: ANYmal
        # asks 0.62 μ) and never pulls on the ground
        assert 0 < summary["plan_max_friction_ratio"] < 1 and summary["plan_pulling_contacts"] == 0


def test_trot_under_mpc(trot_plan):
    """A trot executes under MPC without falling and ends near the plan; open loop, the same plan falls."""
    arrays, summary = sim_run.simulate(trot_plan, "mpc", duration=trot_plan.duration + 0.2)
    assert not summary["fell"], summary
    assert summary["final_base_error_m"] < 0.03, summary
    assert summary["max_torque_ratio"] < 1.0
    assert summary["mpc_ticks"] == round((trot_plan.duration + 0.2) / 0.01)  # one per 10 ms node
    assert arrays["xs"].shape == arrays["xs_plan"].shape
    # the base moved forward with the plan
    planned = trot_plan.xs[-1][0] - trot_plan.xs[0][0]
    assert planned > 0.05
    assert abs(arrays["xs"][-1][0] - arrays["xs"][0][0] - planned) < 0.01


def test_mpc_shifted_problem_equals_rebuilt(trot_plan):
    """Shifting the horizon (problem.circular_append, update_model for the bipeds' partial first node)
    gives the trajectory that rebuilding it gives."""
    from locomo.sim import mpc

    if not hasattr(locomo.ShootingProblem, "circular_append"):
        pytest.skip("this build has no ShootingProblem.circular_append")
    for plan, duration in ((trot_plan, 0.15), (sim_plan.solve_scenario("talos_legs_walk"), 0.1)):
        runs = []
        for reuse in (False, True):
            sm = sim_model.build(plan.robot_name, plan.xs[0])
            ctrl = mpc.MPC(plan, sm, duration)
            ctrl.reuse_problem = ctrl.reuse_solver = reuse
            runs.append(sim_run.simulate(plan, ctrl, duration=duration, sim_model=sm)[0]["xs"])
        # the same up to rounding (two solves of one problem already differ by ~1e-9); a node off by
        # one would differ by ~1e-2
        assert np.abs(runs[0] - runs[1]).max() < 1e-6, plan.name


def test_biped_mpc_ticks_inside_nodes():
    """Talos' 30 ms nodes: MPC ticks every 15 ms, the horizon starting inside a node."""
    plan = sim_plan.solve_scenario("talos_legs_walk")
    arrays, summary = sim_run.simulate(plan, "mpc", duration=0.3)
    assert summary["mpc_period_s"] == pytest.approx(0.015)
    assert summary["mpc_ticks"] == 20
    assert not summary["fell"] and summary["max_base_error_m"] < 0.02, summary


def test_torque_limited_plan(trot_plan):
    """--torque-limits: effort limits as control bounds, Box-FDDP. The trot stays within ANYmal's
    80 N m, so the bounded plan is the unbounded one; the MPC uses the box solver too."""
    from locomo.sim import mpc

    plan = sim_plan.solve_scenario("anymal_trot", torque_limits=True)
    assert plan.torque_limits and plan.solver.status == "converged", plan.solver.status_message
    assert plan.solver.cost == pytest.approx(trot_plan.solver.cost, rel=1e-6)
    assert max(np.abs(u).max() for u in plan.us if len(u)) <= 80.0
    assert all(m.has_control_bounds for m in plan.problem.running_models if m.nu)
    ctrl = mpc.MPC(plan, sim_model.build("anymal", plan.xs[0]), 0.1)
    assert ctrl.solver_class is locomo.SolverBoxFDDP


@pytest.fixture(scope="module")
def constrained_jump_plan():
    return sim_plan.solve_scenario("anymal_jump", constrained=True)


def test_constrained_jump_stands_under_mpc(constrained_jump_plan):
    """--constrained: the hard-constrained plan (SolverCSQP) within the torque and friction limits, and
    MPC on the same constraints (SolverCSQP on the window's first nodes, standing nodes after the plan
    constrained too); the ANYmal jump, whose published plan falls under MPC, then lands and stands (final
    base error < 3 cm), its feet slipping < 1 cm (measured: 0.1 cm, 0.3 cm). The Riccati policy between
    ticks asks up to 1.9 × the limits before the controller saturates it at them (the actuators' clip:
    the same torques reach the robot), where MPC on the unconstrained plan asks 27000 ×. Its ticks: a
    median of ≤ 10 ADMM iterations (measured 4) and ≤ 40 ms CPU (measured 14–16 ms on the loaded 2-core
    machine; FDDP's MPC on the published plan 20 ms in the same run) where the former setting (every node
    constrained, 2 SQP iterations, QPs to 1e-3) took 30–430 ADMM iterations and 14–190 ms."""
    from locomo import sim
    from locomo.sim import mpc

    plan = constrained_jump_plan
    assert plan.torque_limits and plan.solver.status == "converged", plan.solver.status_message
    assert isinstance(plan.solver, locomo.SolverCSQP) and plan.solver.constraint_violation <= 1e-6
    controller = mpc.MPC(plan, sim_model.build("anymal", plan.xs[0]), 0.1)
    assert controller.solver_class is locomo.SolverCSQP and controller.max_iter == mpc.CSQP_MAX_ITER
    assert controller.constrained_nodes == mpc.CSQP_CONSTRAINED_NODES
    assert controller.models[-1].nc > 0   # the standing nodes after the plan
    _, report = sim.simulate(plan, "mpc")
    assert not report["fell"] and report["final_base_error_m"] < 0.03, report
    assert report["max_torque_ratio"] <= 1 + 1e-9 and report["max_slip_m"] < 0.01, report
    assert report["mpc_policy_max_torque_ratio"] > 1.0   # the saturation acts
    assert report["mpc_qp_iterations_median"] <= 10 and report["mpc_cpu_ms_median"] <= 40, report


def test_constrained_window_nodes(constrained_jump_plan):
    """Constrained MPC's window: the hard constraints on its first `constrained_nodes` nodes, the same
    nodes without their stack after them (costs and torque bounds kept), after shifting it as after
    rebuilding it; bad values raise."""
    from locomo.sim import mpc

    plan = constrained_jump_plan
    sm = sim_model.build("anymal", plan.xs[0])
    ctrl = mpc.MPC(plan, sm, 0.5, constrained_nodes=3)
    for s in (0, 1, 4, 30):   # shifted by 1, 3, 26 nodes
        problem, end = ctrl.window_problem(plan.xs[0], s)
        ctrl.start = s   # as a tick does
        nodes = problem.running_models
        assert [m.nc > 0 for m in nodes[:3]] == [m.nc > 0 for m in ctrl.models[s:s + 3]], s
        assert any(m.nc > 0 for m in ctrl.models[s + 3:end])   # the plan's nodes there are constrained …
        # … not the window's (touchdowns keep their impulses' friction cones)
        assert all(m.nc == 0 and m.has_control_bounds for m in nodes[3:] if not hasattr(m, "impulses")), s
        assert problem.terminal_model.nc == 0
        for i, m in enumerate(nodes):   # the same dynamics and costs as the plan's node
            assert getattr(m, "differential", None) is getattr(ctrl.models[s + i], "differential", None)
        rebuilt = mpc.MPC(plan, sm, 0.5, constrained_nodes=3)
        problem2, _ = rebuilt.window_problem(plan.xs[0], s)
        assert [m.nc for m in problem2.running_models] == [m.nc for m in nodes]
    with pytest.raises(ValueError, match="constrained_nodes"):
        mpc.MPC(plan, sm, 0.5, constrained_nodes=-1)


def test_mpc_nodes_keep_rk4_steps():
    """MPC's rebuilt nodes (a constrained node without its stack, a partial first node) keep the node's
    integrator, RK4 steps per node and torque bounds: over the node's own dt, the same transition."""
    from locomo.sim import mpc

    builder = gaits.QuadrupedGait(robots.load("solo12"), integrator="rk4", constrained=True)
    builder.rk4_steps = 3
    node = builder.support_node(0.02, builder.feet)
    assert node.steps == 3 and node.nc > 0 and node.has_control_bounds
    ctrl = mpc.MPC.__new__(mpc.MPC)   # only what partial_node reads
    ctrl.models, ctrl.times, ctrl.constrained_nodes = [node], np.array([0.0, 0.02]), 1
    x = builder.x_default.copy()
    x[builder.state.nq:] = np.random.default_rng(0).normal(size=builder.state.nv)   # a fast transition
    u = np.asarray(node.quasi_static(node.createData(), builder.x_default))
    data = node.createData()
    node.calc(data, x, u)
    for copy, nc in ((mpc.MPC._soft(node), 0), (ctrl.partial_node(0, 0.0), node.nc)):
        assert type(copy) is type(node) and copy.steps == 3 and copy.nc == nc, type(copy)
        assert np.array_equal(copy.u_lb, node.u_lb) and np.array_equal(copy.u_ub, node.u_ub)
        d = copy.createData()
        copy.calc(d, x, u)
        # the same steps: equal to rounding (one RK4 step instead of three: off by ~1e-5, measured)
        assert np.abs(np.asarray(builder.state.diff(data.xnext, d.xnext))).max() < 1e-12
    assert ctrl.partial_node(0, 0.01).steps == 3


def test_constrained_biped_jump_is_shorter():
    """talos_legs_jump's constrained variant (gaits.BipedGait.jumping): a quarter of the flight (4 nodes of
    30 ms instead of 16; its apex and length scaled with it), as many landed nodes as push-off ones, every node
    constrained; the published jump's phases unchanged (its costs: tests/test_gaits.py's parity)."""
    from locomo import scenarios

    def phases(problem):
        kinds = []
        for m in problem.running_models:
            kinds.append("impulse" if hasattr(m, "impulses") else
                         "flight" if not m.differential.contacts.active_names else "ground")
        return kinds

    published = scenarios.build("talos_legs_jump").problem
    constrained = scenarios.build("talos_legs_jump", constrained=True).problem
    for problem, flight, landed in ((published, 16, 5 - 1), (constrained, 4, 10 - 1)):
        kinds = phases(problem)   # the last landed node is the terminal one
        assert kinds == ["ground"] * 10 + ["flight"] * flight + ["impulse"] + ["ground"] * landed, kinds
    assert all(m.nc > 0 for m in constrained.running_models) and published.running_models[0].nc == 0


def test_constrained_biped_jump_stands_under_mpc():
    """The hop lands and stands under constrained MPC within the effort limits, on a 1 s horizon
    (mpc.BIPED_JUMP_HORIZON_S). Which plan SolverCSQP reaches varies with the rounding (the process's memory
    layout; docs/simulation.md): on the former 0.5 s horizon 2 of 8 layouts stood within 3 cm (the plans of
    50 and 75 SQP iterations fell at 1.36-1.59 s); on 1 s, 27 of 27 (the 4 plans of 48, 50, 59 and 75
    iterations), 1.0-2.2 cm off."""
    from locomo.sim import mpc

    plan = sim_plan.solve_scenario("talos_legs_jump", constrained=True)
    controller = mpc.MPC(plan, sim_model.build(plan.robot_name, plan.xs[0]), 0.1)
    assert controller.H * float(np.max(plan.dts)) >= mpc.BIPED_JUMP_HORIZON_S
    _, s = sim_run.simulate(plan, "mpc")
    assert s["max_torque_ratio"] <= 1 + 1e-9, s
    assert not s["fell"] and s["final_base_error_m"] <= 0.03, s


def test_solo12_trot_stands_only_under_constrained_mpc():
    """Solo12's trot slips and falls under FDDP's MPC (soft friction cones, measured: fell at 0.32 s, 17 cm
    of slip) and stands under MPC on the hard friction cones (0.1 cm, 0.5 cm of slip)."""
    from locomo import sim

    _, free = sim.simulate(sim_plan.solve_scenario("solo12_trot"), "mpc")
    _, hard = sim.simulate(sim_plan.solve_scenario("solo12_trot", constrained=True), "mpc")
    assert free["fell"]
    assert not hard["fell"] and hard["final_base_error_m"] < 0.03 and hard["max_slip_m"] < 0.02, hard


def test_open_loop_trot_falls(trot_plan):
    _, summary = sim_run.simulate(trot_plan, "open-loop", duration=trot_plan.duration + 0.5)
    assert summary["fell"]
    assert summary["fell_reason"] in ("tilt", "base height")


def test_bad_input(trot_plan):
    with pytest.raises(ValueError, match="controller"):
        sim_run.simulate(trot_plan, "lqg", duration=0.1)
    with pytest.raises(ValueError, match="duration"):
        sim_run.simulate(trot_plan, "pd", duration=-1.0)
    with pytest.raises(ValueError, match="duration"):
        sim_run.simulate(trot_plan, "pd", duration=float("nan"))
    with pytest.raises(ValueError, match="unknown robot"):
        sim_model.build("anymall")
    with pytest.raises(ValueError, match="x0"):
        sim_model.build("anymal", np.zeros(3))
    with pytest.raises(ValueError, match="timestep"):
        sim_model.build("anymal", timestep=0.0)
    with pytest.raises(ValueError, match="no robot"):
        sim_plan.solve_scenario("cartpole")
    with pytest.raises(ValueError, match="unknown scenario"):
        sim_plan.solve_scenario("anymal_trott")
    with pytest.raises(ValueError, match="max_iter"):
        sim_plan.solve_scenario("anymal_trot", max_iter=-1)
    with pytest.raises(TypeError, match="plan must be"):
        sim_run.simulate("anymal_trot", "pd", duration=0.1)
    with pytest.raises(ValueError, match="horizon"):
        from locomo.sim import mpc
        mpc.MPC(trot_plan, sim_model.build("anymal", trot_plan.xs[0]), 1.0, horizon=0.0)
    with pytest.raises(ValueError, match="width"):
        from locomo.sim import report
        report.render_gif(trot_plan, {"xs": np.zeros((1, 37))}, "x.gif", width=0)


def run_cli(argv, capsys):
    rc = cli.main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_bad_input(tmp_path, capsys):
    for argv, needle in ((["simulate", "anymal_trott"], "unknown scenario"),
                         (["simulate", "cartpole"], "no robot"),
                         (["simulate", "anymal_trot", "--duration", "-2"], "--duration"),
                         (["simulate", "anymal_trot", "--duration", "1e9"], "--duration"),
                         (["simulate", str(tmp_path / "missing.npz")], "not found")):
        rc, out, err = run_cli(argv, capsys)
        assert rc == 2, (argv, err)
        assert needle in err and len(err.strip().splitlines()) == 1, err
    rc, _, err = run_cli(["simulate", "anymal_trot", "--controller", "lqg"], capsys)
    assert rc == 2 and "invalid choice" in err


def test_cli_simulates_a_results_file(tmp_path, capsys):
    """`locomo solve` then `locomo simulate RESULTS.npz`: a report in JSON next to the arrays."""
    assert cli.main(["solve", "anymal_trot", "--quiet", "--out", str(tmp_path)]) == 0
    rc, out, err = run_cli(["simulate", str(tmp_path / "anymal_trot.npz"), "--controller", "pd",
                            "--duration", "0.3", "--out", str(tmp_path), "--no-plots"], capsys)
    assert rc == 0, err
    report = json.loads((tmp_path / "anymal_trot_sim_pd.json").read_text())
    assert report["controller"] == "pd" and report["simulated_s"] == pytest.approx(0.3)
    assert not report["fell"] and report["max_base_error_m"] < 0.05
    arrays, summary = locomo.results.load(tmp_path / "anymal_trot_sim_pd.npz")
    assert arrays["xs"].shape[1] == 37 and summary["run_id"] == report["run_id"]
    rc, _, err = run_cli(["simulate", str(tmp_path / "anymal_trot_sim_pd.npz")], capsys)
    assert rc == 2 and "not a plan" in err


def test_gif_renders_the_robot(tmp_path):
    """Off-screen rendering (EGL) of a short simulation: frames that show something and change."""
    from PIL import Image

    from locomo.sim import report

    plan = sim_plan.standing_plan("anymal", duration=0.1, dt=0.01)
    arrays, summary = sim_run.simulate(plan, "open-loop", duration=0.3)
    path = report.render_gif(plan, arrays, str(tmp_path / "a.gif"), width=96, height=72, fps=25)
    gif = Image.open(path)
    assert gif.n_frames >= 5
    first = np.asarray(gif.convert("RGB"), dtype=float)
    gif.seek(gif.n_frames - 1)
    last = np.asarray(gif.convert("RGB"), dtype=float)
    assert first.std() > 5  # not a blank image
    png = report.plot(arrays, summary, str(tmp_path / "a.png"))
    assert Image.open(png).size[0] > 100
    assert last.shape == first.shape


def test_results_file_gains(tmp_path, trot_plan):
    """A results file's "K" (Crocoddyl's sign) gives the solver's own policy."""
    from locomo import results
    from locomo.sim import command

    K = [np.asarray(k) for k in trot_plan.solver.K]
    if not hasattr(trot_plan.solver, "policy"):  # before the switch to Crocoddyl's sign
        K = [-k for k in K]
    results.save(str(tmp_path), "anymal_trot", {"xs": np.array(trot_plan.xs), "us": list(trot_plan.us), "K": K},
                 {"scenario": "anymal_trot", "dt": 0.01})
    plan = command.load_plan(str(tmp_path / "anymal_trot.npz"))
    assert plan.gains is not None and len(plan.gains) == len(plan.us)
    state = trot_plan.state
    x = state.integrate(trot_plan.xs[3], np.full(state.ndx, 1e-3))
    u_file = controllers.policy(plan.solver, 3, x, x_ref=plan.xs[3], gains=plan.gains, u_ref=plan.us[3])
    u_solver = controllers.policy(trot_plan.solver, 3, x)
    assert np.abs(u_file - trot_plan.us[3]).max() > 1e-3   # the feedback acts
    assert np.allclose(u_file, u_solver, atol=1e-9)
