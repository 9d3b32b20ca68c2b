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
    params = M.ANYMAL_JUMP_OBSTACLE if request.param == "anymal" else M.TALOS_LEGS_JUMP_OBSTACLE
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


def test_jump_obstacle_flight_conserves_angular_momentum(jump):
    maneuver, solver, m = jump
    # the plan's torques re-simulated by RK4 at dt/50 conserve L about the CoM ...
    assert m["flight_angular_momentum_rollout_drift"] < 1e-6
    # ... the plan's symplectic Euler states don't exactly (an O(dt) discretization error)
    assert 1e-4 < m["flight_angular_momentum_plan_drift"] < 0.3


def test_jump_obstacle_barrier_is_what_lifts_the_feet():
    """The same jump over a 1 mm box without clearance: the feet pass the box's place lower."""
    def foot_height_over_box(maneuver):
        solver = solve(maneuver)
        assert solver.status == "converged"
        return M.metrics(maneuver, solver)["box_clearance"] + maneuver.box.height

    high = foot_height_over_box(M.jump_obstacle("talos_legs", **M.TALOS_LEGS_JUMP_OBSTACLE))
    low = foot_height_over_box(M.jump_obstacle("talos_legs", **dict(M.TALOS_LEGS_JUMP_OBSTACLE, box_height=0.001,
                                                                        clearance=0.0)))
    assert high >= 0.05 + 0.02 and low < high - 0.02


@pytest.mark.parametrize("argument, value", [
    ("box_height", -0.1), ("box_depth", 0.0), ("jump_length", float("nan")), ("dt", 0.0),
    ("flying_knots", 0), ("ground_knots", 2.5), ("torque_weight", -1.0), ("box_gap", "far")])
def test_jump_obstacle_bad_parameters(argument, value):
    params = dict(M.TALOS_LEGS_JUMP_OBSTACLE, **{argument: value})
    with pytest.raises(ValueError, match=argument):
        M.jump_obstacle("talos_legs", **params)


def test_jump_obstacle_too_short_for_the_box():
    with pytest.raises(ValueError, match="jump_length"):
        M.jump_obstacle("anymal", **dict(M.ANYMAL_JUMP_OBSTACLE, jump_length=0.5))


def test_jump_scenarios_registered_with_maneuver_extras():
    for name in ("anymal_jump_obstacle", "talos_legs_jump_obstacle"):
        assert name in scenarios.names()
    sc = scenarios.build("talos_legs_jump_obstacle")
    solver = locomo.SolverFDDP(sc.problem)
    solver.solve(sc.init_xs, sc.init_us, sc.max_iter)
    extras = sc.extras(solver)
    assert extras["maneuver_landing_error"] < 0.01
    assert extras["contact_force_world"].shape[0] == sc.problem.T


@pytest.fixture(scope="module")
def astronaut_short():
    """A short reorientation (30° in 2 s, 20 nodes); the full 360° runs in bench/maneuvers.py."""
    maneuver = M.astronaut("talos", turn=30.0, duration=2.0, dt=0.1, stages=1)
    solver, log = M.solve_maneuver(maneuver)
    return maneuver, solver, M.metrics(maneuver, solver)


def test_astronaut_turns_with_zero_angular_momentum(astronaut_short):
    maneuver, solver, m = astronaut_short
    assert solver.status == "converged", solver.status_message
    assert m["rotation_error_deg"] < 1.0
    assert abs(m["final_rotation_deg"][2] - 30.0) < 1.0
    assert m["final_velocity_norm"] < 1e-2  # rest to rest
    assert m["peak_torque_over_limit"] <= 1.01
    # the plan's torques re-simulated at dt/50 (RK4) keep L about the CoM at zero: ≤ 1e-6 of the
    # angular momentum the joints carry
    assert m["flight_angular_momentum_rollout_drift"] < 1e-6
    assert m["flight_angular_momentum_plan_drift"] < 1e-2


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
    ("momentum_weight", -1.0), ("base_frame", "no_such_frame")])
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


def test_solo12_backflip_turns_360_and_lands():
    """Euler at dt 0.01 (1.5 s here); the scenario uses RK4 (bench/maneuvers.py)."""
    maneuver = M.flip("solo12", **dict(M.SOLO12_BACKFLIP, integrator="euler"))
    assert len(maneuver.stages) == 3
    solver, log = M.solve_maneuver(maneuver)
    m = M.metrics(maneuver, solver)
    assert [status for status, _, _ in log] == ["converged"] * 4
    assert abs(m["turned_deg"] + 360.0) < 3.0  # a back flip, not a 0° hop
    assert m["rotation_error_deg"] < 1.0
    assert m["landing_error"] < 0.01
    assert m["flight_angular_momentum_rollout_drift"] < 1e-6
    assert m["flight_local_orientation_error_deg"] < 15.0


@pytest.mark.parametrize("argument, value", [
    ("turn", 0.0), ("turn", 1000.0), ("jump_length", float("nan")), ("dt", 0.0), ("flying_knots", 1),
    ("stages", 0), ("integrator", "rk45"), ("rotation_weight", 0.0), ("joint_velocity_limit", -1.0)])
def test_flip_bad_parameters(argument, value):
    with pytest.raises(ValueError, match=argument):
        M.flip("solo12", **{argument: value})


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
