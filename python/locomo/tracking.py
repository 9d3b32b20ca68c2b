"""Whole-body tracking of a centroidal plan (thesis ch. 5 and 6.3, R. Budhiraja 2019; issue 17 item 6;
docs/admm.md).

Both levels are built from one `ContactSequence` on one time grid `sequence.knots(dt)`:

- the centroidal level (`CentroidalLevel`): `ActionModelCentroidal` nodes, x = (c, ċ, L), u = the
  world-frame wrenches of the phase's contacts, each node with its own cost sum: the plan's costs of
  `locomo.centroidal` (CoM velocity and angular momentum, force regularization, friction / wrench cones,
  optionally the learned kinematic feasibility) and tracking terms of Φ = (c, m ċ, L, λ) whose references
  and weights are set node by node (ADMM's dual terms);
- the whole-body level (`WholeBodyLevel`): a biped (talos_legs) with `locomo.gaits.BipedGait` nodes or a
  quadruped (ANYmal) with `QuadrupedGait` ones, one per centroidal node: contact dynamics on the phase's
  feet (6D soles or 3D points, world-aligned), the swing feet along an
  arc to the next phase's placements, a touchdown impulse node where feet land; costs: CoM
  (`ResidualCoMPosition`), centroidal momentum A_g(q) q̇ (`ResidualCentroidalMomentum`) and contact
  wrenches (`ResidualContactForce`) tracking, posture 1e-6 and base orientation 20 (thesis 5.4.4),
  wrench (or friction) cones, swing feet and a small control regularization.

Φ_l of the whole body is read at the input state of the running node of each centroidal knot (after a
touchdown's impulse) and at the terminal state; its forces are those of that running node.

`CentroidalLevel.set_defects(Φ_l)` gives the centroidal model the whole body's discretization (its
O(dt²) departures from Newton–Euler per knot, as offsets of the plan's Φ); `WholeBodyLevel.constrain()`
the gait builders' hard constraints (SolverCSQP), `set_limit_costs` barriers on the same limits.

`track(sequence, ...)` is the one-way pipeline: a centroidal plan, then the whole body tracking it.
"""
from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import numpy as np

import locomo
from locomo import _core, centroidal, feasibility, gaits, robots
from locomo.contacts import Contact, ContactSequence, Phase

RIGHT, LEFT = "right_sole_link", "left_sole_link"
SOLE_HALF_SIZE = (0.1, 0.05)
GRAVITY = centroidal.GRAVITY


# ---------------------------------------------------------------------------------------------- sequences
def _feet_xy():
    """The feet of Talos' half-sitting posture on the ground (z = 0)."""
    offsets = centroidal.feet_offsets("talos")
    return {f: offsets[f] * [1.0, 1.0, 0.0] for f in (RIGHT, LEFT)}


def _foot(frame, position, mu):
    return Contact(frame, (np.eye(3), np.asarray(position, dtype=float)), "6d", mu, SOLE_HALF_SIZE)


def jump_sequence(length=0.3, ground=0.6, flight=0.3, landed=0.6, mu=0.7):
    """Both feet push off, fly `flight` s, land `length` m forward (`scenarios.centroidal.
    jump_forward_sequence` with shorter ground phases)."""
    feet = _feet_xy()
    both = lambda dx: [_foot(f, feet[f] + [dx, 0.0, 0.0], mu) for f in (RIGHT, LEFT)]  # noqa: E731
    return ContactSequence([Phase(ground, both(0.0)), Phase(flight, []), Phase(landed, both(length))])


def walk_sequence(stride=0.4, steps=3, start=0.3, single=0.45, double=0.15, end=0.45, mu=0.7):
    """`steps` steps, the right foot first, each landing `stride` m ahead of the other foot, the last one
    closing beside it (stride 0.4, 3 steps: right +0.4, left +0.8, right +0.4, both feet end 0.8 m on)."""
    feet = _feet_xy()
    both = lambda: [_foot(f, feet[f], mu) for f in (RIGHT, LEFT)]  # noqa: E731
    phases = [Phase(start, both())]
    moving, standing = RIGHT, LEFT
    for k in range(steps):
        phases.append(Phase(single, [_foot(standing, feet[standing], mu)]))
        target = feet[standing][0] + (0.0 if k == steps - 1 else stride)
        feet[moving] = np.array([target, feet[moving][1], 0.0])
        phases.append(Phase(end if k == steps - 1 else double, both()))
        moving, standing = standing, moving
    return ContactSequence(phases)


@functools.lru_cache(maxsize=1)
def _anymal_feet():
    b = gaits.QuadrupedGait(robots.load("anymal"))
    return {f: np.array(p) for f, p in b.foot_positions(b.x_default).items()}


def anymal_jump_sequence(length=0.2, ground=0.4, flight=0.2, landed=0.4, mu=0.7):
    """ANYmal's four feet (point contacts) push off, fly `flight` s, land `length` m forward."""
    feet = _anymal_feet()
    four = lambda dx: [Contact(f, (np.eye(3), p + [dx, 0.0, 0.0]), "3d", mu) for f, p in feet.items()]  # noqa: E731
    return ContactSequence([Phase(ground, four(0.0)), Phase(flight, []), Phase(landed, four(length))])


def _stairs_sequence(**options):
    from locomo.scenarios.centroidal import stairs_sequence
    return stairs_sequence(**options)


# name → (sequence builder, robot, dt, swing height, description)
SCENARIOS = {
    "talos_stairs": (_stairs_sequence, "talos_legs", 0.05, 0.05,
                     "talos_legs climbs six 10-cm stairs on 30-cm treads (μ 0.3, 25 s; `locomo solve` scenario)"),
    "talos_jump_forward": (jump_sequence, "talos_legs", 0.03, 0.05,
                           "talos_legs jumps 30 cm forward (0.6 s ground, 0.3 s flight, 0.6 s landed)"),
    # at 0.03 s the whole body's discrete momentum A_g(q') v' drifts from the forces' impulse by up to
    # 4 kg m/s per knot at lift-off and touchdown, which no centroidal plan can follow (docs/admm.md)
    "talos_legs_walk_40cm": (walk_sequence, "talos_legs", 0.01, 0.08,
                             "talos_legs walks 3 steps with a 40-cm stride"),
    "anymal_jump": (anymal_jump_sequence, "anymal", 0.02, 0.05,
                    "ANYmal jumps 20 cm forward (0.4 s ground, 0.2 s flight, 0.4 s landed)"),
}


def scenario(name, **sequence_options):
    """(sequence, robot, dt, swing height) of a named scenario; ValueError naming the known ones."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r} (known: {', '.join(SCENARIOS)})")
    build, robot, dt, height, _ = SCENARIOS[name]
    return build(**sequence_options), robot, dt, height


# ---------------------------------------------------------------------------------------------- weights
@dataclass(frozen=True)
class Penalties:
    """ADMM's penalties ρ (thesis 5.5.2), the tracking weights of Φ = (c, m ċ, L, λ) on both levels."""

    com: float = 1.0
    momentum: float = 1e-2
    force: float = 1e-4
    # both levels' tracking weights are scale · ρ: with ρ_c = 1 alone, the whole body's own costs (swing
    # feet 1e4, base orientation 20) outweigh a 1-cm CoM error and FDDP leaves it
    scale: float = 1e3

    def check(self):
        for k in ("com", "momentum", "force", "scale"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"penalty {k} must be > 0 and finite, got {v!r}")
        return self

    def as_array(self):
        """The tracking weights scale · (ρ_c, ρ_m, ρ_λ)."""
        return self.scale * np.array([self.com, self.momentum, self.force])


@dataclass(frozen=True)
class WholeBodyWeights:
    """The whole body's own costs (running terms are integrated: dt · w · a)."""

    posture: float = 1e-6            # ½ w ‖q ⊖ q_ref (joints), v‖²
    base_orientation: float = 20.0   # ½ w ‖base rotation − reference‖²
    control: float = 1e-3            # ½ w ‖τ‖²
    wrench_cone: float = 1e1         # quadratic barrier on the linearized wrench cone
    swing_foot: float = 1e4          # ½ w ‖foot placement − arc‖² of the swing feet
    touchdown_foot: float = 1e8      # at the impulse node, the landing feet on their placements
    # quadratic barriers on the joint position / velocity limits and the torque limits (locomo.limits),
    # inactive unless set_limit_costs(True) (admm.solve(constrained=True): the hard constraints' solve
    # then starts near them; the jump at 1e3 still left the joint limits by up to 12 rad/s: CSQP ended
    # 40 mm from the plan, at 1e5 13.6 mm, docs/admm.md)
    limits: float = 1e5


@dataclass(frozen=True)
class CentroidalCosts:
    """The centroidal plan's own costs (thesis 5.4.2: CoM velocity 10, force 1e-4 / torque 1e-2)."""

    com_velocity: float = 10.0
    angular_momentum: float = 1.0
    force: float = 1e-4
    torque: float = 1e-2
    friction: float = 1e2
    feasibility: float = 1.0
    rest: float = 1e4
    final_com: float = 1e4


# ---------------------------------------------------------------------------------------------- Φ
@dataclass
class Phi:
    """The consensus variables on the knots 0..T: com (T+1, 3), momentum (T+1, 6) = (m ċ, L), forces
    (T, nu_t) per running node (world-frame wrenches of the phase's contacts, in the phase's order)."""

    com: np.ndarray
    momentum: np.ndarray
    forces: list

    def copy(self):
        return Phi(self.com.copy(), self.momentum.copy(), [f.copy() for f in self.forces])

    def __add__(self, o):
        return Phi(self.com + o.com, self.momentum + o.momentum, [a + b for a, b in zip(self.forces, o.forces)])

    def __sub__(self, o):
        return Phi(self.com - o.com, self.momentum - o.momentum, [a - b for a, b in zip(self.forces, o.forces)])

    def scaled(self, s):
        """Component-wise scale: s = (com, momentum, force) factors."""
        s = np.broadcast_to(np.asarray(s, dtype=float), (3,))
        return Phi(self.com * s[0], self.momentum * s[1], [f * s[2] for f in self.forces])

    def norms(self):
        """(‖com‖, ‖momentum‖, ‖forces‖) over all knots (Frobenius)."""
        return np.array([np.linalg.norm(self.com), np.linalg.norm(self.momentum),
                         np.sqrt(sum(float(f @ f) for f in self.forces))])

    def max_node_errors(self):
        """per knot: max ‖Δc‖ (m), max ‖Δh‖, max ‖Δλ‖ (of the running nodes)."""
        return (float(np.max(np.linalg.norm(self.com, axis=1))),
                float(np.max(np.linalg.norm(self.momentum, axis=1))),
                max((float(np.linalg.norm(f)) for f in self.forces), default=0.0))


def mismatch(phi_c: Phi, phi_l: Phi) -> dict:
    """The tracking errors between the levels: the CoM (m, max over knots), the momentum (max over knots
    of ‖Δh‖ over the peak ‖h‖ of the centroidal plan) and the forces (max ‖Δλ‖ over m g)."""
    d = phi_c - phi_l
    com, mom, force = d.max_node_errors()
    peak = float(np.max(np.linalg.norm(phi_c.momentum, axis=1)))
    return {"com": com, "momentum": mom / peak if peak > 0 else mom, "momentum_abs": mom, "force": force,
            "com_per_knot": np.linalg.norm(d.com, axis=1),
            "momentum_per_knot": np.linalg.norm(d.momentum, axis=1) / (peak if peak > 0 else 1.0),
            "momentum_peak": peak}


# ---------------------------------------------------------------------------------------------- centroidal
def _feasibility_gmm(robot_name, frame, com_shift):
    """The Talos feasibility model of `frame`, translated by com_shift (talos_legs: its CoM is lower than
    Talos', on the same legs)."""
    model = feasibility.load("talos" if robot_name.startswith("talos") else robot_name, frame)
    means = np.asarray(model.means, dtype=float) + np.asarray(com_shift)
    return _core.ActivationGMMNegLogDensity(model.weights, means, list(model.covariances))


class _Level:
    """What both levels share: a solver warm-started from its own last solution."""

    def solve(self, max_iter=100):
        """The level's solver from its previous solution (the first time: its own warm_start())."""
        xs, us = (self.warm_start() if self.xs is None else (self.xs, self.us))
        t0 = time.perf_counter()
        converged = self.solver.solve(xs, us, max_iter)
        wall = time.perf_counter() - t0
        self.xs = [np.array(x) for x in self.solver.xs]
        self.us = [np.array(u) for u in self.solver.us]
        return {"time": wall, "iterations": int(self.solver.iter), "cost": float(self.solver.cost),
                "converged": bool(converged)}


class CentroidalLevel(_Level):
    """The centroidal problem of a sequence with per-node cost sums and Φ-tracking terms
    (`track_com`, `track_momentum` on every node, `track_force` on running nodes with contacts)."""

    def __init__(self, sequence, robot_name, mass, x0, final_com, dt, costs=CentroidalCosts(),
                 with_feasibility=True, com_height=None):
        self.sequence, self.mass, self.dt, self.robot = sequence, float(mass), float(dt), robot_name
        knots = sequence.knots(dt)
        self.phase_of_node = np.asarray(knots.phase, dtype=int)
        self.T = len(self.phase_of_node)
        self.costs_weights = costs
        state = _core.StateVector(9, 6)
        self.state = state
        gmms = {}
        if with_feasibility:
            shift = [0.0, 0.0, 0.0]
            if com_height is not None and robot_name == "talos_legs":
                shift = [0.0, 0.0, com_height - centroidal.com_height("talos")]
            gmms = {f: _feasibility_gmm(robot_name, f, shift) for f in sequence.frames}
        self.with_feasibility = with_feasibility
        w = centroidal.CentroidalWeights(costs.com_velocity, costs.angular_momentum, costs.force, costs.torque,
                                         costs.friction, costs.feasibility, costs.rest, costs.final_com)
        m2 = self.mass ** 2
        running, self.contact_sets, self.cost_sums, self.mu = [], [], [], []
        sets = {}
        for t, i in enumerate(self.phase_of_node):
            ph = sequence[int(i)]
            if i not in sets:
                sets[i] = centroidal._contact_set(ph)
            cs = sets[i]
            mu = [c.mu for c in ph.contacts]
            c = centroidal._node_costs(state, cs, ph, mu, w, gmms, False, None)
            self._add_tracking(c, cs.nu, m2)
            running.append(_core.ActionModelCentroidal(state, cs, self.mass, self.dt, c, GRAVITY))
            self.contact_sets.append(cs)
            self.cost_sums.append(c)
            self.mu.append(mu)
        last = len(sequence) - 1
        cs = sets[last] if last in sets else centroidal._contact_set(sequence[last])
        c = centroidal._node_costs(state, cs, sequence[last], [c_.mu for c_ in sequence[last].contacts], w, gmms,
                                   True, np.asarray(final_com, dtype=float))
        self._add_tracking(c, cs.nu, m2, terminal=True)
        self.cost_sums.append(c)
        self.contact_sets.append(cs)
        terminal = _core.ActionModelCentroidal(state, cs, self.mass, self.dt, c, GRAVITY)
        self.problem = _core.ShootingProblem(np.asarray(x0, dtype=float), running, terminal)
        self.x_final = np.r_[final_com, np.zeros(6)]
        self.solver = _core.SolverFDDP(self.problem)
        self.xs = self.us = None
        self.set_defects(None)   # the whole body's discretization defects: none until ADMM sets them

    def _add_tracking(self, costs, nu, m2, terminal=False):
        costs.add("track_com", _core.ResidualState(self.state, np.zeros(9), nu), 0.0,
                  _core.ActivationWeightedQuadratic(np.r_[np.ones(3), np.zeros(6)]), False)
        costs.add("track_momentum", _core.ResidualState(self.state, np.zeros(9), nu), 0.0,
                  _core.ActivationWeightedQuadratic(np.r_[np.zeros(3), np.full(3, m2), np.ones(3)]), False)
        if not terminal and nu:
            costs.add("track_force", _core.ResidualControl(self.state, np.zeros(nu)), 0.0, None, False)

    # the plan's own costs that ADMM's later iterations replace by the dual terms
    OWN = ("momentum", "feasibility_", "rest", "final_com")

    def set_own_costs(self, active: bool):
        for c in self.cost_sums:
            for name in c.names:
                if name.startswith(self.OWN):
                    c.set_active(name, active)

    def defects(self, phi: Phi):
        """How far Φ (a whole-body motion) is from this model's discrete dynamics, per running knot t:
        e_t = c(t+1) − c(t) − dt ċ(t+1) (m) and δ_t = h(t+1) − h(t) − dt (Σ wrenches about the CoM + m g)
        (kg m/s, kg m²/s) with the wrenches of Φ at this level's contact positions, the moment arms from
        the CoM of this model's state, c(t) − E_t. Returns (e, δ, E, D), the offsets of set_defects."""
        dt, m, T = self.dt, self.mass, self.T
        c, h = phi.com, phi.momentum
        e = c[1:] - c[:-1] - dt * h[1:, :3] / m
        delta, D, E = np.zeros((T, 6)), np.zeros((T + 1, 6)), np.zeros((T + 1, 3))
        for t in range(T):
            cs, f = self.contact_sets[t], phi.forces[t]
            force, torque = self.mass * np.asarray(GRAVITY, dtype=float), np.zeros(3)
            for contact in cs.contacts:
                o = cs.offset(contact.frame)
                force = force + f[o:o + 3]
                torque += np.cross(np.asarray(contact.position) - (c[t] - E[t]), f[o:o + 3])
                if contact.dim == 6:
                    torque += f[o + 3:o + 6]
            delta[t] = h[t + 1] - h[t] - dt * np.r_[force, torque]
            D[t + 1] = D[t] + delta[t]
            E[t + 1] = E[t] + e[t] + dt * D[t + 1, :3] / m
        return e, delta, E, D

    def set_defects(self, phi: Phi):
        """The whole body's discretization in this model: its Φ is from now on the state plus offsets
        (E_t, D_t) that make it follow c' = c + dt ċ' + e_t, h' = h + dt (Σλ + m g) + δ_t with the defects
        (e, δ) of `phi` (the last whole-body motion; `defects`). A whole body integrated by symplectic
        Euler satisfies Newton–Euler (Orin, Goswami & Lee 2013) only up to these O(dt²) terms per knot
        (A_g(q') v' vs A_g(q) v + dt (Σλ + m g), docs/admm.md): without them no centroidal plan equals
        any whole-body motion and ADMM's consensus set is empty. With the state (c, m ċ, L) and
        D_0 = E_0 = 0: D_{t+1} = D_t + δ_t (on m ċ and L), E_{t+1} = E_t + e_t + dt D_{t+1, lin} / m (on c).
        `phi=None`: no offsets (the plain centroidal model)."""
        if phi is None:
            self.offset = Phi(np.zeros((self.T + 1, 3)), np.zeros((self.T + 1, 6)), [])
            return
        _, _, E, D = self.defects(phi)
        self.offset = Phi(E, D, [])

    def set_targets(self, target: Phi, rho):
        """Tracking terms on: references = target (Φ, less the offsets of set_defects), weights ρ = (com,
        momentum, force)."""
        rho = np.asarray(rho, dtype=float)
        com, momentum = target.com - self.offset.com, target.momentum - self.offset.momentum
        for t, c in enumerate(self.cost_sums):
            c.set_active("track_com", True)
            c.set_weight("track_com", rho[0])
            c["track_com"].residual.reference = np.r_[com[t], np.zeros(6)]
            c.set_active("track_momentum", True)
            c.set_weight("track_momentum", rho[1])
            c["track_momentum"].residual.reference = np.r_[np.zeros(3), momentum[t][:3] / self.mass,
                                                           momentum[t][3:]]
            if "track_force" in c:
                c.set_active("track_force", True)
                c.set_weight("track_force", rho[2])
                c["track_force"].residual.reference = np.asarray(target.forces[t], dtype=float)

    def warm_start(self):
        T = self.T
        s = np.linspace(0.0, 1.0, T + 1)[:, None]
        xs = (1 - s) * self.problem.x0 + s * self.x_final
        xs[:, 3:] = 0.0
        us = []
        for t in range(T):
            cs = self.contact_sets[t]
            u = np.zeros(cs.nu)
            for c in cs.contacts:
                o = cs.offset(c.frame)
                u[o:o + 3] = -self.mass * GRAVITY / len(cs.contacts)
            us.append(u)
        return list(xs), us

    def phi(self) -> Phi:
        """Φ_c: (c, m ċ, L) of the states plus the offsets of set_defects, the controls' wrenches."""
        xs = np.array(self.xs)
        return Phi(xs[:, :3] + self.offset.com, np.c_[self.mass * xs[:, 3:6], xs[:, 6:]] + self.offset.momentum,
                   [u.copy() for u in self.us])


# ---------------------------------------------------------------------------------------------- whole body
def _swing_arc(start, end, s, height):
    """Foot position at s ∈ [0, 1] from start to end, with zero velocity at both ends (a foot that lands
    at rest needs no impulse, which the centroidal model does not have; b = smoothstep 3s² − 2s³).
    On level ground: b(s) along the step, up by 16 height s² (1 − s)² (height at s = ½). Up or down a
    stair: up to `height` above the higher end for s ≤ ½ and down after, while it moves along the step
    for s ∈ [0.2, 0.8] only, so that the sole clears the stair's edge."""
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    b = lambda x: 3 * x ** 2 - 2 * x ** 3  # noqa: E731
    if abs(end[2] - start[2]) <= 1e-6:
        p = (1 - b(s)) * start + b(s) * end
        p[2] += 16 * height * s ** 2 * (1 - s) ** 2
        return p
    a = b(min(max((s - 0.2) / 0.6, 0.0), 1.0))
    p = (1 - a) * start + a * end
    top = max(start[2], end[2]) + height
    p[2] = start[2] + (top - start[2]) * b(2 * s) if s <= 0.5 else top + (end[2] - top) * b(2 * s - 1)
    return p


class WholeBodyLevel(_Level):
    """The whole-body problem of a sequence on its knots, tracking Φ node by node (see module doc)."""

    def __init__(self, sequence, robot_name="talos_legs", dt=0.03, weights=WholeBodyWeights(), swing_height=0.05,
                 mu=0.7, impulses=True):
        self.sequence, self.dt, self.weights = sequence, float(dt), weights
        self.impulses = bool(impulses)
        self.robot = robots.load(robot_name)
        self.robot_name = robot_name
        if robots.info(robot_name).kind == "biped":
            b = gaits.BipedGait(self.robot, mu=mu, foot_size=tuple(2 * np.asarray(SOLE_HALF_SIZE)))
            self.dim = 6   # world-aligned force and torque per sole
        else:
            b = gaits.QuadrupedGait(self.robot, mu=mu)
            self.dim = 3   # world-aligned force per point foot
        self.builder = b
        self.state, self.nu = b.state, b.nu
        self.mass = float(self.robot.mass)
        knots = sequence.knots(dt)
        phases = np.asarray(knots.phase, dtype=int)
        self.T = len(phases)
        x0 = b.x_default.copy()
        feet0 = b.foot_positions(x0)
        # place the robot on the first phase's feet (their center; the sequences put them at half-sitting)
        self.x0 = x0
        self.com0 = b.com(x0)
        # foot placements: where each foot is in each phase (the last one it touched, or its next one)
        placement = {f: [None] * len(sequence) for f in b.feet}
        for f in b.feet:
            last = None
            for i, ph in enumerate(sequence):
                if f in ph.frames:
                    last = ph.contact(f).position
                placement[f][i] = last
            nxt = None
            for i in range(len(sequence) - 1, -1, -1):
                if f in sequence[i].frames:
                    nxt = sequence[i].contact(f).position
            first_pos = nxt if nxt is not None else feet0[f]
            placement[f] = [p if p is not None else first_pos for p in placement[f]]
        nodes, self.node_of_knot, self.touchdowns, self.touchdown_targets = [], [], [], []
        self.node_feet = []  # per running node: ("impulse", landing feet) or ("contact", support feet)
        self.tracking = []   # per running knot t: the node's CostSum
        for t, i in enumerate(phases):
            ph = sequence[int(i)]
            support = [f for f in b.feet if f in ph.frames]
            if t > 0 and phases[t - 1] != i:
                landing = [f for f in support if f not in sequence[int(phases[t - 1])].frames]
                if landing and self.impulses:
                    targets = [gaits.FootTarget(f, ph.contact(f).position) for f in landing]
                    self.touchdowns.append(len(nodes))
                    self.touchdown_targets.append([(f, ph.contact(f).position) for f in landing])
                    nodes.append(self._touchdown(landing, targets))
                    self.node_feet.append(("impulse", landing))
            swing = []
            for f in b.feet:
                if f in support:
                    continue
                # from the last placement to the next one (the next phase that has the foot)
                start = placement[f][int(i)]
                end = next((sequence[j].contact(f).position for j in range(int(i) + 1, len(sequence))
                            if f in sequence[j].frames), start)
                j0 = int(np.searchsorted(phases, i))
                j1 = next((int(np.searchsorted(phases, j)) for j in range(int(i) + 1, len(sequence))
                           if f in sequence[j].frames), self.T)
                s = (t + 1 - j0) / max(j1 - j0, 1)
                swing.append(gaits.FootTarget(f, _swing_arc(start, end, min(s, 1.0), swing_height)))
            self.node_of_knot.append(len(nodes))
            model, costs = self._support(support, swing)
            nodes.append(model)
            self.node_feet.append(("contact", support))
            self.tracking.append(costs)
        self.node_of_knot.append(len(nodes))
        last = sequence[len(sequence) - 1]
        model, costs = self._support([f for f in b.feet if f in last.frames], [], terminal=True)
        self.tracking.append(costs)
        self.problem = locomo.ShootingProblem(self.x0, nodes, model)
        self.support = [[f for f in b.feet if f in sequence[int(i)].frames] for i in phases]
        self.phases = phases
        self.solver = locomo.SolverFDDP(self.problem)
        self.constrained = False
        self.xs = self.us = None
        self._com = locomo.ResidualEvaluator(locomo.ResidualCoMPosition(self.state, np.zeros(3), 0))
        self._h = locomo.ResidualEvaluator(locomo.ResidualCentroidalMomentum(self.state, np.zeros(6), 0))

    def _posture_costs(self, costs, nu):
        nv = self.robot.nv
        w = self.weights
        posture = np.r_[np.zeros(6), np.ones(nv - 6), np.ones(nv)]
        costs.add("posture", locomo.ResidualState(self.state, self.builder.x_default, nu), w.posture,
                  locomo.ActivationWeightedQuadratic(posture))
        base = np.r_[np.zeros(3), np.ones(3), np.zeros(nv - 6), np.zeros(nv)]
        costs.add("baseOrientation", locomo.ResidualState(self.state, self.builder.x_default, nu), w.base_orientation,
                  locomo.ActivationWeightedQuadratic(base))

    def _support(self, support, swing, terminal=False):
        b, nu, w = self.builder, self.nu, self.weights
        contacts = locomo.ContactSet(self.state, nu)
        for foot in support:
            contacts.add(f"{foot}_contact", b.contact(foot))
        costs = locomo.CostSum(self.state, nu)
        costs.add("track_com", locomo.ResidualCoMPosition(self.state, np.zeros(3), nu), 0.0)
        costs.add("track_momentum", locomo.ResidualCentroidalMomentum(self.state, np.zeros(6), nu), 0.0)
        if not terminal:
            for foot in support:
                costs.add(f"track_force_{foot}", locomo.ResidualContactForce(self.state, f"{foot}_contact",
                                                                             np.zeros(self.dim), nu), 0.0)
                if self.dim == 6:
                    cone = locomo.WrenchCone(b.surface_rotation, b.mu, b.foot_half_size)
                    costs.add(f"{foot}_wrenchCone",
                              locomo.ResidualContactWrenchCone(self.state, f"{foot}_contact", cone, nu),
                              w.wrench_cone, locomo.ActivationQuadraticBarrier(cone.lb, cone.ub))
                else:
                    cone = locomo.FrictionCone(b.surface_rotation, b.mu, 4, False)
                    costs.add(f"{foot}_frictionCone",
                              locomo.ResidualContactFrictionCone(self.state, f"{foot}_contact", cone, nu),
                              w.wrench_cone, locomo.ActivationQuadraticBarrier(cone.lb, cone.ub))
            costs.add("ctrlReg", locomo.ResidualControl(self.state, np.zeros(nu)), w.control)
        for target in swing:
            costs.add(f"{target.foot}_footTrack", b.foot_residual(target, nu), w.swing_foot)
        self._posture_costs(costs, nu)
        residual, activation = locomo.limits.state_limits(self.state, nu)
        costs.add("stateLimits", residual, w.limits, activation, False)
        if not terminal:
            residual, activation = locomo.limits.torque_limits(b.actuation)
            costs.add("torqueLimits", residual, w.limits, activation, False)
        dam = locomo.DifferentialActionModelContactFwdDynamics(self.state, b.actuation, contacts, costs, 0.0)
        return locomo.IntegratedActionModelEuler(dam, self.dt), costs

    def _touchdown(self, landing, targets):
        b = self.builder
        impulses = locomo.ImpulseSet(self.state)
        for foot in landing:
            impulses.add(f"{foot}_impulse", b.impulse(foot))
        costs = locomo.CostSum(self.state, 0)
        for target in targets:
            costs.add(f"{target.foot}_footTrack", b.foot_residual(target, 0), self.weights.touchdown_foot)
        self._posture_costs(costs, 0)
        return locomo.ActionModelImpulseFwdDynamics(self.state, impulses, costs, 0.0, 1e-12)

    def set_targets(self, target: Phi, rho, contact_sets):
        """References of the tracking terms: CoM and momentum at every knot, the contact wrenches of the
        running knots (read from target.forces with the centroidal contact sets' offsets)."""
        rho = np.asarray(rho, dtype=float)
        for t, c in enumerate(self.tracking):
            c.set_weight("track_com", rho[0])
            c["track_com"].residual.reference = np.asarray(target.com[t], dtype=float)
            c.set_weight("track_momentum", rho[1])
            c["track_momentum"].residual.reference = np.asarray(target.momentum[t], dtype=float)
            if t < self.T:
                cs = contact_sets[t]
                for foot in self.support[t]:
                    o = cs.offset(foot)
                    c.set_weight(f"track_force_{foot}", rho[2])
                    c[f"track_force_{foot}"].residual.reference = np.asarray(target.forces[t][o:o + self.dim],
                                                                                 dtype=float)

    def set_limit_costs(self, active: bool):
        """The barriers on the joint and torque limits (WholeBodyWeights.limits) on or off."""
        for costs in self.tracking:
            for name in ("stateLimits", "torqueLimits"):
                if name in costs:
                    costs.set_active(name, bool(active))

    # SolverCSQP's settings (those of the constrained box jumps, scenarios.maneuvers): its KKT residual's
    # last decade below 1e-5 is at its noise floor (docs/performance.md)
    CSQP_SETTINGS = dict(termination_tolerance=1e-5, infeasibility_window=20)

    def constrain(self):
        """The gait builders' hard constraints (`gaits.GaitBuilder` with constrained=True) on every node,
        solved from now on by SolverCSQP warm-started from the last (FDDP) solution: the torque limits
        (control bounds), the exact friction cone ‖f_t‖ ≤ μ f_n of every support force and touchdown
        impulse, the CoP inside the sole (6D contacts) and the joint position and velocity limits (the
        terminal node: those alone, as `gaits.GaitBuilder.problem`). The costs stay."""
        if self.constrained:
            return
        b = self.builder
        for model, (kind, feet) in zip(self.problem.running_models, self.node_feet):
            if kind == "contact":
                b._constrain_support(model, feet)
                continue
            stack = locomo.ConstraintStack(self.state, 0)
            for foot in feet:   # the friction cone on the impulses (no CoP: its name is not a contact's)
                b.support_constraints(stack, foot, f"{foot}_impulse", 0)
            model.constraints = stack
        terminal = self.problem.terminal_model
        stack = locomo.ConstraintStack(self.state, terminal.nu)
        stack.add("stateLimits", locomo.ResidualState(self.state, self.state.zero(), terminal.nu),
                  locomo.BoxSet(b.state_lb, b.state_ub))
        terminal.constraints = stack
        self.solver = locomo.SolverCSQP(self.problem)
        for key, value in self.CSQP_SETTINGS.items():
            setattr(self.solver, key, value)
        self.constrained = True

    def limits(self) -> dict:
        """The current solution against the robot's limits and its dynamics (what `locomo solve
        --constrained` reports: `scenarios.legged.limit_ratios`) and the solver's gaps."""
        from locomo.scenarios.legged import limit_ratios

        out = limit_ratios(self.solver, self.builder)
        out["gaps"] = float(self.solver.gap_norm)
        if self.constrained:
            out.update(status=str(self.solver.status), kkt=float(self.solver.kkt),
                       constraint_violation=float(self.solver.constraint_violation))
        return out

    def warm_start(self):
        xs = [self.x0] * (self.problem.T + 1)
        return xs, self.problem.quasi_static(xs[:-1])

    def phi(self, contact_sets) -> Phi:
        """Φ_l of the current solution in the centroidal layout (forces stacked as contact_sets order)."""
        idx = self.node_of_knot
        com = np.array([self._com.calc(self.xs[j]).r.copy() for j in idx])
        h = np.array([self._h.calc(self.xs[j]).r.copy() for j in idx])
        forces = []
        datas = self.problem.running_datas
        models = self.problem.running_models
        for t in range(self.T):
            cs = contact_sets[t]
            j = idx[t]
            u = np.zeros(cs.nu)
            if cs.nu:
                names = list(models[j].differential.contacts.active_names)
                stacked = np.asarray(datas[j].differential.forces, dtype=float)
                for k, name in enumerate(names):
                    foot = name[:-len("_contact")]
                    o = cs.offset(foot)
                    u[o:o + self.dim] = stacked[self.dim * k:self.dim * (k + 1)]
            forces.append(u)
        return Phi(com, h, forces)


# ---------------------------------------------------------------------------------------------- both
@dataclass
class Levels:
    centroidal: CentroidalLevel
    whole_body: WholeBodyLevel
    name: str = ""


def build_levels(sequence, robot_name="talos_legs", dt=0.03, with_feasibility=True, swing_height=0.05,
                 centroidal_costs=CentroidalCosts(), whole_body_weights=WholeBodyWeights(), name="",
                 impulses=True):
    """Both levels of `sequence` on its knots at dt; the centroidal x0 = the whole body's CoM at rest.
    impulses=False: no touchdown impulse node (the landing foot's contact forces stop it, which the
    centroidal model sees; an impulse changes the momentum without any force it has)."""
    if not isinstance(sequence, ContactSequence):
        raise TypeError(f"sequence must be a locomo.contacts.ContactSequence, got {type(sequence).__name__}")
    if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0 and finite, got {dt!r}")
    robots.info(robot_name)  # ValueError naming the known robots
    others = [f for f in sequence.frames if f not in robots.feet(robot_name)]
    if others:
        raise ValueError(f"the whole-body level has contacts on {robot_name}'s feet "
                         f"({', '.join(robots.feet(robot_name))}) only, not on {', '.join(others)}")
    mu = min(c.mu for phase in sequence for c in phase.contacts)  # the whole body's cones: the sequence's μ
    wb = WholeBodyLevel(sequence, robot_name, dt, whole_body_weights, swing_height, mu, impulses)
    last = sequence[len(sequence) - 1]
    feet = [c.position for c in last.contacts]
    height = wb.com0[2] - np.mean([c.position[2] for c in sequence[0].contacts])
    final_com = np.mean(feet, axis=0) + [0.0, 0.0, height]
    final_com[:2] += wb.com0[:2] - np.mean([c.position[:2] for c in sequence[0].contacts], axis=0)
    ce = CentroidalLevel(sequence, robot_name, wb.mass, np.r_[wb.com0, np.zeros(6)], final_com, dt,
                         centroidal_costs, with_feasibility, com_height=height)
    return Levels(ce, wb, name)


def track(levels: Levels, rho=Penalties(), centroidal_iter=200, whole_body_iter=200):
    """The one-way pipeline: solve the centroidal plan, then the whole body tracking its Φ (no duals).
    Returns (Φ_c, Φ_l, mismatch, timings)."""
    rho = rho.check().as_array() if isinstance(rho, Penalties) else np.asarray(rho, dtype=float)
    ce, wb = levels.centroidal, levels.whole_body
    ce.set_own_costs(True)
    tc = ce.solve(centroidal_iter)
    phi_c = ce.phi()
    wb.set_targets(phi_c, rho, ce.contact_sets)
    tw = wb.solve(whole_body_iter)
    phi_l = wb.phi(ce.contact_sets)
    return phi_c, phi_l, mismatch(phi_c, phi_l), {"centroidal": tc, "whole_body": tw}


def result_arrays(levels: Levels, terrain_boxes=None) -> dict:
    """Both solutions in the viewer's two-level schema (docs/viewer.md, kind `admm`): the whole body
    unprefixed (`locomo.scenarios.legged.result_extras`), the centroidal plan with the prefix
    `centroidal_`."""
    from locomo.scenarios.legged import result_extras

    ce, wb = levels.centroidal, levels.whole_body
    arrays = {"xs": np.array(wb.solver.xs), "us": list(wb.solver.us)}
    arrays.update(result_extras(wb.solver, wb.builder, wb.touchdown_targets))
    xs = np.array(ce.solver.xs)
    frames = list(ce.sequence.frames)
    T, nf = ce.T, len(frames)
    active = np.zeros((T, nf), dtype=np.int8)
    force, position = np.full((T, nf, 3), np.nan), np.full((T, nf, 3), np.nan)
    for t, u in enumerate(ce.solver.us):
        cs = ce.contact_sets[t]
        for c in cs.contacts:
            i, o = frames.index(c.frame), cs.offset(c.frame)
            active[t, i], force[t, i], position[t, i] = 1, np.asarray(u)[o:o + 3], c.position
    arrays.update({"kind": np.array("admm"), "centroidal_xs": xs, "centroidal_dt": np.array(ce.dt),
                   "centroidal_com": xs[:, :3], "centroidal_linear_momentum": ce.mass * xs[:, 3:6],
                   "centroidal_angular_momentum": xs[:, 6:], "centroidal_contact_frame_names": np.array(frames),
                   "centroidal_contact_active": active, "centroidal_contact_force_world": force,
                   "centroidal_contact_positions": position})
    if terrain_boxes is not None:
        arrays["terrain_boxes"] = np.asarray(terrain_boxes, dtype=float).reshape(-1, 6)
    return arrays
