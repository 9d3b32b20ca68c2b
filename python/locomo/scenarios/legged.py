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


def builder_for(robot_name, constrained=False):
    robot = robots.load(robot_name)
    if robots.info(robot_name).kind == "biped":
        return gaits.BipedGait(robot, constrained=constrained)
    return gaits.QuadrupedGait(robot, constrained=constrained)


def build_legged(name, dt=None, knots=None, constrained=False):
    robot_name, gait, params = SCENARIOS[name]
    params = dict(params)
    if dt is not None:
        params["dt"] = dt
    if knots is not None:
        params[KNOT_PARAMETER[gait]] = knots
    builder = builder_for(robot_name, constrained)
    touchdowns = _record_touchdowns(builder)
    x0 = builder.x_default
    nodes = getattr(builder, gait)(x0, **params)
    problem = builder.problem(x0, nodes)
    init_xs = [x0] * (problem.T + 1)
    init_us = problem.quasi_static([x0] * problem.T)
    return Scenario(name, problem, init_xs, init_us, max_iter=100, dt=params["dt"],
                    extras=lambda solver: result_extras(solver, builder, touchdowns),
                    summary=lambda solver: limit_ratios(solver, builder), constrained=constrained)


def _record_touchdowns(builder):
    """The foot targets of every touchdown node, in the order the gait creates them (= node order)."""
    targets = []
    make_touchdown = builder.touchdown_node

    def touchdown_node(landing, swing):
        targets.append([(t.foot, np.array(t.position, dtype=float)) for t in swing])
        return make_touchdown(landing, swing)

    builder.touchdown_node = touchdown_node
    return targets


def _contact_names(model):
    """(kind, active foot frames) of a node: 'contact' (contact dynamics), 'impulse' or 'free'."""
    differential = getattr(model, "differential", None)
    if differential is not None:
        contacts = getattr(differential, "contacts", None)
        if contacts is None:
            return "free", []
        return "contact", [n[: -len("_contact")] if n.endswith("_contact") else n for n in contacts.active_names]
    impulses = getattr(model, "impulses", None)
    if impulses is not None:
        return "impulse", [n[: -len("_impulse")] if n.endswith("_impulse") else n for n in impulses.active_names]
    return "free", []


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


def result_extras(solver, builder, touchdowns):
    """What `locomo view` / `locomo plot` need besides xs and us (schema: docs/viewer.md).

    Per node k: node_dt (0 at impulse nodes), contact_active[k, i] for the feet contact_frame_names[i],
    the world-aligned contact force (N) and torque (N m, 6D contacts) per foot, NaN where the foot is not
    in contact or at an impulse node (its impulse, N s, stays in contact_forces). Per state: com and the
    centroidal momentum split into linear_momentum and angular_momentum (about the CoM, eq. of the
    centroidal dynamics L̇ = Σ (pₖ − c) × λₖ). Footstep targets: the touchdown nodes' foot targets."""
    import locomo

    problem = solver.problem
    feet = list(builder.feet)
    index = {f: i for i, f in enumerate(feet)}
    T, nf = problem.T, len(feet)
    node_dt = np.zeros(T)
    active = np.zeros((T, nf), dtype=np.int8)
    force = np.full((T, nf, 3), np.nan)
    torque = np.full((T, nf, 3), np.nan)
    impulse_nodes = []
    for k, (model, data) in enumerate(zip(problem.running_models, problem.running_datas)):
        kind, names = _contact_names(model)
        node_dt[k] = getattr(model, "dt", 0.0) if kind != "impulse" else 0.0
        for name in names:
            if name in index:
                active[k, index[name]] = 1
        if kind == "impulse":
            impulse_nodes.append(k)
        if kind != "contact" or not names:
            continue
        stacked = np.asarray(data.differential.forces, dtype=float)
        width = stacked.size // len(names)  # 3 (point contact) or 6 (force, torque)
        for j, name in enumerate(names):
            if name in index:
                force[k, index[name]] = stacked[j * width: j * width + 3]
                if width == 6:
                    torque[k, index[name]] = stacked[j * width + 3: j * width + 6]
    momentum = locomo.ResidualEvaluator(locomo.ResidualCentroidalMomentum(builder.state, np.zeros(6), 0))
    xs = [np.asarray(x) for x in solver.xs]
    com = np.array([builder.com(x) for x in xs])
    h = np.array([momentum.calc(x).r.copy() for x in xs])
    step_frames, step_targets, step_nodes = [], [], []
    for k, targets in zip(impulse_nodes + ([T] if len(touchdowns) > len(impulse_nodes) else []), touchdowns):
        for foot, position in targets:
            step_frames.append(foot)
            step_targets.append(position)
            step_nodes.append(k)
    robot = builder.robot
    extras = contact_forces(solver)
    extras.update({
        "kind": np.array("whole_body"),
        "robot": np.array(robot.name),
        "dt": np.array(float(np.max(node_dt)) if T else 0.0),
        "node_dt": node_dt,
        "contact_frame_names": np.array(feet),
        "contact_active": active,
        "contact_force_world": force,
        "contact_torque_world": torque,
        "com": com,
        "linear_momentum": h[:, :3],
        "angular_momentum": h[:, 3:],
        "footstep_frames": np.array(step_frames, dtype=str),
        "footstep_targets": np.array(step_targets, dtype=float).reshape(-1, 3),
        "footstep_nodes": np.array(step_nodes, dtype=np.int64),
        "torque_limit": np.asarray(robot.effort_limit, dtype=float)[robot.nv - builder.nu:],
        "friction_coefficient": np.array(float(builder.mu)),
    })
    return extras


def limit_ratios(solver, builder):
    """How close a plan comes to the robot's physical limits (≤ 1: within them):
    max_torque_ratio = max |u| / effort limit; max_friction_ratio = max ‖f_t‖ / (μ f_n) over the support
    forces and the touchdown impulses (inf for a pulling force); max_friction_excess = max ‖f_t‖ − μ f_n
    (N, N·s for impulses: the absolute measure the cone constraint bounds, where the ratio of a foot
    lifting off divides a rounding error by a vanishing force); max_cop_ratio = max over the 6D contacts
    of the CoP's distance from the sole centre / the sole's half size, per axis (biped soles)."""
    from scipy.spatial.transform import Rotation

    import locomo

    limit = builder.torque_limit
    torque = max((float(np.max(np.abs(u) / limit)) for u in solver.us if len(u)), default=0.0)
    friction, excess, cop = 0.0, 0.0, 0.0
    half = getattr(builder, "foot_half_size", None)
    rotations = {f: locomo.ResidualEvaluator(locomo.ResidualFrameRotation(builder.state, f, np.eye(3), 0))
                 for f in builder.feet} if half is not None else {}
    for k, (model, data) in enumerate(zip(solver.problem.running_models, solver.problem.running_datas)):
        kind, names = _contact_names(model)
        if kind == "contact":
            stacked = np.asarray(data.differential.forces, dtype=float)
        elif kind == "impulse":
            stacked = np.asarray(data.impulses, dtype=float)
        else:
            continue
        if not names:
            continue
        width = stacked.size // len(names)
        for j, name in enumerate(names):
            wrench = stacked[j * width:(j + 1) * width]  # world-aligned at the contact point
            f = builder.surface_rotation.T @ wrench[:3]
            tangential = np.linalg.norm(f[:2])
            excess = max(excess, tangential - builder.mu * f[2])
            if np.linalg.norm(f) <= 1e-9 * builder.robot.mass:  # no force (a foot landing at rest)
                continue
            if f[2] > 0:
                friction = max(friction, tangential / (builder.mu * f[2]))
            elif tangential > 0 or f[2] < 0:
                friction = np.inf
            if width == 6 and kind == "contact" and name in rotations:
                R = Rotation.from_rotvec(rotations[name].calc(np.asarray(solver.xs[k])).r).as_matrix()
                f_sole, tau_sole = R.T @ wrench[:3], R.T @ wrench[3:]
                if f_sole[2] > 0:
                    cop_x, cop_y = -tau_sole[1] / f_sole[2], tau_sole[0] / f_sole[2]
                    cop = max(cop, abs(cop_x) / half[0], abs(cop_y) / half[1])
                else:
                    cop = np.inf
    return {"max_torque_ratio": torque, "max_friction_ratio": float(friction),
            "max_friction_excess": float(excess), "max_cop_ratio": float(cop)}


def _register(name):
    robot_name, gait, _ = SCENARIOS[name]
    scenario(name, f"{robot_name} {gait} (Crocoddyl's example parameters)", constrained=True)(
        lambda dt=None, knots=None, constrained=False: build_legged(name, dt, knots, constrained))


for _name in SCENARIOS:
    _register(_name)
