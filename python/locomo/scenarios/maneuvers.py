"""Dynamic maneuvers (thesis ch. 3.4 and 4.4): jumps over a box, the astronaut reorientation in zero
gravity, long strides, flips. Every builder returns a `Maneuver` (problem, trivial warm start, what the
checks need); the scenarios `locomo solve NAME` wrap them. `metrics(maneuver, solver)` measures the solution: landing
errors, clearance over the box, unwrapped base rotation, angular momentum drift, peak torque / limit,
minimum friction margin. `simulate(maneuver, solver)` executes it in MuJoCo and judges it by its landing.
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
    base_frame: str = ""
    rotation_axis: int = 2  # world axis of yaw_target (0, 1, 2: x, y, z)
    # continuation: builders (no argument) of the problems solved before `problem`, each warm-starting
    # the next (the first one from init_xs / init_us); empty for maneuvers solved directly. Built one at
    # a time: a 200-node Talos problem holds about 1 GB
    stages: list = field(default_factory=list)
    # after the final problem's solve, each pass(maneuver, xs) changes that problem (weights, references)
    # and it is solved again from the last solution: the astronaut's stiffer momentum term, the flips'
    # momentum consistency
    passes: list = field(default_factory=list)
    # the flips' momentum consistency: the final problem's flight-node (cost sum, residual on L about
    # the CoM) pairs, inactive until a pass sets their reference to the solution's mean flight momentum
    momentum_terms: list = field(default_factory=list)
    constrained: bool = False  # hard constraints (ConstraintStacks, control bounds): solved by SolverCSQP
    solver_settings: dict = field(default_factory=dict)  # attributes set on the solver (CSQP's tolerances)
    # constrained: the final problem solved by FDDP first (it ignores the constraints and control bounds),
    # SolverCSQP warm-started from that solution
    fddp_first: bool = False

    def solver(self, problem=None):
        """A solver for `problem` (default the maneuver's): SolverCSQP if the maneuver is constrained,
        else FDDP; `solver_settings` applied."""
        solver = (locomo.SolverCSQP if self.constrained else locomo.SolverFDDP)(
            self.problem if problem is None else problem)
        for key, value in self.solver_settings.items():
            setattr(solver, key, value)
        return solver

    def scenario(self, verbose=True):
        """The final problem, warm-started by the continuation stages (solved here, if any)."""
        xs, us = self.init_xs, self.init_us
        for i, build in enumerate(self.stages):
            stage = build()
            xs, us = _fit_warm_start(self, stage, xs, us)
            solver = self.solver(stage)
            solver.solve(xs, us, self.max_iter)
            del stage
            xs, us = list(solver.xs), list(solver.us)
            if verbose:
                print(f"{self.name}: continuation stage {i + 1}/{len(self.stages) + 1}: {solver.status}, "
                      f"{solver.iter} iterations", flush=True)
        xs, us = _fit_warm_start(self, self.problem, xs, us)
        if self.constrained and self.fddp_first:
            solver = locomo.SolverFDDP(self.problem)
            solver.solve(xs, us, self.max_iter)
            xs, us = list(solver.xs), list(solver.us)
            if verbose:
                print(f"{self.name}: FDDP warm start: {solver.status}, {solver.iter} iterations", flush=True)
        if self.passes:  # the solves but the last one (the caller's)
            solver = self.solver()
            solver.solve(xs, us, self.max_iter)
            for i, change in enumerate(self.passes):
                change(self, list(solver.xs))
                if i < len(self.passes) - 1:
                    solver.solve(list(solver.xs), list(solver.us), self.max_iter)
            xs, us = list(solver.xs), list(solver.us)
        return Scenario(self.name, self.problem, xs, us, max_iter=self.max_iter, dt=self.dt,
                        extras=lambda solver: maneuver_extras(self, solver), constrained=self.constrained)


def _fit_warm_start(maneuver, problem, xs, us):
    """A stage's solution as the warm start of a longer problem: the nodes it lacks get x0 and the
    quasi-static torques (or zero-size controls at impulse nodes)."""
    T = problem.T
    if len(us) >= T:
        return list(xs[:T + 1]), list(us[:T])
    x0 = maneuver.init_xs[0]
    extra_us = problem.quasi_static([x0] * T)[len(us):]
    return list(xs) + [x0] * (T + 1 - len(xs)), list(us) + list(extra_us)


def solve_maneuver(maneuver, max_iter=None, callbacks=()):
    """Solves the continuation stages, then the maneuver's problem, by FDDP (SolverCSQP if the maneuver
    is constrained, after an FDDP solve of the same problem if `fddp_first`). Returns the last solver and
    per-stage (status, iterations, seconds)."""
    import time

    xs, us = maneuver.init_xs, maneuver.init_us
    log = []
    for build in maneuver.stages + [lambda: maneuver.problem]:
        problem = build()
        xs, us = _fit_warm_start(maneuver, problem, xs, us)
        if problem is maneuver.problem and maneuver.constrained and maneuver.fddp_first:
            first = locomo.SolverFDDP(problem)
            t0 = time.perf_counter()
            first.solve(xs, us, max_iter or maneuver.max_iter)
            log.append((first.status, first.iter, time.perf_counter() - t0))
            xs, us = list(first.xs), list(first.us)
        solver = maneuver.solver(problem)
        if callbacks:
            solver.set_callbacks(list(callbacks))
        t0 = time.perf_counter()
        solver.solve(xs, us, max_iter or maneuver.max_iter)
        log.append((solver.status, solver.iter, time.perf_counter() - t0))
        xs, us = list(solver.xs), list(solver.us)
    for change in maneuver.passes:  # re-solve the final problem, changed
        change(maneuver, xs)
        t0 = time.perf_counter()
        solver.solve(xs, us, max_iter or maneuver.max_iter)
        log.append((solver.status, solver.iter, time.perf_counter() - t0))
        xs, us = list(solver.xs), list(solver.us)
    return solver, log


def set_momentum_reference(maneuver, xs):
    """Sets the reference of the flight's momentum-consistency residuals to the mean angular momentum
    about the CoM of `xs`' flight states (conserved in flight: one value for all). Returns it."""
    ev = _momentum_evaluator(maneuver.builder.state)
    L = np.mean([ev.calc(np.asarray(xs[k])).r[3:] for k in maneuver.flight_nodes], axis=0)
    for costs, residual in maneuver.momentum_terms:
        residual.reference = np.concatenate([np.zeros(3), L])
        costs.set_active("momentumConsistency", True)
    return L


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


class _TouchdownVelocity:
    """Mixin: free_touchdown_velocity = True drops the velocities from the touchdown's state
    regularization (the gaits weigh them 10², on the state just before the impact). A flight can't
    shed its angular momentum: that cost made the plans shed it anyway, through the discretization
    error of the last flight step (legs whipped at up to 160 rad/s just before the touchdown)."""

    free_touchdown_velocity = False

    def impulse_state_weights(self):
        w = super().impulse_state_weights()
        if self.free_touchdown_velocity:
            w[self.robot.nv:] = 0.0
        return w


class _JumpCone:
    """Mixin: the support nodes' friction (wrench) cone barrier weighted `cone_weight` (the gaits: 10), the
    quadrupeds' 4-facet cone inscribed in the exact one (the gaits': circumscribed, ‖f_t‖ up to √2 μ f_n)."""

    cone_weight = 1e1
    cone_mu_share = 1.0  # the barrier's cone: μ × this (< 1: a margin for the barrier's softness)
    cone_min_force = 0.0  # N: the barrier's least normal force

    def support_cone_cost(self, costs, foot):
        mu = self.mu * self.cone_mu_share
        if isinstance(self, gaits.BipedGait):
            cone = locomo.WrenchCone(self.surface_rotation, mu, self.foot_half_size, 4, True,
                                     self.cone_min_force)  # inscribed
            residual = locomo.ResidualContactWrenchCone(self.state, f"{foot}_contact", cone, self.nu)
            name = f"{foot}_wrenchCone"
        else:
            cone = locomo.FrictionCone(self.surface_rotation, mu, 4, True, self.cone_min_force)
            residual = locomo.ResidualContactFrictionCone(self.state, f"{foot}_contact", cone, self.nu)
            name = f"{foot}_frictionCone"
        costs.add(name, residual, self.cone_weight, locomo.ActivationQuadraticBarrier(cone.lb, cone.ub))


class _JumpQuadruped(_JumpCone, _TouchdownVelocity, gaits.QuadrupedGait):
    pass


class _JumpBiped(_JumpCone, _TouchdownVelocity, gaits.BipedGait):
    pass


# ---------------------------------------------------------------------------------------- box jumps
# SolverCSQP's settings for the constrained jumps: the absolute KKT residual's last decades are at its noise
# floor (weights up to 1e10; docs/performance.md): the residual relative to its terms (OSQP's stop); a QP
# that stalls for 20 SQP iterations, not 5, before "infeasible"
CONSTRAINED_JUMP_SETTINGS = dict(relative_kkt=True, infeasibility_window=20)

def _flight_dts(h, knots, edge_substeps, edge_nodes=1):
    """The flight's node durations: `knots` nodes of h, the first and the last `edge_nodes` of them split
    in edge_substeps."""
    if edge_substeps == 1:
        return [h] * knots
    if not 2 * edge_nodes <= knots:
        raise ValueError(f"flight_edge_nodes must be ≤ half the flight's {knots} nodes, got {edge_nodes}")
    edge = [h / edge_substeps] * (edge_substeps * edge_nodes)
    return edge + [h] * (knots - 2 * edge_nodes) + edge


def box_guard(box, nominal_x, half_length, clearance, margin=0.005):
    """Where a foot must be in a flight node whose nominal foot position is `nominal_x` (m, world):
    behind the box (its front edge ≤ box.x_min − margin), above it (sole ≥ box.height + clearance) or
    past it (its rear edge ≥ box.x_max + margin), whichever the nominal position's foot overlaps or is
    nearest. Returns the (lb, ub) bounds of the foot's world position; every node gets one, so that a
    plan within them puts no foot into the box at any node."""
    lb, ub = np.full(3, -np.inf), np.full(3, np.inf)
    if nominal_x + half_length < box.x_min:
        ub[0] = box.x_min - half_length - margin
    elif nominal_x - half_length > box.x_max:
        lb[0] = box.x_max + half_length + margin
    else:
        lb[2] = box.height + clearance
    return lb, ub


def jump_obstacle(robot_name, box_height, box_depth, box_gap, jump_length, jump_height, dt, ground_knots,
                  flying_knots, clearance=0.03, foot_half_length=None, torque_weight=0.0, flight_integrator=None,
                  flight_substeps=1, flight_edge_substeps=1, free_touchdown_velocity=False, cone_weight=1e1,
                  cone_mu_share=1.0, cone_min_force=0.0, box_guards="near", guard_weight=1e6, torque_share=1.0,
                  constrain_state_limits=False, constrained=False, max_iter=200, name=None):
    """Take off on all feet, fly over a box and land past it on all feet.

    The box starts `box_gap` ahead of the most forward foot and is `box_depth` deep, `box_height` high.
    The feet land `jump_length` ahead of where they took off (all of them past the box). The flight
    lasts 2 × flying_knots × dt: the first half tracks the CoM up to `jump_height` above its start
    (as the jumping gait does), the second half is free. The feet's guards against the box, quadratic
    barriers of weight `guard_weight` (a node's cost is weighted by its dt: finer nodes need more), by
    where a foot's nominal position (linear in time from takeoff to landing) is: box_guards='near', the
    foot's height ≥ box_height + clearance in the nodes whose nominal position is within reach of the
    box (half its length + 2 cm), none elsewhere; 'every', every foot in every flight node behind the
    box, above it or past it (`box_guard`). Takeoff and landing are on flat ground.
    cone_weight, cone_mu_share, cone_min_force: the support nodes' friction barrier (the gaits': 10, μ,
    0 N; the quadrupeds' cone here inscribed in the exact one) on a cone of cone_mu_share × μ with
    cone_min_force N of least normal force: margins for the barrier's softness.
    torque_weight > 0 adds a quadratic barrier on the torques beyond torque_share × the effort limits.
    flight_integrator ('euler', 'rk4'; default the gait's, Euler), flight_substeps (the flight's nodes at
    dt / flight_substeps, as many times more of them) and flight_edge_substeps (the first and the last
    flight nodes split in as many): the flight's discretization.
    free_touchdown_velocity: the touchdown doesn't weigh the velocities it lands with.
    constrained: hard constraints too, for SolverCSQP (`solve_maneuver` picks it, warm-started by an FDDP
    solve of the same problem): the gaits' (torque limits, the exact friction cone on every support force
    and landing impulse, the soles' CoP; the joint position and velocity limits only with
    constrain_state_limits: these plans exceed the velocity limits at the takeoff and the landing,
    docs/maneuvers.md) and the box guards."""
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
    flight_substeps = _check_int("flight_substeps", flight_substeps, 1, 100)
    flight_edge_substeps = _check_int("flight_edge_substeps", flight_edge_substeps, 1, 100)
    max_iter = _check_int("max_iter", max_iter, 1, 10000)
    cone_weight = _check("cone_weight", cone_weight, 0.0, 1e12, strict_low=False)
    guard_weight = _check("guard_weight", guard_weight, 0.0, 1e12, strict_low=False)
    torque_share = _check("torque_share", torque_share, 0.0, 1.0)
    cone_mu_share = _check("cone_mu_share", cone_mu_share, 0.0, 1.0)
    cone_min_force = _check("cone_min_force", cone_min_force, 0.0, 1e5, strict_low=False)
    if flight_integrator not in (None, "euler", "rk4"):
        raise ValueError(f"flight_integrator must be 'euler' or 'rk4', got {flight_integrator!r}")
    if box_guards not in ("near", "every"):
        raise ValueError(f"box_guards must be 'near' or 'every', got {box_guards!r}")
    robot = robots.load(robot_name)
    biped = robots.info(robot_name).kind == "biped"
    builder = (_JumpBiped if biped else _JumpQuadruped)(robot, constrained=bool(constrained))
    builder.free_touchdown_velocity = bool(free_touchdown_velocity)
    builder.cone_weight = cone_weight
    builder.cone_mu_share = cone_mu_share
    builder.cone_min_force = cone_min_force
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
    if rear + jump_length <= box.x_max:
        raise ValueError(f"jump_length {jump_length} m does not carry the rear feet past the box "
                         f"(needs > {box.x_max - rear:.3f} m with box_gap {box_gap} and box_depth {box_depth})")
    step = np.array([jump_length, 0.0, 0.0])
    com = np.mean(list(feet0.values()), axis=0)
    com[2] = builder.com(x0)[2]
    nodes = [builder.support_node(dt, builder.feet) for _ in range(ground_knots)]
    apex = np.array([jump_length / 2, 0.0, jump_height])
    dts = _flight_dts(dt / flight_substeps, 2 * flying_knots * flight_substeps, flight_edge_substeps)
    starts = np.concatenate([[0.0], np.cumsum(dts)[:-1]])
    duration = 2 * flying_knots * dt
    reach = foot_half_length + 0.02  # box_guards 'near': nominal foot positions this close to the box
    flight_nodes = []
    ground_integrator = builder.integrator
    builder.integrator = flight_integrator or ground_integrator
    for h, start in zip(dts, starts):
        end = (start + h) / (duration / 2)  # the node's end, in half flights: the CoM tracks the apex up to 1
        target = com + apex * end if end <= 1 + 1e-9 else None
        node = builder.support_node(h, [], target)
        s = start / duration  # the node's state: s = 0 is the takeoff state (feet still on the ground)
        for foot, p in feet0.items():
            nominal = p[0] + s * jump_length
            if box_guards == "near":
                if not box.x_min - reach <= nominal <= box.x_max + reach:
                    continue
                lb, ub = np.array([-np.inf, -np.inf, box_height + clearance]), np.full(3, np.inf)
            else:
                lb, ub = box_guard(box, nominal, foot_half_length, clearance)
            residual = locomo.ResidualFrameTranslation(builder.state, foot, np.zeros(3), builder.nu)
            node.differential.costs.add(f"{foot}_overBox", residual, guard_weight,
                                        locomo.ActivationQuadraticBarrier(lb, ub))
            if constrained:
                node.constraints.add(f"{foot}_boxGuard", locomo.ResidualFrameTranslation(
                    builder.state, foot, np.zeros(3), builder.nu), locomo.BoxSet(lb, ub))
        flight_nodes.append(len(nodes))
        nodes.append(node)
    builder.integrator = ground_integrator
    landing = {f: feet0[f] + step for f in builder.feet}
    nodes.append(builder.touchdown_node(builder.feet, [gaits.FootTarget(f, landing[f]) for f in builder.feet]))
    settle = com + step
    nodes += [builder.support_node(dt, builder.feet, settle) for _ in range(ground_knots)]
    if torque_weight > 0:
        add_torque_barrier(builder, nodes, torque_weight, torque_share)

    problem = builder.problem(x0, nodes)
    if constrained and not constrain_state_limits:
        for model in list(problem.running_models) + [problem.terminal_model]:
            if model.constraints is not None and "stateLimits" in model.constraints.names:
                model.constraints.set_active("stateLimits", False)
    init_xs = [x0] * (problem.T + 1)
    init_us = problem.quasi_static([x0] * problem.T)
    return Maneuver(name or f"{robot_name}_jump_obstacle", builder, problem, init_xs, init_us, dt, max_iter,
                    touchdowns, box, landing, flight_nodes, foot_half_length=foot_half_length,
                    constrained=bool(constrained), fddp_first=bool(constrained),
                    solver_settings=dict(CONSTRAINED_JUMP_SETTINGS) if constrained else {})


ANYMAL_JUMP_OBSTACLE_EULER = dict(box_height=0.1, box_depth=0.05, box_gap=0.03, jump_length=0.9, jump_height=0.15,
                                  dt=1e-2, ground_knots=10, flying_knots=15, torque_weight=1e3)
# the scenario: the box 6 cm ahead of the front feet (at 3 cm, once the flight is resolved, the plan put
# the front feet 3.8 cm into the box and asked 1.27 × the torque limits), a 0.95 m jump, pushing off for
# 0.2 s and flying 0.5 s (0.1 s and 0.3 s: the plan pulled on the ground); the flight by RK4 at dt/4, its
# first and last nodes split in 10, the touchdown free of velocity costs (the plan's L drift 0.16 → 6e-7);
# guards and barriers as Talos'
ANYMAL_JUMP_OBSTACLE = dict(ANYMAL_JUMP_OBSTACLE_EULER, box_gap=0.06, jump_length=0.95, ground_knots=20,
                            flying_knots=25, flight_integrator="rk4", flight_substeps=4, flight_edge_substeps=10,
                            free_touchdown_velocity=True, box_guards="every", guard_weight=1e10, cone_weight=1e3,
                            cone_mu_share=0.8, cone_min_force=5.0, torque_share=0.97, max_iter=300)
TALOS_LEGS_JUMP_OBSTACLE_EULER = dict(box_height=0.05, box_depth=0.1, box_gap=0.08, jump_length=0.55,
                                      jump_height=0.1, dt=0.03, ground_knots=10, flying_knots=6, torque_weight=1e3)
# the scenario: the flight by RK4 at dt/12 (the plan's L drift 0.09 → 6e-7), box guards in every flight
# node, stiff at those short nodes (their cost is weighted by the node's dt), the friction barrier on a
# cone of 0.8 μ with 10 N of least normal force and the torque barrier at 0.97 × the limits (the barriers
# are soft: their margins keep the plan inside the exact cone and the limits; docs/maneuvers.md)
TALOS_LEGS_JUMP_OBSTACLE = dict(TALOS_LEGS_JUMP_OBSTACLE_EULER, flight_integrator="rk4", flight_substeps=12,
                                box_guards="every", guard_weight=1e10, cone_weight=1e2, cone_mu_share=0.8,
                                cone_min_force=10.0, torque_share=0.97)


# ---------------------------------------------------------------------------------------- long strides
TALOS_ARM_JOINTS_PREFIXES = ("arm_", "gripper_")


class _StrideGait(gaits.BipedGait):
    """Talos' walking gait with the upper body's velocities (torso, arms, head) regularized with
    `upper_velocity_weight` instead of 10, so that the solver may swing them."""

    def __init__(self, robot, upper_velocity_weight):
        self.upper_velocity_weight = upper_velocity_weight
        super().__init__(robot, feet=["right_sole_link", "left_sole_link"])

    def state_weights(self):
        w = super().state_weights()
        nv = self.robot.nv
        first_upper = self.robot.joint_names.index("torso_1_joint") - 1 + 6  # its index in v
        w[nv + first_upper:] = self.upper_velocity_weight
        return w


def stride(step_length, arms="free", step_height=0.1, dt=0.03, step_knots=25, support_knots=4,
           upper_velocity_weight=1.0, torque_weight=1e2, name=None):
    """Full Talos: double support, a half step of the right foot, double support, a step of the left
    foot of `step_length` (m; 0.8 to 1.0 are the thesis' ch. 3.4 long strides), final double support.

    arms='free': the whole body optimizes, the upper body's velocities lightly regularized
    (`upper_velocity_weight`); arms='locked': the arm and gripper joints locked at the reference
    (a reduced model: the comparison with a motion that can't use the arms' angular momentum).
    Torques within the effort limits (barrier, `torque_weight`)."""
    step_length = _check("step_length", step_length, 0.0, 1.5)
    step_height = _check("step_height", step_height, 0.0, 0.5, strict_low=False)
    dt = _check("dt", dt, 0.0, 0.2)
    step_knots = _check_int("step_knots", step_knots)
    support_knots = _check_int("support_knots", support_knots)
    upper_velocity_weight = _check("upper_velocity_weight", upper_velocity_weight, 0.0, 1e6, strict_low=False)
    torque_weight = _check("torque_weight", torque_weight, 0.0, 1e9, strict_low=False)
    if arms not in ("free", "locked"):
        raise ValueError(f"arms must be 'free' or 'locked', got {arms!r}")
    robot = robots.load("talos")
    if arms == "locked":
        q = robot.reference_configuration("half_sitting")
        locked = [j for j in robot.joint_names if j.startswith(TALOS_ARM_JOINTS_PREFIXES)]
        robot = robot.reduced(locked, q, "talos")
        builder = _StrideGait(robot, 10.0)  # the gait's own weight: nothing to swing but torso and head
    else:
        builder = _StrideGait(robot, upper_velocity_weight)
    touchdowns = _record_touchdowns(builder)
    x0 = builder.x_default
    nodes = builder.walking(x0, step_length=step_length, step_height=step_height, dt=dt, step_knots=step_knots,
                            support_knots=support_knots)
    if torque_weight > 0:
        add_torque_barrier(builder, nodes, torque_weight)
    problem = builder.problem(x0, nodes)
    label = name or f"talos_stride_{round(100 * step_length)}" + ("_arms_locked" if arms == "locked" else "")
    return Maneuver(label, builder, problem, [x0] * (problem.T + 1), problem.quasi_static([x0] * problem.T),
                    dt, 300, touchdowns)


TALOS_STRIDE = dict(step_height=0.1, dt=0.03, step_knots=25, support_knots=4)


def knee_torques(maneuver, solver):
    """Peak |τ| of the knees (leg_*_4_joint), N m."""
    names = maneuver.builder.robot.joint_names[1:]  # actuated joints, in u's order
    knees = [names.index(j) for j in ("leg_left_4_joint", "leg_right_4_joint")]
    return float(max(np.max(np.abs(np.asarray(u)[knees])) for u in solver.us if len(u)))


# ---------------------------------------------------------------------------------------- flips
class _FreeOrientation:
    """Mixin: the gait's state regularization without the base orientation and angular velocity (the
    gaits weigh them 500² and 10²: they would forbid any flip)."""

    free_orientation = True  # False: the gait's weights (the landed nodes: back upright)

    def state_weights(self):
        w = super().state_weights()
        if self.free_orientation:
            nv = self.robot.nv
            w[3:6] = 0.0
            w[nv + 3: nv + 6] = 0.0
        return w


class _FlipQuadruped(_FreeOrientation, _TouchdownVelocity, gaits.QuadrupedGait):
    pass


class _FlipBiped(_FreeOrientation, _TouchdownVelocity, gaits.BipedGait):
    pass


def flip(robot_name, turn=360.0, jump_length=0.0, dt=0.01, ground_knots=20, flying_knots=40, landed_knots=20,
         rotation_weight=1e4, torque_weight=1e2, stages=4, integrator="euler", joint_velocity_limit=None,
         flight_substeps=1, flight_edge_substeps=1, flight_momentum_weight=0.0, momentum_passes=0,
         flight_edge_nodes=1, free_touchdown_velocity=False, torque_share=1.0, flight_rk4_steps=1, name=None):
    """Take off on all feet, turn the base `turn` degrees about the world y axis in flight (> 0: a
    front flip, nose down first; < 0: a back flip), land on all feet `jump_length` ahead, settle.

    Flight nodes track the base orientation Ry(θ_k), θ from 0 to `turn` linearly over the flight (the
    unwrapped rotation; weight `rotation_weight`); the landing impulse pulls the feet onto their
    targets and the base upright; the landed nodes regularize the base orientation as the gaits do
    (the earlier nodes don't: the gaits' 500² would forbid the flip). Torques within torque_share × the
    effort limits (barrier, `torque_weight`).
    joint_velocity_limit (rad/s): a quadratic barrier on the joint velocities in the flight nodes.
    Continuation over `stages` problems: stage i < stages takes off and turns i/stages × turn over the
    flight, which ends the problem (no landing); the last is the whole maneuver. Each warm-starts the
    next (the nodes a stage lacks: x0 and the quasi-static torques); the first starts from x0
    everywhere and the quasi-static torques. (Tracking the whole 360° at once from the
    warm start cancels out: the targets beyond 180° pull the other way.)
    The flight's discretization: its nodes at dt / flight_substeps (as many times more of them), the
    first and the last flight_edge_nodes of them split in flight_edge_substeps (takeoff and touchdown:
    where the plans move fastest and their integrator errs most); flight_rk4_steps (integrator 'rk4'):
    RK4 steps per flight node, the torque held over the node (accuracy without more nodes).
    free_touchdown_velocity: the touchdown doesn't weigh
    the velocities it lands with (see _TouchdownVelocity). flight_momentum_weight > 0 with
    momentum_passes: after the solve, the flight nodes and the touchdown weigh ‖L − L̄‖² (L̄: the
    solution's mean flight angular momentum about the CoM) and the problem is solved again, L̄ updated
    each pass (docs/maneuvers.md: it did not help)."""
    if isinstance(turn, bool) or not isinstance(turn, (int, float, np.floating)) or not np.isfinite(turn) \
            or not 0 < abs(turn) <= 720:
        raise ValueError(f"turn must be a nonzero angle in degrees, |turn| ≤ 720, got {turn!r}")
    jump_length = float(jump_length)
    if not np.isfinite(jump_length) or abs(jump_length) > 2.0:
        raise ValueError(f"jump_length must be finite and within ±2 m, got {jump_length!r}")
    dt = _check("dt", dt, 0.0, 0.2)
    ground_knots = _check_int("ground_knots", ground_knots)
    flying_knots = _check_int("flying_knots", flying_knots, 2)
    landed_knots = _check_int("landed_knots", landed_knots)
    stages = _check_int("stages", stages, 1, 20)
    if integrator not in ("euler", "rk4"):
        raise ValueError(f"integrator must be 'euler' or 'rk4', got {integrator!r}")
    rotation_weight = _check("rotation_weight", rotation_weight, 0.0, 1e9)
    torque_weight = _check("torque_weight", torque_weight, 0.0, 1e9, strict_low=False)
    if joint_velocity_limit is not None:
        joint_velocity_limit = _check("joint_velocity_limit", joint_velocity_limit, 0.0, 1e4)
    flight_substeps = _check_int("flight_substeps", flight_substeps, 1, 100)
    flight_edge_substeps = _check_int("flight_edge_substeps", flight_edge_substeps, 1, 100)
    flight_edge_nodes = _check_int("flight_edge_nodes", flight_edge_nodes, 1, 1000)
    flight_momentum_weight = _check("flight_momentum_weight", flight_momentum_weight, 0.0, 1e12, strict_low=False)
    momentum_passes = _check_int("momentum_passes", momentum_passes, 0, 20)
    torque_share = _check("torque_share", torque_share, 0.0, 1.0)
    flight_rk4_steps = _check_int("flight_rk4_steps", flight_rk4_steps, 1, 100)
    if flight_rk4_steps > 1 and integrator != "rk4":
        raise ValueError(f"flight_rk4_steps needs integrator 'rk4', got {integrator!r}")
    if momentum_passes and not flight_momentum_weight > 0:
        raise ValueError("momentum_passes needs flight_momentum_weight > 0")
    robot = load_robot(robot_name)
    biped = robot_name in robots.names() and robots.info(robot_name).kind == "biped"
    builder = (_FlipBiped if biped else _FlipQuadruped)(robot, integrator=integrator)
    builder.free_touchdown_velocity = bool(free_touchdown_velocity)
    base_frame = robot.frame_names[2]
    x0 = builder.x_default
    feet0 = builder.foot_positions(x0)
    for p in feet0.values():
        p[2] = 0.0
    step = np.array([jump_length, 0.0, 0.0])
    com = np.mean(list(feet0.values()), axis=0)
    com[2] = builder.com(x0)[2]
    landing = {f: feet0[f] + step for f in builder.feet}

    def rotation_y(angle):
        c, s_ = np.cos(angle), np.sin(angle)
        return np.array([[c, 0.0, s_], [0.0, 1.0, 0.0], [-s_, 0.0, c]])

    def nodes_for(fraction):
        """Stage `fraction` < 1: take off and turn fraction × turn over the whole flight, the flight's
        end as the terminal node; fraction 1: the whole maneuver with the landing."""
        touchdowns = [[(f, landing[f]) for f in builder.feet]]  # what result_extras records of a gait
        nodes = [builder.support_node(dt, builder.feet) for _ in range(ground_knots)]
        flight_nodes = []
        builder.rk4_steps = flight_rk4_steps
        for k, start in enumerate(flight_starts + ([flight_time] if fraction < 1 else [])):
            node = builder.support_node(flight_dts[min(k, len(flight_dts) - 1)], [])
            node.differential.costs.add(
                "baseRotation", locomo.ResidualFrameRotation(builder.state, base_frame,
                                                             rotation_y(fraction * total * start / flight_time),
                                                             builder.nu),
                rotation_weight)
            if flight_momentum_weight > 0 and fraction == 1:  # switched on by the momentum passes
                residual = locomo.ResidualCentroidalMomentum(builder.state, np.zeros(6), builder.nu)
                momentum_terms.append((node.differential.costs, residual))
                node.differential.costs.add("momentumConsistency", residual, flight_momentum_weight,
                                            locomo.ActivationWeightedQuadratic(np.array([0.0] * 3 + [1.0] * 3)),
                                            False)
            if joint_velocity_limit is not None:
                nv = robot.nv
                lb = np.concatenate([np.full(nv + 6, -np.inf), np.full(nv - 6, -joint_velocity_limit)])
                node.differential.costs.add(
                    "jointVelocityLimit", locomo.ResidualState(builder.state, builder.state.zero(), builder.nu), 1e3,
                    locomo.ActivationQuadraticBarrier(lb, -lb))
            flight_nodes.append(len(nodes))
            nodes.append(node)
        builder.rk4_steps = 1
        if fraction < 1:
            if torque_weight > 0:
                add_torque_barrier(builder, nodes, torque_weight, torque_share)
            return builder.problem(x0, nodes), [], flight_nodes[:-1]
        touchdown = builder.touchdown_node(builder.feet, [gaits.FootTarget(f, landing[f]) for f in builder.feet])
        touchdown.costs.add("baseRotation", locomo.ResidualFrameRotation(builder.state, base_frame, np.eye(3), 0),
                            rotation_weight * 10)
        if flight_momentum_weight > 0:  # the touchdown's state ends the flight too
            residual = locomo.ResidualCentroidalMomentum(builder.state, np.zeros(6), 0)
            momentum_terms.append((touchdown.costs, residual))
            touchdown.costs.add("momentumConsistency", residual, flight_momentum_weight,
                                locomo.ActivationWeightedQuadratic(np.array([0.0] * 3 + [1.0] * 3)), False)
        nodes.append(touchdown)
        builder.free_orientation = False
        nodes += [builder.support_node(dt, builder.feet, com + step) for _ in range(landed_knots)]
        builder.free_orientation = True
        if torque_weight > 0:
            add_torque_barrier(builder, nodes, torque_weight, torque_share)
        return builder.problem(x0, nodes), touchdowns, flight_nodes

    flight_dts = _flight_dts(dt / flight_substeps, flying_knots * flight_substeps, flight_edge_substeps,
                             flight_edge_nodes)
    flight_starts = list(np.concatenate([[0.0], np.cumsum(flight_dts)[:-1]]))
    flight_time = float(np.sum(flight_dts))
    total = np.radians(turn)
    momentum_terms = []
    problem, touchdowns, flight_nodes = nodes_for(1.0)
    stage_builders = [lambda f=(i + 1) / stages: nodes_for(f)[0] for i in range(stages - 1)]
    return Maneuver(name or f"{robot_name}_flip", builder, problem, [x0] * (problem.T + 1),
                    problem.quasi_static([x0] * problem.T), dt, 300, touchdowns, None, landing, flight_nodes,
                    total, base_frame=base_frame, rotation_axis=1, stages=stage_builders,
                    momentum_terms=momentum_terms, passes=[set_momentum_reference] * momentum_passes)


# the flight at dt/4 (5 ms), its first and last nodes split in 10, two RK4 steps per flight node: the
# plan's L drift 6.5e-5 → 1.8e-5 (RK4 of order 2 on SE(3)) → 1.2e-6 (RKMK4) → 3.4e-7 (docs/maneuvers.md)
TALOS_LEGS_FRONT_FLIP = dict(turn=360.0, jump_length=0.0, dt=0.02, ground_knots=25, flying_knots=30,
                             landed_knots=20, stages=4, integrator="rk4", flight_substeps=4, flight_edge_substeps=10,
                             flight_rk4_steps=2)
# the touchdown free of velocity costs, its first and last flight nodes split in 20, the flight's joint
# velocities within 30 rad/s: what brought the plan's momentum drift from 1.0 to 6e-7 (docs/maneuvers.md)
SOLO12_BACKFLIP = dict(turn=-360.0, jump_length=0.0, dt=0.01, ground_knots=20, flying_knots=40, landed_knots=20,
                       stages=4, integrator="rk4", free_touchdown_velocity=True, flight_edge_substeps=20,
                       joint_velocity_limit=30.0)


# ---------------------------------------------------------------------------------------- astronaut
def _rotation_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def load_robot(name):
    """robots.load(name), or example-robot-data's `human` / `bolt` through robots.load_urdf (they are not
    in locomo.robots' table; human has no SRDF: its reference is the neutral configuration)."""
    if name in robots.names():
        return robots.load(name)
    root = robots.robots_dir()
    if name == "human":
        return robots.load_urdf(f"{root}/human_description/robots/human.urdf", None, True, "human")
    if name == "bolt":
        return robots.load_urdf(f"{root}/bolt_description/robots/bolt.urdf",
                                f"{root}/bolt_description/srdf/bolt.srdf", True, "bolt")
    robots.info(name)  # ValueError with the closest names


class FreeBody:
    """What metrics and result_extras need of a builder, for a robot without contacts."""

    mu = 1.0

    def __init__(self, robot, reference=None):
        self.robot = robot
        self.state = locomo.StateMultibody(robot)
        self.actuation = locomo.Actuation.floating_base(self.state)
        self.nu = self.actuation.nu
        self.feet = []
        if reference is None:
            q0 = np.zeros(robot.nq)
            q0[6] = 1.0
        else:
            q0 = robot.reference_configuration(reference)
        self.x_default = np.concatenate([q0, np.zeros(robot.nv)])
        self._com = locomo.ResidualEvaluator(locomo.ResidualCoMPosition(self.state, np.zeros(3), 0))

    def com(self, x):
        return self._com.calc(x).r.copy()

    def foot_positions(self, x):
        return {}


def astronaut(robot_name="talos", turn=360.0, duration=10.0, dt=0.05, stages=4, axis="z", base_frame=None,
              rotation_weight=1e3, momentum_weight=1e3, torque_weight=1e2, gravity=(0.0, 0.0, 0.0),
              integrator="euler", final_momentum_weight=None, name=None):
    """Zero gravity, no contact, rest to rest: the base turns `turn` degrees about the world `axis` with
    the limbs alone (thesis ch. 3.4, the astronaut reorientation; the system is non-holonomic: the
    angular momentum stays zero).

    Gravity: the robot under `gravity` (default zero: `Robot.with_gravity`). Any uniform field gives the
    same motion relative to the CoM (no moment about it): (0, 0, −9.81) is the free fall, whose base
    also drops ½ g t², which no cost weighs.

    Costs per node: the base orientation tracks Rz(ψ(t)) with ψ smooth from 0 to `turn` (zero rate at
    both ends: the unwrapped rotation is tracked, 360° is not 0°), weight `rotation_weight`; the
    angular momentum about the CoM is held at 0 (weight `momentum_weight`: the true dynamics conserve
    it, the discretization does not exactly, and without this cost the solver exploits that error);
    joints near the reference, velocities small, joint position / velocity limits (barrier), torques
    within the effort limits (barrier, `torque_weight`). Terminal: the rotation, joints at the
    reference and every velocity zero, weighted 1e3 × more.
    Continuation: `stages` problems with turns turn/stages, 2 turn/stages, …, turn, each warm-starting
    the next; the first starts from x0 everywhere and zero torques. final_momentum_weight: after the
    last stage, its momentum weight is raised to this and it is solved again from its solution (1e6:
    the plan's own states keep L ≤ 1e-6 of the joints' momentum; 1e3 alone leaves ~5e-4 — through
    the Euler step's own O(dt²) lever on L: the plan is no more accurate for it, docs/maneuvers.md).
    integrator: 'euler' (symplectic) or 'rk4'."""
    if isinstance(turn, bool) or not isinstance(turn, (int, float, np.floating)) or not np.isfinite(turn) \
            or not 0 < abs(turn) <= 1080:
        raise ValueError(f"turn must be a nonzero angle in degrees, |turn| ≤ 1080, got {turn!r}")
    duration = _check("duration", duration, 0.0, 60.0)
    dt = _check("dt", dt, 0.0, 0.5)
    stages = _check_int("stages", stages, 1, 20)
    if axis not in ("x", "y", "z"):
        raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")
    for arg, value in (("rotation_weight", rotation_weight), ("momentum_weight", momentum_weight),
                       ("torque_weight", torque_weight)):
        _check(arg, value, 0.0, 1e12, strict_low=False)
    if final_momentum_weight is not None:
        final_momentum_weight = _check("final_momentum_weight", final_momentum_weight, 0.0, 1e12)
    try:
        gravity = np.array(gravity, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"gravity must be a 3-vector (m/s²), got {gravity!r}") from None
    if gravity.shape != (3,) or not np.all(np.isfinite(gravity)) or np.linalg.norm(gravity) > 100.0:
        raise ValueError(f"gravity must be a finite 3-vector (m/s²) of norm ≤ 100, got {gravity!r}")
    if integrator not in ("euler", "rk4"):
        raise ValueError(f"integrator must be 'euler' or 'rk4', got {integrator!r}")
    knots = int(round(duration / dt))
    if knots < 2 or knots > 5000:
        raise ValueError(f"duration / dt must give 2 to 5000 nodes, got {knots} (duration {duration}, dt {dt})")
    robot = load_robot(robot_name)
    if not np.array_equal(gravity, np.asarray(robot.gravity)):
        robot = robot.with_gravity(gravity, name=robot.name)
    refs = robot.reference_configuration_names
    body = FreeBody(robot, "half_sitting" if "half_sitting" in refs else None)
    base_frame = base_frame or robot.frame_names[2]
    robot.frame_id(base_frame)  # clear error for an unknown frame
    st, nu, nq, nv = body.state, body.nu, robot.nq, robot.nv
    x0 = body.x_default
    lb, ub = locomo.state_limit_bounds(st)
    limit = np.asarray(robot.effort_limit, dtype=float)[nv - nu:]
    axis_index = "xyz".index(axis)
    permute = np.roll(np.eye(3), axis_index - 2, axis=(0, 1))  # maps z onto the chosen axis
    weights = np.array([0.0] * 6 + [1.0] * (nv - 6) + [0.0] * 3 + [1.0] * 3 + [1.0] * (nv - 6))

    def node(angle, rate, terminal, collect=None):
        costs = locomo.CostSum(st, nu)
        if collect is not None:
            collect.append(costs)
        rotation = permute @ _rotation_z(angle) @ permute.T
        costs.add("baseRotation", locomo.ResidualFrameRotation(st, base_frame, rotation, nu),
                  rotation_weight * (1e3 if terminal else 1.0))
        reference = x0.copy()
        reference[nq + 3 + axis_index] = rate  # the base's angular velocity (its frame ≈ the world's)
        costs.add("stateReg", locomo.ResidualState(st, reference, nu), 1e-1 * (1e4 if terminal else 1.0),
                  locomo.ActivationWeightedQuadratic(weights))
        costs.add("angularMomentum", locomo.ResidualCentroidalMomentum(st, np.zeros(6), nu), momentum_weight,
                  locomo.ActivationWeightedQuadratic(np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])))
        costs.add("stateBounds", locomo.ResidualState(st, st.zero(), nu), 1e3,
                  locomo.ActivationQuadraticBarrier(lb, ub))
        if not terminal:
            costs.add("ctrlReg", locomo.ResidualControl(st, np.zeros(nu)), 1e-3)
            if torque_weight > 0 and np.all(limit > 0):
                costs.add("torqueLimit", locomo.ResidualControl(st, np.zeros(nu)), torque_weight,
                          locomo.ActivationQuadraticBarrier(-limit, limit))
        dam = locomo.DifferentialActionModelFreeFwdDynamics(st, body.actuation, costs)
        if integrator == "rk4":
            return locomo.IntegratedActionModelRK4(dam, dt)
        return locomo.IntegratedActionModelEuler(dam, dt)

    def problem(total, collect=None):
        # ψ(t) = total (t/T − sin(2π t/T) / 2π): from 0 to total, zero rate at both ends
        T = knots * dt
        angle = lambda t: total * (t / T - np.sin(2 * np.pi * t / T) / (2 * np.pi))
        rate = lambda t: total / T * (1 - np.cos(2 * np.pi * t / T))
        nodes = [node(angle(k * dt), rate(k * dt), False, collect) for k in range(knots)]
        return locomo.ShootingProblem(x0, nodes, node(total, 0.0, True, collect))

    total = np.radians(turn)
    stage_builders = [lambda f=(i + 1) / stages: problem(total * f) for i in range(stages - 1)]
    final_costs = []
    passes = []
    if final_momentum_weight is not None:
        def stiffen(maneuver, xs):
            for costs in final_costs:
                costs.set_weight("angularMomentum", final_momentum_weight)
        passes.append(stiffen)
    return Maneuver(name or f"{robot_name}_astronaut", body, problem(total, final_costs), [x0] * (knots + 1),
                    [np.zeros(nu)] * knots, dt, 300, [], None, {}, list(range(knots)), total,
                    base_frame=base_frame, rotation_axis=axis_index, stages=stage_builders, passes=passes)


TALOS_ASTRONAUT = dict(turn=360.0, duration=10.0, dt=0.05, stages=4, final_momentum_weight=1e6)
TALOS_ASTRONAUT_WEIGHTS = dict(rotation=1e3, momentum=1e3, torque=1e2)  # astronaut()'s defaults


def _quaternion_matrix(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _exp3(w):
    angle = np.linalg.norm(w)
    if angle < 1e-12:
        return np.eye(3)
    k = np.asarray(w) / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _log3(R):
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-9:
        return w / 2
    if np.pi - angle < 1e-6:  # near π: from the diagonal
        axis = np.sqrt(np.maximum((np.diag(R) + 1) / 2, 0.0))
        axis *= np.where(w >= 0, 1.0, -1.0)
        return angle * axis / max(np.linalg.norm(axis), 1e-12)
    return angle / (2 * np.sin(angle)) * w


def turn_about_axis(xs, axis):
    """The base's turn about the world `axis` (0, 1, 2), unwrapped over the nodes (radians): the angle
    swept by a body axis perpendicular to it (body x for a turn about z, body z for x or y), projected
    on the plane perpendicular to `axis`. Unlike a sum of rotation vectors, it doesn't depend on the
    twists about other axes on the way."""
    body = 0 if axis == 2 else 2
    u, w = [(1, 2), (2, 0), (0, 1)][axis]  # the plane ⊥ axis, right-handed: angle from u towards w
    angles = []
    for x in xs:
        v = _quaternion_matrix(np.asarray(x)[3:7])[:, body]
        angles.append(np.arctan2(v[w], v[u]))
    angles = np.unwrap(np.array(angles))
    return float(angles[-1] - angles[0])


def unwrapped_rotation(robot, xs):
    """The base's rotation, unwrapped: the sum over nodes of the world-frame rotation vector from one
    state's base orientation to the next's (each step turns < 180°). Returns an array (nodes, 3)."""
    total = np.zeros(3)
    out = [total.copy()]
    for a, b in zip(xs[:-1], xs[1:]):
        Ra, Rb = _quaternion_matrix(np.asarray(a)[3:7]), _quaternion_matrix(np.asarray(b)[3:7])
        total = total + _log3(Rb @ Ra.T)
        out.append(total.copy())
    return np.array(out)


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
    if not all(np.all(np.isfinite(x)) for x in xs):
        out["converged"] = False
        out["non_finite"] = True
        return out
    limit = np.asarray(extras["torque_limit"], dtype=float)
    peak = max((np.max(np.abs(u) / limit) for u in us if u.size == limit.size), default=0.0)
    out["peak_torque_over_limit"] = float(peak)
    out["peak_torque"] = float(max((np.max(np.abs(u)) for u in us if u.size), default=0.0))  # N m
    nv = b.robot.nv
    v_limit = np.asarray(locomo.state_limit_bounds(b.state)[1], dtype=float)[nv + 6:]
    if v_limit.size and np.all(np.isfinite(v_limit)) and np.all(v_limit > 0):  # the joints' velocity limits
        out["peak_joint_velocity_over_limit"] = float(max(np.max(np.abs(x[b.robot.nq + 6:]) / v_limit) for x in xs))
    force = np.asarray(extras["contact_force_world"], dtype=float)
    fz = force[..., 2]
    ft = np.linalg.norm(force[..., :2], axis=-1)
    ok = np.isfinite(fz)
    weight = b.robot.mass * 9.81
    # friction margin (μ f_z − ‖f_t‖) / (m g): negative when a foot slips or pulls on the ground
    out["min_friction_margin"] = float(np.min((b.mu * fz - ft)[ok]) / weight) if np.any(ok) else float("nan")
    out["min_normal_force"] = float(np.min(fz[ok])) if np.any(ok) else float("nan")
    out["peak_normal_force"] = float(np.max(fz[ok])) if np.any(ok) else float("nan")
    targets = np.asarray(extras["footstep_targets"], dtype=float).reshape(-1, 3)
    if len(targets):
        errors = [np.linalg.norm(b.foot_positions(xs[k])[f] - p)
                  for f, p, k in zip(extras["footstep_frames"], targets, extras["footstep_nodes"])]
        out["footstep_error"] = float(max(errors))  # at the touchdown (impulse) nodes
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
    if maneuver.yaw_target is not None:
        rotation = unwrapped_rotation(b.robot, xs)
        out["final_rotation_deg"] = np.degrees(rotation[-1]).tolist()
        turned = turn_about_axis(xs, maneuver.rotation_axis)  # unwrapped, about the target's axis
        out["turned_deg"] = float(np.degrees(turned))
        target = np.zeros(3)
        target[maneuver.rotation_axis] = maneuver.yaw_target
        R_target = _exp3(target)
        R_final = _quaternion_matrix(np.asarray(xs[-1])[3:7])
        error = np.degrees(np.linalg.norm(_log3(R_target.T @ R_final)))
        # the right orientation, reached by the right number of turns (360° is not 0°)
        if abs(turned - maneuver.yaw_target) > np.pi:
            error = max(error, float(np.degrees(abs(turned - maneuver.yaw_target))))
        out["rotation_error_deg"] = float(error)
        nq = b.robot.nq
        out["final_velocity_norm"] = float(np.linalg.norm(xs[-1][nq + 3:]))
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
    exerts no moment about the CoM), and the plan's discretization error there.

    For each flight node k, the exact flow from the plan's state x_k under its torque u_k (held over
    the node) is integrated by RK4 at dt / substeps; then
    - rollout_drift: max ‖L(flow_k) − L(x_k)‖ / scale (the physics check: the dynamics conserve L);
    - plan_drift: max ‖L_k − L_first‖ / scale over the plan's states (the plan's integrator, e.g.
      symplectic Euler, does not conserve L exactly: an O(dt) discretization error);
    - local_orientation_error_deg: Σ_k of the angle between the plan's next base orientation and the
      flow's (what the plan's rotation owes to its discretization, at most).
    - open_loop_orientation_error_deg: the exact flow of the whole flight from its first state under
      the plan's torques (what executing them open loop does): the angle between its base orientation
      at the flight's end and the plan's; open_loop_momentum_drift: its L drift (conserved: ~0).
    scale = the largest ‖L‖ in the flight, or, if the motion carries none (the astronaut: L ≈ 0), the
    largest angular momentum the joints alone carry, ‖A_g[:, 6:] v_joints‖ (the base carries its
    opposite)."""
    if not (isinstance(substeps, int) and substeps > 0):
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    b = maneuver.builder
    ev = _momentum_evaluator(b.state)
    free = locomo.DifferentialActionModelFreeFwdDynamics(b.state, b.actuation, locomo.CostSum(b.state, b.nu))
    fine = {}  # node dt → (a node of `substeps` RK4 steps, its data)

    def flow(k):
        dt = float(maneuver.problem.running_models[k].dt) if k < maneuver.problem.T else maneuver.dt
        if dt not in fine:
            model = locomo.IntegratedActionModelRK4(free, dt, substeps)
            fine[dt] = (model, model.createData())
        return fine[dt]

    def joints_only(x):
        y = np.array(x, dtype=float)
        y[b.robot.nq: b.robot.nq + 6] = 0.0
        return ev.calc(y).r[3:].copy()

    plan, rollout, orientation, open_loop, open_loop_drift = 0.0, 0.0, 0.0, 0.0, 0.0
    for seg in _flight_segments(maneuver.flight_nodes):
        states = [xs[k] for k in seg] + [xs[seg[-1] + 1]]
        L = np.array([ev.calc(x).r[3:].copy() for x in states])
        scale = max(np.max(np.linalg.norm(L, axis=1)),
                    max(np.linalg.norm(joints_only(x)) for x in states), 1e-12)
        plan = max(plan, float(np.max(np.linalg.norm(L - L[0], axis=1)) / scale))
        chained = np.array(states[0])  # the exact flow of the whole flight from its first state
        for i, k in enumerate(seg):
            x = np.array(states[i])
            fine_model, data = flow(k)
            fine_model.calc(data, x, us[k])
            x = np.array(data.xnext)
            fine_model.calc(data, chained, us[k])
            chained = np.array(data.xnext)
            rollout = max(rollout, float(np.linalg.norm(ev.calc(x).r[3:] - L[i]) / scale))
            R_plan = _quaternion_matrix(np.asarray(states[i + 1])[3:7])
            R_flow = _quaternion_matrix(x[3:7])
            orientation += float(np.degrees(np.linalg.norm(_log3(R_plan.T @ R_flow))))
        R_chained = _quaternion_matrix(chained[3:7])
        open_loop = max(open_loop, float(np.degrees(np.linalg.norm(_log3(R_plan.T @ R_chained)))))
        open_loop_drift = max(open_loop_drift, float(np.linalg.norm(ev.calc(chained).r[3:] - L[0]) / scale))
    return {"flight_angular_momentum_plan_drift": plan, "flight_angular_momentum_rollout_drift": rollout,
            "flight_local_orientation_error_deg": orientation, "flight_open_loop_orientation_error_deg": open_loop,
            "flight_open_loop_momentum_drift": open_loop_drift}


# ---------------------------------------------------------------------------------------- scenarios
def _register_jump(name, robot_name, params):
    def build(dt=None, knots=None, constrained=False):
        p = dict(params)
        if dt is not None:
            p["dt"] = dt
        if knots is not None:
            p["flying_knots"] = knots
        return jump_obstacle(robot_name, name=name, constrained=constrained, **p).scenario()

    scenario(name, f"{robot_name} jumps over a {params['box_height']:.2f} m high, {params['box_depth']:.2f} m deep "
                   f"box (issue 19; --constrained: hard friction, torque and box constraints, FDDP then CSQP)",
             constrained=True)(build)


def _astronaut_scenario(dt=None, knots=None):
    p = dict(TALOS_ASTRONAUT)
    if dt is not None:
        p["dt"] = dt
    if knots is not None:
        p["duration"] = knots * p["dt"]
    return astronaut("talos", name="talos_astronaut", **p).scenario()


scenario("talos_astronaut", "Talos in zero gravity turns its base 360° about the vertical with its limbs alone "
                            "(continuation: 4 stages; --knots: nodes)")(_astronaut_scenario)
def _register_stride(length_cm, arms):
    name = f"talos_stride_{length_cm}" + ("_arms_locked" if arms == "locked" else "")

    def build(dt=None, knots=None):
        p = dict(TALOS_STRIDE)
        if dt is not None:
            p["dt"] = dt
        if knots is not None:
            p["step_knots"] = knots
        return stride(length_cm / 100, arms, name=name, **p).scenario()

    what = "the whole body (arms free)" if arms == "free" else "the arms locked at the reference"
    scenario(name, f"Talos walks with a {length_cm} cm step, {what} (issue 19)")(build)


def _backflip_scenario(dt=None, knots=None):
    p = dict(SOLO12_BACKFLIP)
    if dt is not None:
        p["dt"] = dt
    if knots is not None:
        p["flying_knots"] = knots
    return flip("solo12", name="solo12_backflip", **p).scenario()


scenario("solo12_backflip", "Solo12 back flip: 360° pitch in flight, lands on its four feet (RK4; continuation: "
                            "4 stages; --knots: flying knots)")(_backflip_scenario)
def _front_flip_scenario(dt=None, knots=None):
    p = dict(TALOS_LEGS_FRONT_FLIP)
    if dt is not None:
        p["dt"] = dt
    if knots is not None:
        p["flying_knots"] = knots
    return flip("talos_legs", name="biped_front_flip", **p).scenario()


scenario("biped_front_flip", "Talos legs front flip: 360° pitch in flight, lands on both feet (RK4; "
                             "continuation: 4 stages; --knots: flying knots)")(_front_flip_scenario)
for _length in (80, 90, 100):
    _register_stride(_length, "free")
    _register_stride(_length, "locked")
_register_jump("anymal_jump_obstacle", "anymal", ANYMAL_JUMP_OBSTACLE)
_register_jump("talos_legs_jump_obstacle", "talos_legs", TALOS_LEGS_JUMP_OBSTACLE)


# ---------------------------------------------------------------------------------------- MuJoCo
LANDING_FOOT_TOLERANCE = 0.05  # m: a simulated foot this close to its target (the plan's: 1 cm)


def maneuver_plan(maneuver, solver):
    """The solved maneuver as a locomo.sim Plan (its own entry points know the legged scenarios only)."""
    from locomo.sim import plan as sim_plan

    b = maneuver.builder
    if not b.feet:
        raise ValueError(f"{maneuver.name} has no feet: nothing to land in MuJoCo")
    if b.robot.name not in robots.names() or robots.load(b.robot.name).nq != b.robot.nq:
        raise ValueError(f"{maneuver.name} plans on a reduced or unlisted model of {b.robot.name} "
                         f"(nq {b.robot.nq}): locomo.sim simulates the robots of locomo.robots whole")
    feet = list(b.feet)
    support, impulse, dts = [], [], []
    for model in maneuver.problem.running_models:
        sup, imp = sim_plan.node_support(model, feet)
        support.append(sup)
        impulse.append(imp)
        dts.append(0.0 if imp else float(model.dt))
    times = np.concatenate([[0.0], np.cumsum(dts)])
    return sim_plan.Plan(maneuver.name, b.robot.name, maneuver.problem, solver, [np.array(x) for x in solver.xs],
                         [np.array(u) for u in solver.us], feet, support, np.array(impulse), np.array(dts), times, b)


def simulate(maneuver, solver, controller="riccati", duration=None, return_arrays=False):
    """The plan executed in MuJoCo by locomo.sim under `controller` (a locomo.sim Plan built here: its
    own entry points know the legged scenarios only), judged by its landing.

    controller: a name of locomo.sim's controllers (open-loop, pd, riccati, mpc) or of
    locomo.sim.controllers.MANEUVER_CONTROLLERS (riccati-substep, riccati-stance), or a factory
    (plan, sim_model) → controller (t, x) → u.
    locomo.sim stops at its fall detector: base below half its height, tilt > 45°, or divergence. A flip
    tilts by design, so for a maneuver that turns its base (yaw_target set) the tilt test is off while it
    runs, and the motion is judged afterwards: `landed` when, from the touchdown on, the base stays
    above half its height at x0 and within 45° of upright, and at the end every foot is within
    LANDING_FOOT_TOLERANCE of its landing target (feet with no target: the plan's final positions).
    `executes`: the simulation did not stop (fell) and the robot landed. Also `max_orientation_error_deg`:
    the largest angle between the simulated and the planned base orientation (a flip that follows its
    plan stays small, a failed one does not). Returns the summary's scalars and these (with
    return_arrays, also the simulation's arrays: (out, arrays))."""
    from locomo.sim import controllers as sim_controllers
    from locomo.sim import model as sim_model_module
    from locomo.sim import run as sim_run

    names = sim_run.CONTROLLER_NAMES + tuple(sim_controllers.MANEUVER_CONTROLLERS)
    if isinstance(controller, str) and controller not in names:
        raise ValueError(f"controller must be one of {', '.join(names)} or a factory (plan, sim_model) -> "
                         f"controller, got {controller!r}")
    if not isinstance(controller, str) and not callable(controller):
        raise TypeError(f"controller must be a name ({', '.join(names)}) or a factory (plan, sim_model) -> "
                        f"controller, got {type(controller).__name__}")
    if not isinstance(return_arrays, bool):
        raise TypeError(f"return_arrays must be True or False, got {return_arrays!r}")
    b = maneuver.builder
    plan = maneuver_plan(maneuver, solver)
    xs, impulse, times = plan.xs, plan.impulse, plan.times
    sim_model = sim_model_module.build(plan.robot_name, plan.xs[0])
    if isinstance(controller, str) and controller in sim_controllers.MANEUVER_CONTROLLERS:
        controller = sim_controllers.MANEUVER_CONTROLLERS[controller](plan, sim_model)
    elif not isinstance(controller, str):
        controller = controller(plan, sim_model)
        if not callable(controller):
            raise TypeError(f"controller: the factory returned a {type(controller).__name__}, not a controller "
                            f"(t, x) -> u")
    flip_aware = maneuver.yaw_target is not None
    tilt = sim_run.FALL_TILT_RAD
    if flip_aware:
        sim_run.FALL_TILT_RAD = np.inf  # (a module constant: restored below)
    try:
        arrays, summary = sim_run.simulate(plan, controller, duration, sim_model=sim_model)
    finally:
        sim_run.FALL_TILT_RAD = tilt
    out = {k: summary[k] for k in ("fell", "fell_reason", "fell_time_s", "plan_duration_s", "simulated_s",
                                   "final_base_error_m", "max_torque_ratio", "max_slip_m", "plan_pulling_contacts")
           if k in summary}
    out["flip_aware"] = flip_aware
    t, sim_xs, ref_xs = arrays["t"], arrays["xs"], arrays["xs_plan"]
    out["max_orientation_error_deg"] = float(max(
        np.degrees(np.linalg.norm(_log3(_quaternion_matrix(r[3:7]).T @ _quaternion_matrix(x[3:7]))))
        for x, r in zip(sim_xs, ref_xs)))
    k_land = next((k for k in range(len(impulse)) if impulse[k]), None)
    t_land = times[k_land] if k_land is not None else 0.0
    h0 = xs[0][2] - summary["floor_height_m"]
    after = t >= t_land
    heights = sim_xs[after, 2] - summary["floor_height_m"]
    tilts = [sim_run._tilt(np.concatenate([x[:3], [x[6]], x[3:6]])) for x in sim_xs[after]]  # (w, x, y, z)
    targets = dict(b.foot_positions(xs[-1]))
    targets.update(maneuver.landing)
    final_feet = b.foot_positions(sim_xs[-1])
    foot_error = max(np.linalg.norm(final_feet[f] - p) for f, p in targets.items())
    out["landing_time_s"] = float(t_land)
    out["min_base_height_after_landing_m"] = float(np.min(heights)) if len(heights) else float("nan")
    out["max_tilt_after_landing_deg"] = float(np.degrees(max(tilts))) if tilts else float("nan")
    out["final_foot_error_m"] = float(foot_error)
    reasons = []
    if not len(heights):
        reasons.append("stopped before the landing")
    else:
        if np.min(heights) < sim_run.FALL_HEIGHT_RATIO * h0:
            reasons.append("base height after the landing")
        if max(tilts) > sim_run.FALL_TILT_RAD:
            reasons.append("tilt after the landing")
    if foot_error > LANDING_FOOT_TOLERANCE:
        reasons.append(f"feet {100 * foot_error:.0f} cm off their targets")
    out["landed"] = not reasons
    out["landing_reason"] = "; ".join(reasons)
    out["executes"] = bool(out["landed"] and not summary["fell"])
    out["controller"] = summary["controller"]
    return (out, arrays) if return_arrays else out
