"""Dynamic maneuvers (issue 19): each converges from the trivial warm start and does what it should."""
import numpy as np
import pytest

import locomo
from locomo import scenarios
from locomo.scenarios import maneuvers as M


def solve(maneuver, max_iter=None):
    solver = locomo.SolverFDDP(maneuver.problem)
    solver.solve(maneuver.init_xs, maneuver.init_us, max_iter or maneuver.max_iter)
    return solver


@pytest.fixture(scope="module", params=["anymal", "talos_legs"])
def jump(request):
    """The box jumps with a symplectic Euler flight at dt (fast; the Talos-legs scenario flies by RK4 at dt/12)"""
    params = M.ANYMAL_JUMP_OBSTACLE_EULER if request.param == "anymal" else M.TALOS_LEGS_JUMP_OBSTACLE_EULER
    maneuver = M.jump_obstacle(request.param, **params)
    solver = solve(maneuver)
    return maneuver, solver, M.metrics(maneuver, solver)


def test_jump_obstacle_converges_and_clears_the_box(jump):
    maneuver, solver, m = jump
    assert solver.status == "converged", solver.status_message
    assert m["iterations"] < 150
    assert m["landing_error"] < 0.01  # feet on their targets within 1 cm
    assert m["feet_crossed_box"]
    assert m["box_clearance"] >= 0.02  # every foot over the box is above it (clearance barrier: 3 cm)
    assert m["peak_torque_over_limit"] < 1.05  # torque barrier: at the limit, not beyond
    assert solver.gap_norm < 1e-6


def test_joint_velocity_ratio_against_the_urdf(jump):
    """peak_joint_velocity_over_limit: the joints' |v| over the URDF's velocity limits (not the base's)."""
    maneuver, solver, m = jump
    robot = maneuver.builder.robot
    limit = np.asarray(robot.velocity_limit)[6:]
    expected = max(np.max(np.abs(np.asarray(x)[robot.nq + 6:]) / limit) for x in solver.xs)
    assert m["peak_joint_velocity_over_limit"] == pytest.approx(expected, rel=1e-12)
    assert m["peak_joint_velocity_over_limit"] > 0.1  # a jump moves its legs


def test_jump_obstacle_flight_conserves_angular_momentum(jump):
    maneuver, solver, m = jump
    # the plan's torques re-simulated by RK4 at dt/50 conserve L about the CoM, node by node and over
    # the whole flight ...
    assert m["flight_angular_momentum_rollout_drift"] < 1e-6
    assert m["flight_open_loop_momentum_drift"] < 1e-6
    # ... the plan's symplectic Euler states don't exactly (an O(dt) discretization error)
    assert 1e-4 < m["flight_angular_momentum_plan_drift"] < 0.3


def test_jump_obstacle_rk4_flight_substeps():
    """RK4 in flight at dt/4 (4 × the flight nodes): the plan's L drift falls from 0.09 (Euler) to ~2e-5."""
    params = dict(M.TALOS_LEGS_JUMP_OBSTACLE_EULER, flight_integrator="rk4", flight_substeps=4)
    maneuver = M.jump_obstacle("talos_legs", **params)
    assert len(maneuver.flight_nodes) == 2 * 6 * 4
    models = maneuver.problem.running_models
    assert models[maneuver.flight_nodes[0]].dt == pytest.approx(0.03 / 4)
    assert isinstance(models[maneuver.flight_nodes[0]], locomo.IntegratedActionModelRK4)
    assert isinstance(models[0], locomo.IntegratedActionModelEuler)  # the ground phases keep the gait's
    solver, log = M.solve_maneuver(maneuver)
    m = M.metrics(maneuver, solver)
    assert solver.status == "converged" and m["landing_error"] < 0.01
    assert m["flight_angular_momentum_plan_drift"] < 1e-4
    assert m["flight_local_orientation_error_deg"] < 0.05  # Euler: 13.7°


def test_jump_obstacle_barrier_is_what_lifts_the_feet():
    """The same jump over a 1 mm box without clearance: the feet pass the box's place lower."""
    def foot_height_over_box(maneuver):
        solver = solve(maneuver)
        assert solver.status == "converged"
        return M.metrics(maneuver, solver)["box_clearance"] + maneuver.box.height

    high = foot_height_over_box(M.jump_obstacle("talos_legs", **M.TALOS_LEGS_JUMP_OBSTACLE_EULER))
    low = foot_height_over_box(M.jump_obstacle("talos_legs", **dict(M.TALOS_LEGS_JUMP_OBSTACLE_EULER,
                                                                        box_height=0.001, clearance=0.0)))
    assert high >= 0.05 + 0.02 and low < high - 0.02


@pytest.mark.parametrize("argument, value", [
    ("box_height", -0.1), ("box_depth", 0.0), ("jump_length", float("nan")), ("dt", 0.0),
    ("flying_knots", 0), ("ground_knots", 2.5), ("torque_weight", -1.0), ("box_gap", "far"),
    ("flight_integrator", "rk45"), ("flight_substeps", 0), ("flight_edge_substeps", 0), ("cone_mu_share", 1.5),
    ("cone_weight", -1.0), ("cone_min_force", float("nan")), ("guard_weight", -1.0), ("torque_share", 0.0),
    ("max_iter", 0), ("box_guards", "all")])
def test_jump_obstacle_bad_parameters(argument, value):
    params = dict(M.TALOS_LEGS_JUMP_OBSTACLE, **{argument: value})
    with pytest.raises(ValueError, match=argument):
        M.jump_obstacle("talos_legs", **params)


def test_jump_obstacle_too_short_for_the_box():
    with pytest.raises(ValueError, match="jump_length"):
        M.jump_obstacle("anymal", **dict(M.ANYMAL_JUMP_OBSTACLE, jump_length=0.5))


@pytest.mark.parametrize("name", ["talos_legs_jump_obstacle", "anymal_jump_obstacle"])
def test_jump_scenario_conserves_momentum_within_the_limits(name):
    """The registered box jumps (RK4 flights at 2.5 ms, stiff box guards, barriers with margins), solved
    from the trivial warm start as `locomo solve` does: the plan's own flight states conserve L to 1e-6
    (6e-7 measured; 0.09 and 0.16 with the Euler flights), inside the exact friction cone and the effort
    limits, over the box and on their targets. ~7 s (Talos legs, 164 nodes) and ~20 s (ANYmal, 258).
    ANYmal's plan executes in MuJoCo under riccati-stance (~1 s)."""
    assert name in scenarios.names()
    robot, params = {"talos_legs_jump_obstacle": ("talos_legs", M.TALOS_LEGS_JUMP_OBSTACLE),
                     "anymal_jump_obstacle": ("anymal", M.ANYMAL_JUMP_OBSTACLE)}[name]
    maneuver = M.jump_obstacle(robot, name=name, **params)
    sc = maneuver.scenario()  # what scenarios.build(name) returns
    assert not sc.constrained
    solver = locomo.SolverFDDP(sc.problem)
    solver.solve(sc.init_xs, sc.init_us, sc.max_iter)
    assert solver.status == "converged", solver.status_message
    m = {k[len("maneuver_"):]: v for k, v in sc.extras(solver).items() if k.startswith("maneuver_")}
    assert m["flight_angular_momentum_plan_drift"] <= 1e-6
    assert m["flight_angular_momentum_rollout_drift"] < 1e-6
    assert m["min_friction_margin"] >= -1e-6
    assert m["peak_torque_over_limit"] <= 1 + 1e-6
    assert m["landing_error"] < 0.01
    assert m["feet_crossed_box"] and m["box_clearance"] >= 0.01  # 3.7 cm measured (guard: 3 cm)
    assert m["flight_open_loop_orientation_error_deg"] < 0.05  # the Euler flight: 25.6°
    assert sc.extras(solver)["contact_force_world"].shape[0] == sc.problem.T
    if robot == "anymal":
        # MuJoCo: the Riccati policy on the ground and the joints' PD in flight land it and stand (feet
        # 0.9 cm off their targets, tilt ≤ 3.5°); the Riccati policy in flight too tips it over 45° after
        # the landing, asking 1250 × the effort limits
        r = M.simulate(maneuver, solver, "riccati-stance")
        assert r["executes"] and r["controller"] == "riccati-stance"
        assert r["final_foot_error_m"] < 0.03 and r["max_tilt_after_landing_deg"] < 10 and r["max_torque_ratio"] < 5
        r = M.simulate(maneuver, solver, "riccati")
        assert not r["executes"] and r["fell_reason"] == "tilt" and r["max_torque_ratio"] > 100


def test_constrained_anymal_jump_meets_its_hard_constraints():
    """constrained=True: FDDP from the trivial warm start, then SolverCSQP from its solution, on the ANYmal
    jump with its flight at dt (90 nodes; the scenario's 2.5-ms flight takes minutes): the exact friction
    cones, the torque limits and the box guards hold as hard constraints. ~20 s of CPU (60 s under load)."""
    maneuver = M.jump_obstacle("anymal", **dict(M.ANYMAL_JUMP_OBSTACLE, flight_substeps=1, flight_edge_substeps=1,
                                                constrained=True))
    solver, log = M.solve_maneuver(maneuver)
    assert isinstance(solver, locomo.SolverCSQP)
    assert [status for status, _, _ in log] == ["converged", "converged"], solver.status_message  # FDDP, CSQP
    assert solver.relative_kkt and solver.constraint_violation <= 1e-6
    assert solver.kkt <= solver.termination_tolerance * solver.kkt_scale
    m = M.metrics(maneuver, solver)
    assert m["min_friction_margin"] >= -1e-6
    assert m["peak_torque_over_limit"] <= 1 + 1e-6
    assert m["landing_error"] < 0.01 and m["feet_crossed_box"]
    assert m["box_clearance"] >= 0.03 - 1e-6  # a foot over the box is in a node whose guard holds it 3 cm above


def test_box_guard_behind_above_past():
    box = M.Box(1.0, 0.2, 0.1)
    lb, ub = M.box_guard(box, 0.8, 0.1, 0.03)  # the nominal foot's front edge (0.9) before the box
    assert ub[0] == pytest.approx(1.0 - 0.1 - 0.005) and np.all(np.isinf(lb)) and np.all(np.isinf(ub[1:]))
    lb, ub = M.box_guard(box, 0.95, 0.1, 0.03)  # overlapping: above it
    assert lb[2] == pytest.approx(0.13) and np.all(np.isinf(ub)) and np.all(np.isinf(lb[:2]))
    lb, ub = M.box_guard(box, 1.31, 0.1, 0.03)  # its rear edge (1.21) past the box
    assert lb[0] == pytest.approx(1.2 + 0.1 + 0.005) and np.all(np.isinf(ub))


def test_jump_obstacle_guards_every_flight_node_and_its_constrained_variant():
    """Every flight node guards every foot; constrained=True adds the hard constraints for SolverCSQP: the
    guards as box sets, the gaits' friction cones (supports and impulses), joint and torque limits."""
    params = dict(M.TALOS_LEGS_JUMP_OBSTACLE_EULER, flight_edge_substeps=3, box_guards="every")
    free = M.jump_obstacle("talos_legs", **params)
    assert not free.constrained and isinstance(free.solver(), locomo.SolverFDDP)
    assert len(free.flight_nodes) == 12 - 2 + 2 * 3
    models = free.problem.running_models
    assert sum(models[k].dt for k in free.flight_nodes) == pytest.approx(12 * 0.03)
    feet = free.builder.feet
    for k in free.flight_nodes:
        names = models[k].differential.costs.names
        assert all(f"{f}_overBox" in names for f in feet)
        assert models[k].constraints is None
    m = M.jump_obstacle("talos_legs", constrained=True, **params)
    assert m.constrained and isinstance(m.solver(), locomo.SolverCSQP)
    models = m.problem.running_models
    for k in m.flight_nodes:
        assert all(f"{f}_boxGuard" in models[k].constraints.names for f in feet)
        assert np.all(np.isfinite(models[k].u_ub))
    assert all(f"{f}_contact_friction" in models[0].constraints.names for f in feet)
    touchdown = models[m.flight_nodes[-1] + 1]
    assert all(f"{f}_impulse_friction" in touchdown.constraints.names for f in feet)


ASTRONAUT_SHORT = dict(turn=30.0, duration=2.0, dt=0.1, stages=1)


@pytest.fixture(scope="module")
def astronaut_short():
    """A short reorientation (30° in 2 s, 20 nodes) in zero gravity, the momentum term stiffened to 1e6
    for a last solve as in TALOS_ASTRONAUT; the full 360° runs in bench/maneuvers.py."""
    maneuver = M.astronaut("talos", final_momentum_weight=1e6, **ASTRONAUT_SHORT)
    solver, log = M.solve_maneuver(maneuver)
    return maneuver, solver, M.metrics(maneuver, solver), log


def test_astronaut_turns_with_zero_angular_momentum(astronaut_short):
    maneuver, solver, m, log = astronaut_short
    assert [status for status, _, _ in log] == ["converged"] * 2  # the solve, then the stiffer one
    assert m["rotation_error_deg"] < 1.0
    assert abs(m["turned_deg"] - 30.0) < 1.0
    assert abs(m["final_rotation_deg"][2] - 30.0) < 1.0
    assert m["final_velocity_norm"] < 1e-2  # rest to rest
    assert m["peak_torque_over_limit"] <= 1.01
    # the plan's torques re-simulated at dt/50 (RK4) keep L about the CoM at zero: ≤ 1e-6 of the
    # angular momentum the joints carry
    assert m["flight_angular_momentum_rollout_drift"] < 1e-6
    # and so do the plan's own states (5e-7 measured; 5e-4 without the stiffer solve)
    assert m["flight_angular_momentum_plan_drift"] < 1e-6


def test_astronaut_momentum_over_time(astronaut_short):
    """L about the CoM at every node ≤ 1e-6 × the largest angular momentum the joints carry (≈ 2 kg m²/s)."""
    maneuver, solver, m, log = astronaut_short
    b = maneuver.builder
    ev = M._momentum_evaluator(b.state)
    xs = [np.asarray(x) for x in solver.xs]
    L = np.array([np.linalg.norm(ev.calc(x).r[3:]) for x in xs])
    joints = []
    for x in xs:
        y = x.copy()
        y[b.robot.nq: b.robot.nq + 6] = 0.0
        joints.append(np.linalg.norm(ev.calc(y).r[3:]))
    assert 0.5 < max(joints) < 10.0
    assert np.max(L) < 1e-6 * max(joints)


def test_astronaut_without_stiffer_momentum_drifts():
    """The momentum weight 1e3 alone: the plan pumps L through the Euler discretization (5e-4)."""
    maneuver = M.astronaut("talos", **ASTRONAUT_SHORT)
    assert not maneuver.passes
    solver, log = M.solve_maneuver(maneuver)
    assert 1e-4 < M.metrics(maneuver, solver)["flight_angular_momentum_plan_drift"] < 1e-2


def test_astronaut_is_in_zero_gravity():
    """Zero torques from rest: nothing moves in zero gravity; under the Earth's the base falls."""
    maneuver = M.astronaut("talos", **ASTRONAUT_SHORT)
    assert np.array_equal(maneuver.builder.robot.gravity, np.zeros(3))
    assert maneuver.builder.robot.name == "talos"
    x0 = maneuver.init_xs[0]
    xs = maneuver.problem.rollout(maneuver.init_us)
    assert max(np.max(np.abs(np.asarray(x) - x0)) for x in xs) < 1e-12
    earth = M.astronaut("talos", gravity=(0.0, 0.0, -9.81), **ASTRONAUT_SHORT)
    fall = x0[2] - np.asarray(earth.problem.rollout(earth.init_us)[-1])[2]
    assert fall == pytest.approx(0.5 * 9.81 * 2.0 ** 2, rel=0.06)  # symplectic Euler: g dt² T (T + 1) / 2


def test_unwrapped_rotation_tells_360_from_0():
    """A base turning 360° about z in 36 steps: unwrapped 360°, though the final quaternion is x0's."""
    xs = []
    for k in range(37):
        a = np.radians(10.0 * k)
        x = np.zeros(7)
        x[3:7] = [0.0, 0.0, np.sin(a / 2), np.cos(a / 2)]
        xs.append(x)
    rotation = M.unwrapped_rotation(None, xs)
    assert np.allclose(np.degrees(rotation[-1]), [0.0, 0.0, 360.0], atol=1e-9)
    assert np.allclose(xs[-1][3:7], [0, 0, 0, -1.0])  # the same orientation as x0's


@pytest.mark.parametrize("argument, value", [
    ("turn", 0.0), ("turn", float("inf")), ("duration", -1.0), ("dt", 0.0), ("stages", 0), ("axis", "w"),
    ("momentum_weight", -1.0), ("base_frame", "no_such_frame"), ("gravity", (0.0, 0.0)),
    ("gravity", "down"), ("gravity", (0.0, 0.0, float("nan"))), ("integrator", "rk45"),
    ("final_momentum_weight", 0.0), ("final_momentum_weight", -1e6)])
def test_astronaut_bad_parameters(argument, value):
    with pytest.raises(ValueError, match=argument if argument != "base_frame" else "no_such_frame"):
        M.astronaut("talos", **{argument: value})


def test_astronaut_scenario_registered():
    assert "talos_astronaut" in scenarios.names()


def test_stride_100_arms_locked_converges_on_its_footsteps():
    """The 1-m step with the arms locked (0.3 s); the arms-free comparison runs in bench/maneuvers.py."""
    maneuver = M.stride(1.0, "locked", **M.TALOS_STRIDE)
    assert maneuver.builder.robot.nv == 38 - 16  # 2 × (7 arm joints + gripper) locked
    solver, log = M.solve_maneuver(maneuver)
    m = M.metrics(maneuver, solver)
    assert solver.status == "converged" and m["iterations"] < 60
    assert m["footstep_error"] < 0.01
    assert m["peak_torque_over_limit"] < 1.02
    assert 150.0 < M.knee_torques(maneuver, solver) <= 300.0  # below the knees' 300 N m
    assert 1.2 * 9.81 * maneuver.builder.robot.mass < m["peak_normal_force"] < 2000.0


def test_stride_frees_the_upper_body_velocities():
    free = M.stride(0.8, "free", upper_velocity_weight=0.5)
    w = free.builder.state_weights()
    nv = free.builder.robot.nv
    assert nv == 38 and np.all(w[nv + 18:] == 0.5) and np.all(w[nv: nv + 18] == 10.0)


@pytest.mark.parametrize("argument, value", [
    ("step_length", 0.0), ("step_length", 2.0), ("arms", "tied"), ("step_knots", 0), ("dt", -0.03),
    ("upper_velocity_weight", float("nan"))])
def test_stride_bad_parameters(argument, value):
    params = dict(step_length=0.8, **{argument: value}) if argument != "step_length" else {argument: value}
    with pytest.raises(ValueError, match=argument):
        M.stride(**params)


def test_stride_scenarios_registered():
    for length in (80, 90, 100):
        assert f"talos_stride_{length}" in scenarios.names()
        assert f"talos_stride_{length}_arms_locked" in scenarios.names()


def test_solo12_backflip_turns_360_and_lands_conserving_momentum():
    """The scenario's back flip (RK4; touchdown free of velocity costs, the flight's first and last
    nodes split in 20, joint velocities ≤ 30 rad/s): ~10 s here."""
    maneuver = M.flip("solo12", **M.SOLO12_BACKFLIP)
    assert len(maneuver.stages) == 3
    assert len(maneuver.flight_nodes) == 40 - 2 + 2 * 20
    solver, log = M.solve_maneuver(maneuver)
    m = M.metrics(maneuver, solver)
    assert [status for status, _, _ in log] == ["converged"] * 4
    assert abs(m["turned_deg"] + 360.0) < 1.0  # a back flip, not a 0° hop
    assert m["rotation_error_deg"] < 1.0
    assert m["landing_error"] < 0.01
    assert m["flight_angular_momentum_rollout_drift"] < 1e-6
    assert m["flight_angular_momentum_plan_drift"] < 1e-6  # 6e-7 measured (1.0 before: docs/maneuvers.md)
    assert m["flight_open_loop_orientation_error_deg"] < 0.1


def test_biped_front_flip_turns_360_and_lands_conserving_momentum():
    """The scenario's front flip (Talos legs; RK4 flight at 5 ms, two RKMK4 steps per node, its first
    and last nodes split in 10): ~35-60 s here."""
    maneuver = M.flip("talos_legs", **M.TALOS_LEGS_FRONT_FLIP)
    flight = maneuver.problem.running_models[maneuver.flight_nodes[1]]
    assert isinstance(flight, locomo.IntegratedActionModelRK4) and flight.steps == 2
    assert maneuver.problem.running_models[0].steps == 1  # the ground phases: one step
    solver, log = M.solve_maneuver(maneuver)
    m = M.metrics(maneuver, solver)
    assert log[-1][0] == "converged"
    assert abs(m["turned_deg"] - 360.0) < 1.0  # a front flip, not a 0° hop
    assert m["rotation_error_deg"] < 1.0
    assert m["landing_error"] < 0.01
    assert m["flight_angular_momentum_rollout_drift"] < 1e-6
    assert m["flight_angular_momentum_plan_drift"] < 1e-6  # 3.4e-7 measured (1.8e-5 before RKMK4)


def test_flip_flight_discretization_and_touchdown_weights():
    maneuver = M.flip("solo12", **dict(M.SOLO12_BACKFLIP, flight_substeps=2, flight_edge_substeps=5))
    dts = [maneuver.problem.running_models[k].dt for k in maneuver.flight_nodes]
    assert len(dts) == 2 * 40 - 2 + 2 * 5
    assert dts[0] == pytest.approx(0.001) and dts[5] == pytest.approx(0.005) and dts[-1] == pytest.approx(0.001)
    assert sum(dts) == pytest.approx(0.4)  # the flight lasts flying_knots × dt whatever its nodes
    b = maneuver.builder
    assert b.free_touchdown_velocity and np.all(b.impulse_state_weights()[b.robot.nv:] == 0.0)
    b.free_touchdown_velocity = False
    assert np.all(b.impulse_state_weights()[b.robot.nv:] == 10.0)
    graded = M.flip("solo12", **dict(M.SOLO12_BACKFLIP, flight_edge_substeps=4, flight_edge_nodes=3))
    dts = [graded.problem.running_models[k].dt for k in graded.flight_nodes]
    assert len(dts) == 40 - 6 + 2 * 3 * 4 and sum(dts) == pytest.approx(0.4)
    assert dts[11] == pytest.approx(0.0025) and dts[12] == pytest.approx(0.01) and dts[-12] == pytest.approx(0.0025)
    with pytest.raises(ValueError, match="flight_edge_nodes"):
        M.flip("solo12", **dict(M.SOLO12_BACKFLIP, flight_edge_nodes=21))


def test_flip_momentum_consistency_terms():
    """The momentum passes' terms: inactive in the first solve, then on L − the mean flight L."""
    maneuver = M.flip("solo12", **dict(M.SOLO12_BACKFLIP, flight_momentum_weight=1e6, momentum_passes=2))
    assert len(maneuver.passes) == 2
    assert len(maneuver.momentum_terms) == len(maneuver.flight_nodes) + 1  # and the touchdown
    xs = [np.array(x) for x in maneuver.init_xs]
    for x in xs:
        x[maneuver.builder.robot.nq + 4] = 2.0  # pitching at 2 rad/s, L the same at every node
    us = list(maneuver.init_us)
    before = maneuver.problem.calc(xs, us)
    L = M.set_momentum_reference(maneuver, xs)
    assert np.linalg.norm(L) > 0.1
    assert maneuver.problem.calc(xs, us) == pytest.approx(before, rel=1e-9)  # L = its reference
    for costs, residual in maneuver.momentum_terms:
        residual.reference = np.zeros(6)
    assert maneuver.problem.calc(xs, us) > before + 1e3


@pytest.mark.parametrize("argument, value", [
    ("turn", 0.0), ("turn", 1000.0), ("jump_length", float("nan")), ("dt", 0.0), ("flying_knots", 1),
    ("stages", 0), ("integrator", "rk45"), ("rotation_weight", 0.0), ("joint_velocity_limit", -1.0),
    ("flight_substeps", 0), ("flight_edge_substeps", 1.5), ("flight_momentum_weight", -1.0),
    ("momentum_passes", -1), ("flight_edge_nodes", 0), ("torque_share", 1.5)])
def test_flip_bad_parameters(argument, value):
    with pytest.raises(ValueError, match=argument):
        M.flip("solo12", **{argument: value})


def test_flip_momentum_passes_need_a_weight():
    with pytest.raises(ValueError, match="momentum_passes"):
        M.flip("solo12", momentum_passes=1)


def test_flip_scenario_registered():
    assert "solo12_backflip" in scenarios.names()


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_turn_about_axis_counts_whole_turns(axis):
    xs = []
    for k in range(73):
        a = np.radians(-5.0 * k)  # −360° in 72 steps
        x = np.zeros(7)
        x[3 + axis] = np.sin(a / 2)
        x[6] = np.cos(a / 2)
        xs.append(x)
    assert np.degrees(M.turn_about_axis(xs, axis)) == pytest.approx(-360.0, abs=1e-9)
    assert np.degrees(M.turn_about_axis(xs[:37], axis)) == pytest.approx(-180.0, abs=1e-6)


def test_simulate_judges_by_the_landing(jump):
    """MuJoCo (Riccati): the box jump's plan doesn't execute; the flip-aware path (a maneuver that turns
    its base) switches the tilt detector off while it runs and restores it."""
    from locomo.sim import run as sim_run

    maneuver, solver, _ = jump
    if maneuver.builder.robot.name != "talos_legs":
        pytest.skip("one robot is enough")
    tilt = sim_run.FALL_TILT_RAD
    r = M.simulate(maneuver, solver)
    assert not r["flip_aware"] and r["fell"] and r["fell_reason"] == "tilt"
    assert not r["executes"] and not r["landed"] and "stopped before the landing" in r["landing_reason"]
    assert r["max_orientation_error_deg"] > 45.0
    maneuver.yaw_target = 0.0  # as a flip: judged by its landing only
    try:
        r = M.simulate(maneuver, solver, duration=1.0)
    finally:
        maneuver.yaw_target = None
    assert sim_run.FALL_TILT_RAD == tilt
    assert r["flip_aware"] and r["fell_reason"] != "tilt"
    assert not r["executes"] and r["landing_reason"]


def test_simulate_needs_feet_and_the_whole_robot():
    with pytest.raises(ValueError, match="no feet"):
        M.simulate(M.astronaut("talos", **ASTRONAUT_SHORT), None)
    with pytest.raises(ValueError, match="reduced"):
        M.simulate(M.stride(0.8, "locked", **M.TALOS_STRIDE), None)


@pytest.fixture(scope="module")
def split_jump():
    """ANYmal's Euler jump with its first and last flight nodes split in 20 (0.5-ms nodes, under the
    simulation's 1-ms step); one FDDP iteration: gains to pick from."""
    from locomo.sim import model as sim_model_module

    maneuver = M.jump_obstacle("anymal", **dict(M.ANYMAL_JUMP_OBSTACLE_EULER, flight_edge_substeps=20))
    solver = solve(maneuver, max_iter=1)
    plan = M.maneuver_plan(maneuver, solver)
    return maneuver, solver, plan, sim_model_module.build(plan.robot_name, plan.xs[0])


def test_substep_riccati_gives_sub_step_nodes_the_nearest_full_nodes_gains(split_jump):
    from locomo.sim import controllers as C

    _, solver, plan, sim_model = split_jump
    K = [np.asarray(k) for k in solver.K]
    flight = [k for k in range(len(plan.dts)) if not plan.impulse[k] and not plan.support[k]]
    sub = [k for k in flight if plan.dts[k] < 1e-3]
    assert len(sub) == 40 and plan.dts[sub[0]] == pytest.approx(5e-4)
    first_full, last_full = sub[19] + 1, sub[20] - 1  # the flight's first and last 10-ms nodes
    c = C.SubstepRiccati(plan, sim_model)
    assert c.min_dt == 1e-3
    assert [c.gain_node[k] for k in sub] == [first_full] * 20 + [last_full] * 20
    assert all(np.array_equal(c.gains[k], K[c.gain_node[k]]) for k in sub)
    assert all(c.gain_node[k] == k and np.array_equal(c.gains[k], K[k]) for k in range(len(K)) if k not in sub)
    scaled = C.SubstepRiccati(plan, sim_model, substep_gains="scale")
    assert np.allclose(scaled.gains[sub[0]], 0.5 * K[sub[0]], rtol=0, atol=0)
    own = C.SubstepRiccati(plan, sim_model, substep_gains="own")
    assert all(np.array_equal(own.gains[k], K[k]) for k in sub)
    # a min_dt under every node: no node is a sub-step one
    assert C.SubstepRiccati(plan, sim_model, min_dt=1e-4).gain_node == list(range(len(K)))


def test_stance_riccati_is_the_policy_on_the_ground_and_the_joint_pd_in_flight(split_jump):
    from locomo.sim import controllers as C

    _, solver, plan, sim_model = split_jump
    c, pd = C.MANEUVER_CONTROLLERS["riccati-stance"](plan, sim_model), C.JointPD(plan, sim_model)
    riccati = C.SubstepRiccati(plan, sim_model)
    assert c.name == "riccati-stance" and c.flight == "pd" and riccati.flight == "riccati"
    state = plan.state
    x_off = lambda t: state.integrate(plan.reference(t)[0], np.full(state.ndx, 1e-2))
    k_flight = plan.support.index([]) + 25
    for t in (plan.times[5] + 1e-3, plan.times[k_flight] + 1e-4, plan.duration - 0.015, plan.duration + 0.5):
        _, k = plan.reference(t)
        x = x_off(t)
        on_ground = bool(plan.support[k]) and t < plan.duration
        expected = riccati(t, x) if on_ground else pd(t, x)
        assert np.array_equal(c(t, x), expected), t
        if on_ground:
            assert np.allclose(c(t, x), plan.us[k] - np.asarray(solver.K[k]) @ state.diff(plan.reference(t)[0], x))
    hold = C.SubstepRiccati(plan, sim_model, after="hold")  # after the plan: the last node's policy
    t = plan.duration + 0.5
    x = x_off(t)
    assert np.allclose(hold(t, x), plan.us[-1] - np.asarray(solver.K[-1]) @ state.diff(plan.xs[-1], x))


@pytest.mark.parametrize("argument, value", [
    ("substep_gains", "nearer"), ("flight", "mpc"), ("after", "fall"), ("min_dt", 0.0), ("min_dt", -1e-3),
    ("min_dt", float("nan")), ("min_dt", "1ms"), ("min_dt", True)])
def test_substep_riccati_bad_arguments(split_jump, argument, value):
    from locomo.sim import controllers as C

    _, _, plan, sim_model = split_jump
    with pytest.raises(ValueError, match=argument):
        C.SubstepRiccati(plan, sim_model, **{argument: value})


def test_simulate_bad_controllers(split_jump):
    maneuver, solver, _, _ = split_jump
    with pytest.raises(ValueError, match="controller.*riccati-stance"):
        M.simulate(maneuver, solver, "riccati-stanse")
    with pytest.raises(TypeError, match="controller"):
        M.simulate(maneuver, solver, 3)
    with pytest.raises(TypeError, match="controller: the factory"):
        M.simulate(maneuver, solver, lambda plan, sim_model: None)
    with pytest.raises(TypeError, match="return_arrays"):
        M.simulate(maneuver, solver, return_arrays="yes")
