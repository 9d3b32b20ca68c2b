"""Dynamic maneuvers (thesis ch. 3.4 and 4.4): jumps over a box, the astronaut reorientation in free
fall. Every builder returns a `Maneuver` (problem, trivial warm start, what the checks need); the
scenarios `locomo solve NAME` wrap them. `metrics(maneuver, solver)` measures the solution: landing
errors, clearance over the box, unwrapped base rotation, angular momentum drift, peak torque / limit,
minimum friction margin.
"""
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

import locomo
from locomo import gaits, robots

from . import Scenario, scenario
from .legged import _record_touchdowns, result_extras


@dataclass
class Box:
    """An obstacle on flat ground: x in [x_min, x_min + depth], every y, z in [0, height] (world)."""
    x_min: float
    depth: float
    height: float

    @property
    def x_max(self):
        return self.x_min + self.depth


@dataclass
class Maneuver:
    name: str
    builder: object
    problem: "locomo.ShootingProblem"
    init_xs: List[np.ndarray]
    init_us: List[np.ndarray]
    dt: float
    max_iter: int
    touchdowns: list = field(default_factory=list)
    box: Optional[Box] = None
    landing: Dict[str, np.ndarray] = field(default_factory=dict)  # foot → target (world)
    flight_nodes: List[int] = field(default_factory=list)  # nodes without contact
    yaw_target: Optional[float] = None  # radians, unwrapped (astronaut)
    foot_half_length: float = 0.0

    def scenario(self):
        return Scenario(self.name, self.problem, self.init_xs, self.init_us, max_iter=self.max_iter, dt=self.dt,
                        extras=lambda solver: maneuver_extras(self, solver))


def _check(name, value, low=0.0, high=np.inf, strict_low=True):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(v) or (v <= low if strict_low else v < low) or v > high:
        bound = ">" if strict_low else "≥"
        raise ValueError(f"{name} must be {bound} {low} and ≤ {high}, got {value!r}")
    return v


def _check_int(name, value, low=1, high=10000):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


def add_torque_barrier(builder, nodes, weight, share=1.0):
    """A quadratic barrier on |τ| ≤ share × effort limit in every node with controls (before the problem
    is built: a cost sum can't change once its data exist)."""
    limit = share * np.asarray(builder.robot.effort_limit, dtype=float)[builder.robot.nv - builder.nu:]
    for node in nodes:
        differential = getattr(node, "differential", None)
        if differential is not None and node.nu:
            differential.costs.add("torqueLimit", locomo.ResidualControl(builder.state, np.zeros(builder.nu)),
                                   weight, locomo.ActivationQuadraticBarrier(-limit, limit))


# ---------------------------------------------------------------------------------------- box jumps
def jump_obstacle(robot_name, box_height, box_depth, box_gap, jump_length, jump_height, dt, ground_knots,
                  flying_knots, clearance=0.03, foot_half_length=None, torque_weight=0.0, name=None):
    """Take off on all feet, fly over a box and land past it on all feet.

    The box starts `box_gap` ahead of the most forward foot and is `box_depth` deep, `box_height` high.
    The feet land `jump_length` ahead of where they took off (all of them past the box). The flight
    lasts 2 × flying_knots nodes: the first half tracks the CoM up to `jump_height` above its start
    (as the jumping gait does), the second half is free; in every flight node where a foot's nominal
    position (linear in time from takeoff to landing) is within reach of the box, a quadratic barrier
    keeps that foot's height ≥ box_height + clearance. Takeoff and landing are on flat ground.
    torque_weight > 0 adds a quadratic barrier on the torques beyond the robot's effort limits."""
    box_height = _check("box_height", box_height, 0.0, 1.0)
    box_depth = _check("box_depth", box_depth, 0.0, 2.0)
    box_gap = _check("box_gap", box_gap, 0.0, 1.0)
    jump_length = _check("jump_length", jump_length, 0.0, 3.0)
    jump_height = _check("jump_height", jump_height, 0.0, 1.0, strict_low=False)
    dt = _check("dt", dt, 0.0, 0.2)
    clearance = _check("clearance", clearance, 0.0, 0.5, strict_low=False)
    torque_weight = _check("torque_weight", torque_weight, 0.0, 1e9, strict_low=False)
    ground_knots = _check_int("ground_knots", ground_knots)
    flying_knots = _check_int("flying_knots", flying_knots)
    robot = robots.load(robot_name)
    biped = robots.info(robot_name).kind == "biped"
    builder = gaits.BipedGait(robot) if biped else gaits.QuadrupedGait(robot)
    if foot_half_length is None:
        foot_half_length = 0.1 if biped else 0.02  # Talos' sole: 0.2 m long; point feet: the foot's radius
    touchdowns = _record_touchdowns(builder)
    x0 = builder.x_default
    feet0 = builder.foot_positions(x0)
    for p in feet0.values():
        p[2] = 0.0
    front = max(p[0] for p in feet0.values()) + foot_half_length
    rear = min(p[0] for p in feet0.values()) - foot_half_length
    box = Box(front + box_gap, box_depth, box_height)
    if rear + jump_length <= box.x_max + foot_half_length * 0:
        raise ValueError(f"jump_length {jump_length} m does not carry the rear feet past the box "
                         f"(needs > {box.x_max - rear:.3f} m with box_gap {box_gap} and box_depth {box_depth})")
    step = np.array([jump_length, 0.0, 0.0])
    com = np.mean(list(feet0.values()), axis=0)
    com[2] = builder.com(x0)[2]
    nodes = [builder.support_node(dt, builder.feet) for _ in range(ground_knots)]
    apex = np.array([jump_length / 2, 0.0, jump_height])
    flight = 2 * flying_knots
    reach = foot_half_length + 0.02  # nominal foot positions this close to the box get the barrier
    lb = np.array([-np.inf, -np.inf, box_height + clearance])
    ub = np.full(3, np.inf)
    flight_nodes = []
    for k in range(flight):
        target = com + apex * (k + 1) / flying_knots if k < flying_knots else None
        node = builder.support_node(dt, [], target)
        s = k / flight  # the node's state: s = 0 is the takeoff state (feet still on the ground)
        for foot, p in feet0.items():
            x = p[0] + s * jump_length
            if box.x_min - reach <= x <= box.x_max + reach:
                node.differential.costs.add(
                    f"{foot}_overBox", locomo.ResidualFrameTranslation(builder.state, foot, np.zeros(3), builder.nu),
                    1e6, locomo.ActivationQuadraticBarrier(lb, ub))
        flight_nodes.append(len(nodes))
        nodes.append(node)
    landing = {f: feet0[f] + step for f in builder.feet}
    nodes.append(builder.touchdown_node(builder.feet, [gaits.FootTarget(f, landing[f]) for f in builder.feet]))
    settle = com + step
    nodes += [builder.support_node(dt, builder.feet, settle) for _ in range(ground_knots)]
    if torque_weight > 0:
        add_torque_barrier(builder, nodes, torque_weight)
    problem = builder.problem(x0, nodes)
    init_xs = [x0] * (problem.T + 1)
    init_us = problem.quasi_static([x0] * problem.T)
    return Maneuver(name or f"{robot_name}_jump_obstacle", builder, problem, init_xs, init_us, dt, 200,
                    touchdowns, box, landing, flight_nodes, foot_half_length=foot_half_length)


ANYMAL_JUMP_OBSTACLE = dict(box_height=0.1, box_depth=0.05, box_gap=0.03, jump_length=0.9, jump_height=0.15,
                            dt=1e-2, ground_knots=10, flying_knots=15, torque_weight=1e3)
TALOS_LEGS_JUMP_OBSTACLE = dict(box_height=0.05, box_depth=0.1, box_gap=0.08, jump_length=0.55, jump_height=0.1,
                                dt=0.03, ground_knots=10, flying_knots=6, torque_weight=1e3)


# ---------------------------------------------------------------------------------------- metrics
def _momentum_evaluator(state):
    return locomo.ResidualEvaluator(locomo.ResidualCentroidalMomentum(state, np.zeros(6), 0))


def maneuver_extras(maneuver, solver):
    extras = result_extras(solver, maneuver.builder, maneuver.touchdowns)
    for key, value in metrics(maneuver, solver, extras).items():
        extras[f"maneuver_{key}"] = np.array(value)
    return extras


def metrics(maneuver, solver, extras=None):
    """Numbers that say whether the maneuver did what it should (see the module's docstring)."""
    b = maneuver.builder
    if extras is None:
        extras = result_extras(solver, b, maneuver.touchdowns)
    xs = [np.asarray(x) for x in solver.xs]
    us = [np.asarray(u) for u in solver.us]
    out = {"converged": solver.status == "converged", "iterations": int(solver.iter), "cost": float(solver.cost)}
    limit = np.asarray(extras["torque_limit"], dtype=float)
    peak = max((np.max(np.abs(u) / limit) for u in us if u.size == limit.size), default=0.0)
    out["peak_torque_over_limit"] = float(peak)
    force = np.asarray(extras["contact_force_world"], dtype=float)
    fz = force[..., 2]
    ft = np.linalg.norm(force[..., :2], axis=-1)
    ok = np.isfinite(fz)
    weight = b.robot.mass * 9.81
    # friction margin (μ f_z − ‖f_t‖) / (m g): negative when a foot slips or pulls on the ground
    out["min_friction_margin"] = float(np.min((b.mu * fz - ft)[ok]) / weight) if np.any(ok) else float("nan")
    out["min_normal_force"] = float(np.min(fz[ok])) if np.any(ok) else float("nan")
    out["peak_normal_force"] = float(np.max(fz[ok])) if np.any(ok) else float("nan")
    if maneuver.landing:
        k_land = maneuver.flight_nodes[-1] + 1  # the impulse node: its state is the touchdown state
        feet = b.foot_positions(xs[k_land])
        out["landing_error"] = float(max(np.linalg.norm(feet[f] - p) for f, p in maneuver.landing.items()))
    if maneuver.box is not None:
        box, half = maneuver.box, maneuver.foot_half_length
        clear = np.inf
        for k in maneuver.flight_nodes + [maneuver.flight_nodes[-1] + 1]:
            for p in b.foot_positions(xs[k]).values():
                if p[0] + half >= box.x_min and p[0] - half <= box.x_max:  # over the box
                    clear = min(clear, p[2] - box.height)
        out["box_clearance"] = float(clear)  # inf: no foot was over the box in a node (none crossed at one)
        out["feet_crossed_box"] = bool(all(p[0] - half > box.x_max for p in b.foot_positions(xs[-1]).values()))
    if maneuver.flight_nodes:
        out.update(flight_momentum(maneuver, xs, us))
    return out


def _flight_segments(nodes):
    """Runs of consecutive flight nodes."""
    segments, run = [], []
    for k in nodes:
        if run and k != run[-1] + 1:
            segments.append(run)
            run = []
        run.append(k)
    return segments + ([run] if run else [])


def flight_momentum(maneuver, xs, us, substeps=50):
    """Angular momentum about the CoM in the flight phases, where it is conserved (uniform gravity
    exerts no moment about the CoM).

    - plan_drift: max ‖L_k − L_first‖ / scale over the plan's states (symplectic Euler at the plan's
      time step: not a conserving integrator, so this is a discretization error, O(dt));
    - rollout_drift: the same over the flight re-simulated from its first state with the plan's
      torques held over each node, by RK4 at dt / substeps (the physics check of the dynamics).
    scale = the largest ‖L‖ in the flight, or, if the motion carries none (the astronaut: L ≈ 0), the
    largest angular momentum the joints alone carry, ‖A_g[:, 6:] v_joints‖ (the base carries its
    opposite)."""
    b = maneuver.builder
    ev = _momentum_evaluator(b.state)
    nv = b.robot.nv
    fine = locomo.IntegratedActionModelRK4(
        locomo.DifferentialActionModelFreeFwdDynamics(b.state, b.actuation, locomo.CostSum(b.state, b.nu)),
        maneuver.dt / substeps)
    data = fine.createData()

    def joints_only(x):
        y = np.array(x, dtype=float)
        y[b.robot.nq: b.robot.nq + 6] = 0.0
        return ev.calc(y).r[3:].copy()

    plan, rollout = 0.0, 0.0
    for seg in _flight_segments(maneuver.flight_nodes):
        states = [xs[k] for k in seg] + [xs[seg[-1] + 1]]
        L = np.array([ev.calc(x).r[3:].copy() for x in states])
        scale = max(np.max(np.linalg.norm(L, axis=1)),
                    max(np.linalg.norm(joints_only(x)) for x in states), 1e-12)
        plan = max(plan, float(np.max(np.linalg.norm(L - L[0], axis=1)) / scale))
        x = np.array(states[0])
        Lr = [L[0]]
        for k in seg:
            for _ in range(substeps):
                fine.calc(data, x, us[k])
                x = np.array(data.xnext)
            Lr.append(ev.calc(x).r[3:].copy())
        rollout = max(rollout, float(np.max(np.linalg.norm(np.array(Lr) - L[0], axis=1)) / scale))
    return {"flight_angular_momentum_plan_drift": plan, "flight_angular_momentum_rollout_drift": rollout}


# ---------------------------------------------------------------------------------------- scenarios
def _register_jump(name, robot_name, params):
    def build(dt=None, knots=None):
        p = dict(params)
        if dt is not None:
            p["dt"] = dt
        if knots is not None:
            p["flying_knots"] = knots
        return jump_obstacle(robot_name, name=name, **p).scenario()

    scenario(name, f"{robot_name} jumps over a {params['box_height']:.2f} m high, {params['box_depth']:.2f} m deep "
                   f"box (issue 19)")(build)


_register_jump("anymal_jump_obstacle", "anymal", ANYMAL_JUMP_OBSTACLE)
_register_jump("talos_legs_jump_obstacle", "talos_legs", TALOS_LEGS_JUMP_OBSTACLE)
