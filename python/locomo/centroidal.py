"""Centroidal planning from a contact sequence (issue 17; thesis ch. 2; docs/centroidal.md).

`build(sequence, robot, dt)` turns a `locomo.contacts.ContactSequence` into a `ShootingProblem` of
`ActionModelCentroidal` nodes (one model object per node): x = (c, ċ, L), u = the stacked world-frame
forces (3D contacts) and force-torques (6D contacts) of the node's phase. Costs per running node
(weighted by dt): CoM velocity and angular momentum, force regularization, the friction / wrench cones
as quadratic-barrier penalties (soft: `CentroidalPlan.max_friction_ratio` reports how well they hold)
and, optionally, the learned kinematic feasibility −log pₖ(Rₖᵀ (c − pₖ)) of every contact. Terminal:
rest (ċ = 0, L = 0), the final CoM, and the feasibility of the last phase.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from . import _core, feasibility, robots
from .contacts import ContactSequence

GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True)
class CentroidalWeights:
    """Cost weights (running terms are integrated: cost = dt · Σ w · a)."""

    com_velocity: float = 1.0        # ½ w ‖ċ‖²
    angular_momentum: float = 1.0    # ½ w ‖L‖²
    force: float = 1e-5              # ½ w ‖f‖² per contact force (N)
    torque: float = 1e-3             # ½ w ‖τ‖² per contact torque (N m)
    friction: float = 1e2            # ½ w ‖violation of the linearized cone rows‖²
    feasibility: float = 1.0         # −w log p per contact
    rest: float = 1e4                # terminal ½ w (‖ċ‖² + ‖L‖²)
    final_com: float = 1e4           # terminal ½ w ‖c − c_final‖² (0: no final CoM)


def gmm_activation(model: feasibility.FeasibilityModel) -> _core.ActivationGMMNegLogDensity:
    """The C++ activation −log p of a learned feasibility model (locomo.feasibility.load)."""
    return _core.ActivationGMMNegLogDensity(model.weights, model.means, list(model.covariances))


@lru_cache(maxsize=8)
def _posture(robot_name: str):
    """(mass, CoM height above the mean of the feet, frame → foot position relative to that mean) in the
    robot's reference configuration."""
    import os

    import pinocchio as pin

    spec = robots.info(robot_name)
    robot = robots.load(robot_name)
    root = robots.robots_dir()
    model = pin.buildModelFromUrdf(os.path.join(root, spec.urdf), pin.JointModelFreeFlyer())
    data = model.createData()
    q = robot.reference_configuration(spec.reference)
    c = pin.centerOfMass(model, data, q, False)
    pin.updateFramePlacements(model, data)
    feet = {f: data.oMf[model.getFrameId(f)].translation.copy() for f in spec.feet}
    center = np.mean(list(feet.values()), axis=0)
    return float(robot.mass), float(c[2] - center[2]), {f: p - center for f, p in feet.items()}


def robot_mass(robot_name: str) -> float:
    return _posture(robot_name)[0]


def com_height(robot_name: str) -> float:
    """Height of the CoM above the feet in the robot's reference posture (Talos: half-sitting)."""
    return _posture(robot_name)[1]


def feet_offsets(robot_name: str) -> dict:
    """frame → position of each foot relative to the feet's center in the reference posture."""
    return {f: p.copy() for f, p in _posture(robot_name)[2].items()}


def _feet_center(phase, feet):
    p = [c.position for c in phase.contacts if c.frame in feet]
    return np.mean(p, axis=0) if p else None


@dataclass
class CentroidalPlan:
    """The problem built from a sequence, with what is needed to read its solution."""

    problem: _core.ShootingProblem
    sequence: ContactSequence
    robot: str
    mass: float
    dt: float
    phase_of_node: np.ndarray                # (T,) phase index of each running node
    contact_sets: list                       # (T + 1) CentroidalContactSet per node (terminal last)
    mu: list                                 # (T) per node: μ of each contact
    x_final: np.ndarray
    with_feasibility: bool
    models: dict = field(default_factory=dict)  # frame → FeasibilityModel used

    @property
    def T(self) -> int:
        return self.problem.T

    def warm_start(self, rollout=False):
        """us: the weight shared by the active feet (vertical; hands and torques 0). xs: the CoM on the
        straight line from x0 to the final CoM, at rest, or with `rollout` the states these controls
        lead to from x0 (no gaps)."""
        T = self.T
        s = np.linspace(0.0, 1.0, T + 1)[:, None]
        xs = (1 - s) * self.problem.x0 + s * self.x_final
        xs[:, 3:] = 0.0
        us = []
        feet = robots.feet(self.robot)
        for t in range(T):
            cs = self.contact_sets[t]
            u = np.zeros(cs.nu)
            support = [c for c in cs.contacts if c.frame in feet] or list(cs.contacts)
            for c in support:
                o = cs.offset(c.frame)
                u[o:o + 3] = -self.mass * GRAVITY / len(support)
            us.append(u)
        return (self.problem.rollout(us) if rollout else list(xs)), us

    def forces(self, us):
        """frame → (T, dim) array of its force (and torque) per running node, NaN where not in contact."""
        out = {}
        for t, u in enumerate(us):
            cs = self.contact_sets[t]
            for c in cs.contacts:
                arr = out.setdefault(c.frame, np.full((self.T, c.dim), np.nan))
                if arr.shape[1] < c.dim:
                    raise ValueError(f"frame {c.frame!r} is both a 3d and a 6d contact")
                o = cs.offset(c.frame)
                arr[t, :c.dim] = u[o:o + c.dim]
        return out

    def friction_ratios(self, us):
        """(T, max contacts) ‖f_t‖ / (μ f_n) of each contact force (NaN where none, 0 for a zero force,
        inf for another force with f_n ≤ 0)."""
        ncols = max((len(cs) for cs in self.contact_sets[:-1]), default=0)
        out = np.full((self.T, ncols), np.nan)
        for t, u in enumerate(us):
            cs = self.contact_sets[t]
            for j, c in enumerate(cs.contacts):
                o = cs.offset(c.frame)
                f_local = c.rotation.T @ u[o:o + 3]
                fn, ft = f_local[2], np.linalg.norm(f_local[:2])
                out[t, j] = ft / (self.mu[t][j] * fn) if fn > 0 else (0.0 if ft == fn == 0 else np.inf)
        return out

    def max_friction_ratio(self, us) -> float:
        """The largest ‖f_t‖ / (μ f_n) over the forces with f_n > 0 (> 1: outside the cone); see
        min_normal_force for the others."""
        r = self.friction_ratios(us)
        r = r[np.isfinite(r)]
        return float(r.max()) if r.size else 0.0

    def min_normal_force(self, us) -> float:
        """The smallest normal force nᵀ f over every contact and node (< 0: the contact pulls)."""
        fn = [c.rotation[:, 2] @ u[cs.offset(c.frame):cs.offset(c.frame) + 3]
              for cs, u in zip(self.contact_sets, us) for c in cs.contacts]
        return float(min(fn)) if fn else 0.0

    def log_densities(self, xs):
        """(T + 1, max contacts) log pₖ(Rₖᵀ (c − pₖ)) of every contact with a model (NaN elsewhere)."""
        ncols = max((len(cs) for cs in self.contact_sets), default=0)
        out = np.full((self.T + 1, ncols), np.nan)
        for t, x in enumerate(xs):
            for j, c in enumerate(self.contact_sets[t].contacts):
                model = self._model(c.frame)
                out[t, j] = model.log_density(c.rotation.T @ (np.asarray(x)[:3] - c.position))
        return out

    def min_log_density(self, xs) -> float:
        d = self.log_densities(xs)
        return float(np.nanmin(d)) if np.isfinite(d).any() else float("nan")

    def dynamics_residual(self, xs, us) -> float:
        """max_t ‖x_{t+1} − f(x_t, u_t)‖∞ (evaluates the running nodes)."""
        worst = 0.0
        for t, (m, d) in enumerate(zip(self.problem.running_models, self.problem.running_datas)):
            m.calc(d, xs[t], us[t])
            worst = max(worst, float(np.max(np.abs(np.asarray(xs[t + 1]) - d.xnext))))
        return worst

    def _model(self, frame):
        if frame not in self.models:
            self.models[frame] = feasibility.load(self.robot, frame)
        return self.models[frame]


def _contact_set(phase):
    return _core.CentroidalContactSet([
        _core.CentroidalContact(c.frame, c.kind, c.rotation, c.position) for c in phase.contacts])


def _node_costs(state, cs, phase, mu, weights, gmms, terminal, final_com):
    costs = _core.CostSum(state, cs.nu)
    if terminal:
        zero = np.zeros(9)
        rest = np.r_[np.zeros(3), np.ones(6)]
        costs.add("rest", _core.ResidualState(state, zero, cs.nu), weights.rest,
                  _core.ActivationWeightedQuadratic(rest))
        if weights.final_com > 0:
            costs.add("final_com", _core.ResidualState(state, np.r_[final_com, np.zeros(6)], cs.nu),
                      weights.final_com, _core.ActivationWeightedQuadratic(np.r_[np.ones(3), np.zeros(6)]))
    else:
        w = np.r_[np.zeros(3), np.full(3, weights.com_velocity), np.full(3, weights.angular_momentum)]
        costs.add("momentum", _core.ResidualState(state, np.zeros(9), cs.nu), 1.0, _core.ActivationWeightedQuadratic(w))
        if cs.nu:
            wu = np.concatenate([np.r_[np.full(3, weights.force), np.full(c.dim - 3, weights.torque)]
                                 for c in cs.contacts])
            costs.add("forces", _core.ResidualControl(state, np.zeros(cs.nu)), 1.0,
                      _core.ActivationWeightedQuadratic(wu))
        for c, m in zip(phase.contacts, mu):
            if c.kind == "3d":
                cone = _core.FrictionCone(c.rotation, m)
            else:
                cone = _core.WrenchCone(c.rotation, m, np.asarray(c.half_size))
            costs.add(f"friction_{c.frame}",
                      _core.ResidualContactForceLinear(state, cs, c.frame, cone.A), weights.friction,
                      _core.ActivationQuadraticBarrier(cone.lb, cone.ub))
    for c in phase.contacts:
        if c.frame in gmms:
            costs.add(f"feasibility_{c.frame}", _core.ResidualCoMInContactFrame(state, cs, c.frame),
                      weights.feasibility, gmms[c.frame])
    return costs


def _phase_constraints(state, cs, phase, mu):
    """Hard contact constraints of a phase (SolverCSQP): the exact friction cone ‖f_t‖ ≤ μ f_n of every
    contact (a second-order cone, which also makes f_n ≥ 0) and, for a surface contact, its CoP in the sole."""
    stack = _core.ConstraintStack(state, cs.nu)
    for c, m in zip(phase.contacts, mu):
        stack.add(f"friction_{c.frame}", _core.ResidualContactForceLinear.friction_cone(state, cs, c.frame, m),
                  _core.SecondOrderCone(3))
        if c.kind != "3d":
            support = _core.CoPSupport(c.rotation, np.asarray(c.half_size))
            stack.add(f"cop_{c.frame}", _core.ResidualContactForceLinear(state, cs, c.frame, support.A),
                      _core.BoxSet.negative_orthant(4))
    return stack


def build(sequence: ContactSequence, robot: str = "talos", dt: float = 0.05, mu: float | None = None,
          x0=None, final_com=None, with_feasibility: bool = True,
          weights: CentroidalWeights = CentroidalWeights(), constrained: bool = False) -> CentroidalPlan:
    """The centroidal problem of `sequence` for `robot` (mass, CoM height and feasibility models from its
    name) on the grid `sequence.knots(dt)`. mu overrides every contact's μ. x0 (9) defaults to the CoM
    at the robot's reference height above the first phase's feet, at rest; final_com to the same above
    the last phase's feet. constrained: the friction cones and CoP regions as hard constraints (solve
    with SolverCSQP; the penalties stay). ValueError for unknown frames, bad sizes or non-finite values."""
    if not isinstance(sequence, ContactSequence):
        raise TypeError(f"sequence must be a locomo.contacts.ContactSequence, got {type(sequence).__name__}")
    robots.info(robot)  # ValueError naming the known robots
    sequence.check_frames(robots.load(robot))
    if mu is not None and not (np.isfinite(mu) and mu > 0):
        raise ValueError(f"mu must be > 0 and finite, got {mu}")
    knots = sequence.knots(dt)
    mass, height, _ = _posture(robot)
    feet = robots.feet(robot)
    first = _feet_center(sequence[0], feet)
    last = _feet_center(sequence[len(sequence) - 1], feet)
    if x0 is None:
        if first is None:
            raise ValueError("x0 is required when the first phase has no foot in contact")
        x0 = np.r_[first + [0.0, 0.0, height], np.zeros(6)]
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (9,) or not np.all(np.isfinite(x0)):
        raise ValueError(f"x0 must be 9 finite numbers (c, ċ, L), got shape {x0.shape}")
    if final_com is None:
        if last is None:
            raise ValueError("final_com is required when the last phase has no foot in contact")
        final_com = last + [0.0, 0.0, height]
    final_com = np.asarray(final_com, dtype=float)
    if final_com.shape != (3,) or not np.all(np.isfinite(final_com)):
        raise ValueError(f"final_com must be 3 finite numbers, got shape {final_com.shape}")

    gmms, models = {}, {}
    if with_feasibility:
        for frame in sequence.frames:
            models[frame] = feasibility.load(robot, frame)  # ValueError if no model is shipped
            gmms[frame] = gmm_activation(models[frame])

    state = _core.StateVector(9, 6)
    phase_sets, phase_mu, phase_costs, phase_constraints = {}, {}, {}, {}
    running, sets, mus = [], [], []
    for t, i in enumerate(knots.phase):
        i = int(i)
        if i not in phase_sets:
            ph = sequence[i]
            phase_sets[i] = _contact_set(ph)
            phase_mu[i] = [c.mu if mu is None else mu for c in ph.contacts]
            phase_costs[i] = _node_costs(state, phase_sets[i], ph, phase_mu[i], weights, gmms, False, None)
            if constrained and phase_sets[i].nu:
                phase_constraints[i] = _phase_constraints(state, phase_sets[i], ph, phase_mu[i])
        # one model object per node (sharing its phase's contacts and costs, which are immutable in a solve)
        running.append(_core.ActionModelCentroidal(state, phase_sets[i], mass, knots.dt, phase_costs[i], GRAVITY))
        if i in phase_constraints:
            running[-1].constraints = phase_constraints[i]
        sets.append(phase_sets[i])
        mus.append(phase_mu[i])
    last_phase = sequence[len(sequence) - 1]
    terminal_set = phase_sets[len(sequence) - 1]
    terminal_costs = _node_costs(state, terminal_set, last_phase, phase_mu[len(sequence) - 1], weights, gmms, True,
                                 final_com)
    terminal = _core.ActionModelCentroidal(state, terminal_set, mass, knots.dt, terminal_costs, GRAVITY)
    problem = _core.ShootingProblem(x0, running, terminal)
    return CentroidalPlan(problem, sequence, robot, mass, knots.dt, np.asarray(knots.phase), sets + [terminal_set],
                          mus, np.r_[final_com, np.zeros(6)], with_feasibility, models)


def solve(plan: CentroidalPlan, max_iter: int = 200, rollout: bool = False, solver=None):
    """Solves the plan with FDDP, or SolverCSQP when it has hard constraints (or `solver`), from its warm
    start (see CentroidalPlan.warm_start); returns the solver."""
    constrained = any(m.nc for m in plan.problem.running_models)
    solver = solver or (_core.SolverCSQP if constrained else _core.SolverFDDP)(plan.problem)
    xs, us = plan.warm_start(rollout)
    solver.solve(xs, us, max_iter)
    return solver
