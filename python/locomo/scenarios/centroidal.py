"""Centroidal scenarios (issue 17, thesis ch. 2): Talos' CoM and contact forces planned on a contact
sequence with locomo.centroidal, with the learned kinematic-feasibility cost (`--no-feasibility`: without).
Results: com, momentum (ċ, L) and the forces of every contact per node, the friction ratio
‖f_t‖ / (μ f_n) (the cones are penalties, not hard constraints) and the log-densities."""
import numpy as np

from locomo import centroidal
from locomo.contacts import Contact, ContactSequence, Phase

from . import Scenario, scenario

ROBOT = "talos"
DT = 0.05
RIGHT, LEFT, HAND = "right_sole_link", "left_sole_link", "gripper_right_base_link"
SOLE_HALF_SIZE = (0.1, 0.05)   # gaits.BipedGait's default foot (0.2 × 0.1 m)


def _foot(frame, position, mu):
    return Contact(frame, (np.eye(3), position), "6d", mu, SOLE_HALF_SIZE)


def stairs_sequence(steps=6, rise=0.10, tread=0.30, single=1.4, double=0.2, start=2.4, end=3.6, mu=0.3):
    """Both feet climb `steps` stairs one stair at a time (right foot, then left onto the same stair):
    double support `start` s, then per footstep single support `single` s and double support `double` s,
    the last one `end` s. Default: six 10-cm stairs on 30-cm treads, μ 0.3, 25 s."""
    offsets = centroidal.feet_offsets(ROBOT)
    feet = {f: offsets[f].copy() for f in (RIGHT, LEFT)}
    for f in feet:
        feet[f][2] = 0.0
    phases = [Phase(start, [_foot(RIGHT, feet[RIGHT], mu), _foot(LEFT, feet[LEFT], mu)])]
    for i in range(1, steps + 1):
        for moving, standing in ((RIGHT, LEFT), (LEFT, RIGHT)):
            phases.append(Phase(single, [_foot(standing, feet[standing], mu)]))
            feet[moving] = feet[moving] + [tread if moving == RIGHT else 0.0, 0.0, rise]
            if moving == LEFT:
                feet[moving][0] = feet[RIGHT][0]
            last = i == steps and moving == LEFT
            phases.append(Phase(end if last else double, [_foot(RIGHT, feet[RIGHT], mu), _foot(LEFT, feet[LEFT], mu)]))
    return ContactSequence(phases)


def stairs_handrail_sequence(steps=4, rise=0.15, tread=0.30, double=1.8, triple=0.4, mu=0.3, rail_y=-0.45,
                             rail_height=0.9):
    """Four 15-cm stairs with the right hand on a handrail (at y = rail_y, rail_height above the stair
    nosing). Triple support (both feet, hand) `triple` s alternates with double support `double` s while
    one end-effector moves: the right foot, the left foot, then the hand, one stair on."""
    offsets = centroidal.feet_offsets(ROBOT)
    feet = {f: offsets[f].copy() for f in (RIGHT, LEFT)}
    for f in feet:
        feet[f][2] = 0.0
    hand = np.array([0.15, rail_y, rail_height])
    # a point contact pressing down on the rail: normal +z
    grasp = lambda p: Contact(HAND, (np.eye(3), p), "3d", mu)  # noqa: E731
    all3 = lambda: [_foot(RIGHT, feet[RIGHT], mu), _foot(LEFT, feet[LEFT], mu), grasp(hand)]  # noqa: E731
    phases = [Phase(triple, all3())]
    for i in range(1, steps + 1):
        phases.append(Phase(double, [_foot(LEFT, feet[LEFT], mu), grasp(hand)]))
        feet[RIGHT] = feet[RIGHT] + [tread, 0.0, rise]
        phases.append(Phase(triple, all3()))
        phases.append(Phase(double, [_foot(RIGHT, feet[RIGHT], mu), grasp(hand)]))
        feet[LEFT] = feet[LEFT] + [tread, 0.0, rise]
        phases.append(Phase(triple, all3()))
        phases.append(Phase(double, [_foot(RIGHT, feet[RIGHT], mu), _foot(LEFT, feet[LEFT], mu)]))
        hand = hand + [tread, 0.0, rise]
        phases.append(Phase(triple if i < steps else 4 * triple, all3()))
    return ContactSequence(phases)


def jump_forward_sequence(length=0.3, ground=1.0, flight=0.3, landed=1.5, mu=0.7):
    """Both feet push off, a flight of `flight` s, both feet land `length` m forward."""
    offsets = centroidal.feet_offsets(ROBOT)
    feet = {f: offsets[f] * [1.0, 1.0, 0.0] for f in (RIGHT, LEFT)}
    both = lambda dx: [_foot(f, feet[f] + [dx, 0.0, 0.0], mu) for f in (RIGHT, LEFT)]  # noqa: E731
    return ContactSequence([Phase(ground, both(0.0)), Phase(flight, []), Phase(landed, both(length))])


def stairs_boxes(steps, rise, tread, width=1.2):
    """terrain_boxes (docs/viewer.md) of stairs whose k-th tread is centred at x = k · tread."""
    return np.array([[k * tread, 0.0, k * rise / 2, tread, width, k * rise] for k in range(1, steps + 1)])


# name → (sequence, description, warm start rolled out, terrain boxes). From the straight-line warm start (with its
# angular-momentum gaps) FDDP's line search rejects every step of the handrail problem (DDP and KKT
# converge from it); from the rolled-out one it converges.
SEQUENCES = {
    "talos_stairs": (stairs_sequence, "Talos climbs six 10-cm stairs on 30-cm treads (μ 0.3): centroidal plan",
                     False, stairs_boxes(6, 0.10, 0.30)),
    "talos_stairs_handrail": (stairs_handrail_sequence,
                              "Talos climbs four 15-cm stairs, right hand on a handrail: centroidal plan", True,
                              stairs_boxes(4, 0.15, 0.30)),
    "talos_jump_forward": (jump_forward_sequence, "Talos jumps 30 cm forward on both feet: centroidal plan", False,
                           np.zeros((0, 6))),
}


def result_extras(plan, solver, terrain):
    """The viewer's centroidal schema (docs/viewer.md): com, momentum, the world forces, torques and
    positions of every contact per node (NaN where not in contact); and the friction ratios and the
    log-densities of the contacts per node."""
    xs, us = np.array(solver.xs), list(solver.us)
    frames = plan.sequence.frames
    index = {f: i for i, f in enumerate(frames)}
    T, nf = plan.T, len(frames)
    active = np.zeros((T, nf), dtype=np.int8)
    force, torque, position = (np.full((T, nf, 3), np.nan) for _ in range(3))
    for t, u in enumerate(us):
        cs = plan.contact_sets[t]
        for c in cs.contacts:
            i, o = index[c.frame], cs.offset(c.frame)
            active[t, i] = 1
            force[t, i] = u[o:o + 3]
            position[t, i] = c.position
            if c.dim == 6:
                torque[t, i] = u[o + 3:o + 6]
    return {"kind": np.array("centroidal"), "robot": np.array(plan.robot), "dt": np.array(plan.dt),
            "com": xs[:, :3], "linear_momentum": plan.mass * xs[:, 3:6], "angular_momentum": xs[:, 6:],
            "contact_frame_names": np.array(frames), "contact_active": active, "contact_force_world": force,
            "contact_torque_world": torque, "contact_positions": position,
            "friction_coefficient": np.array(min(min(m) for m in plan.mu if m)),
            "terrain_boxes": terrain.reshape(-1, 6),
            "friction_ratio": plan.friction_ratios(us), "log_density": plan.log_densities(xs),
            "phase_of_node": plan.phase_of_node}


def result_summary(plan, solver):
    xs, us = list(solver.xs), list(solver.us)
    return {"max_friction_ratio": plan.max_friction_ratio(us), "min_normal_force_N": plan.min_normal_force(us),
            "min_log_density": plan.min_log_density(xs),
            "feasibility_term": plan.with_feasibility, "dynamics_residual": plan.dynamics_residual(xs, us)}


def build_centroidal(name, dt=None, knots=None, feasibility=True, constrained=False):
    if knots is not None:
        raise ValueError(f"scenario '{name}' is set by its phase durations: --knots does not apply (use --dt)")
    dt = DT if dt is None else dt
    sequence, _, rollout, terrain = SEQUENCES[name]
    plan = centroidal.build(sequence(), ROBOT, dt, with_feasibility=feasibility, constrained=constrained)
    xs, us = plan.warm_start(rollout)
    return Scenario(name + ("" if feasibility else "_no_feasibility"), plan.problem, xs, us, max_iter=200, dt=dt,
                    extras=lambda solver: result_extras(plan, solver, terrain),
                    summary=lambda solver: result_summary(plan, solver), constrained=constrained)


def _register(name):
    def build(dt=None, knots=None, feasibility=True, constrained=False):
        return build_centroidal(name, dt, knots, feasibility, constrained)

    scenario(name, SEQUENCES[name][1] + " (--no-feasibility: without the feasibility cost)", constrained=True)(build)


for _name in SEQUENCES:
    _register(_name)
