"""Legged scenarios: the standard gaits of Crocoddyl's examples on ANYmal, Solo12, HyQ and Talos, built
by locomo.gaits with the same parameters. Warm start: xs = x0 everywhere, us = quasi-static torques."""
import numpy as np

from locomo import gaits, robots

from . import Scenario, scenario

# name → (robot, gait, parameters). Time steps and knots are those of Crocoddyl's
# quadrupedal_gaits / bipedal_gaits examples.
QUADRUPED_WALK = dict(step_length=0.25, step_height=0.15, dt=1e-2, step_knots=25, support_knots=2)
QUADRUPED_TROT = dict(step_length=0.15, step_height=0.1, dt=1e-2, step_knots=25, support_knots=2)
QUADRUPED_PACE = dict(step_length=0.15, step_height=0.1, dt=1e-2, step_knots=25, support_knots=5)
QUADRUPED_BOUND = dict(step_length=0.15, step_height=0.1, dt=1e-2, step_knots=25, support_knots=5)
QUADRUPED_JUMP = dict(jump_height=0.15, jump_length=(0.0, 0.3, 0.0), dt=1e-2, ground_knots=10, flying_knots=20)
BIPED_WALK = dict(step_length=0.6, step_height=0.1, dt=0.03, step_knots=15, support_knots=4)
BIPED_JUMP = dict(jump_height=0.1, jump_length=(0.0, 0.3, 0.0), dt=0.03, ground_knots=10, flying_knots=8)

SCENARIOS = {
    "anymal_walk": ("anymal", "walking", QUADRUPED_WALK),
    "anymal_trot": ("anymal", "trotting", QUADRUPED_TROT),
    "anymal_pace": ("anymal", "pacing", QUADRUPED_PACE),
    "anymal_bound": ("anymal", "bounding", QUADRUPED_BOUND),
    "anymal_jump": ("anymal", "jumping", QUADRUPED_JUMP),
    "solo12_trot": ("solo12", "trotting", QUADRUPED_TROT),
    "hyq_trot": ("hyq", "trotting", QUADRUPED_TROT),
    "talos_legs_walk": ("talos_legs", "walking", BIPED_WALK),
    "talos_legs_jump": ("talos_legs", "jumping", BIPED_JUMP),
    "talos_walk": ("talos", "walking", BIPED_WALK),
}
KNOT_PARAMETER = {"walking": "step_knots", "trotting": "step_knots", "pacing": "step_knots",
                  "bounding": "step_knots", "jumping": "flying_knots"}


def builder_for(robot_name):
    robot = robots.load(robot_name)
    if robots.info(robot_name).kind == "biped":
        return gaits.BipedGait(robot)
    return gaits.QuadrupedGait(robot)


def build_legged(name, dt=None, knots=None):
    robot_name, gait, params = SCENARIOS[name]
    params = dict(params)
    if dt is not None:
        params["dt"] = dt
    if knots is not None:
        params[KNOT_PARAMETER[gait]] = knots
    builder = builder_for(robot_name)
    x0 = builder.x_default
    nodes = getattr(builder, gait)(x0, **params)
    problem = builder.problem(x0, nodes)
    init_xs = [x0] * (problem.T + 1)
    init_us = problem.quasi_static([x0] * problem.T)
    return Scenario(name, problem, init_xs, init_us, max_iter=100, dt=params["dt"], extras=contact_forces)


def contact_forces(solver):
    """Contact forces per node (active contacts, stacked in their frames) as an object array."""
    forces = []
    for data in solver.problem.running_datas:
        differential = getattr(data, "differential", None)
        if differential is not None and hasattr(differential, "forces"):
            forces.append(np.array(differential.forces))
        elif hasattr(data, "impulses"):
            forces.append(np.array(data.impulses))
        else:
            forces.append(np.zeros(0))
    out = np.empty(len(forces), dtype=object)
    out[:] = forces
    return {"contact_forces": out}


def _register(name):
    robot_name, gait, _ = SCENARIOS[name]
    scenario(name, f"{robot_name} {gait} (Crocoddyl's example parameters)")(lambda dt=None, knots=None: build_legged(name, dt, knots))


for _name in SCENARIOS:
    _register(_name)
