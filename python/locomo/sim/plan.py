"""A plan to execute: a solved legged scenario (states, controls, gains) on its time grid."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Plan:
    name: str                 # scenario
    robot_name: str
    problem: object           # the ShootingProblem it solves
    solver: object            # the solver that produced it (gains, solver.policy)
    xs: list
    us: list
    feet: list
    support: list             # per node: the feet in contact (for an impulse node: the landing feet)
    impulse: np.ndarray       # per node: is it a touchdown (zero duration)?
    dts: np.ndarray           # per node
    times: np.ndarray         # per node: start time; times[-1] = end of the plan
    builder: object = None    # the gait builder (standing nodes for MPC)
    gains: list = field(default=None)  # per node K (Crocoddyl's sign: u = u* − K (x ⊖ x*)) from a results file
    torque_limits: bool = False        # planned with the effort limits as control bounds (Box-FDDP)
    constrained: bool = False          # planned with the hard constraints (SolverCSQP; MPC too)

    @property
    def duration(self):
        return float(self.times[-1])

    @property
    def state(self):
        return self.problem.running_models[0].state

    def node_at(self, t):
        """The running (non-impulse) node whose interval [t_k, t_k + dt_k) holds t; the last one after
        the plan's end."""
        k = int(np.searchsorted(self.times[:-1], t + 1e-9, side="right")) - 1
        k = min(max(k, 0), len(self.dts) - 1)
        while k > 0 and self.impulse[k]:
            k -= 1
        while self.impulse[k] and k + 1 < len(self.dts):
            k += 1
        return k

    def reference(self, t):
        """(x*, k): the planned state at time t (interpolated on the manifold between the nodes), and the
        node k it lies in. After the plan: its last state."""
        if t >= self.duration:
            return np.asarray(self.xs[-1]), len(self.dts) - 1 if not self.impulse[-1] else self.node_at(t)
        k = self.node_at(t)
        alpha = min(max((t - self.times[k]) / self.dts[k], 0.0), 1.0)
        state = self.state
        x = state.integrate(self.xs[k], alpha * state.diff(self.xs[k], self.xs[k + 1]))
        return x, k

    def support_at(self, t):
        if t >= self.duration:
            return set(self.feet)
        return set(self.support[self.node_at(t)])


def friction_demand(plan):
    """(max ‖f_t‖ / f_n, number of pulling contacts f_n < 0) over the plan's stance nodes, from the
    contact forces of its solver (world-aligned contacts: f_z is normal to the flat ground)."""
    from locomo.scenarios.legged import contact_forces

    from locomo import robots

    width = 6 if robots.info(plan.robot_name).kind == "biped" else 3   # 6D contacts: (force, torque)
    worst, pulling = 0.0, 0
    for k, f in enumerate(contact_forces(plan.solver)["contact_forces"]):
        if plan.impulse[k] or len(f) == 0:
            continue
        for fi in np.asarray(f).reshape(-1, width):
            if fi[2] < 0:
                pulling += 1
            elif fi[2] > 1e-6:
                worst = max(worst, float(np.linalg.norm(fi[:2]) / fi[2]))
    return worst, pulling


def node_support(model, feet):
    """The feet in contact (or landing) in one node."""
    if hasattr(model, "impulses"):
        names = model.impulses.active_names
        return [f for f in feet if f"{f}_impulse" in names], True
    contacts = model.differential.contacts
    names = contacts.active_names
    return [f for f in feet if f"{f}_contact" in names], False


def from_solver(name, solver, builder=None, gains=None):
    """A Plan from a solved scenario's solver."""
    from locomo.scenarios import legged

    if name not in legged.SCENARIOS:
        raise ValueError(f"scenario '{name}' is not a legged scenario: simulate needs a robot "
                         f"(legged: {', '.join(sorted(legged.SCENARIOS))})")
    robot_name = legged.SCENARIOS[name][0]
    from locomo import robots

    feet = robots.feet(robot_name)
    problem = solver.problem
    support, impulse, dts = [], [], []
    for m in problem.running_models:
        s, imp = node_support(m, feet)
        support.append(s)
        impulse.append(imp)
        dts.append(0.0 if imp else float(m.dt))
    times = np.concatenate([[0.0], np.cumsum(dts)])
    return Plan(name, robot_name, problem, solver, [np.array(x) for x in solver.xs],
                [np.array(u) for u in solver.us], feet, support, np.array(impulse), np.array(dts), times,
                builder, gains)


def bound_torques(models, actuation):
    """Effort limits as control bounds on every node that has controls (for the box solvers)."""
    from locomo import limits

    lb, ub = limits.torque_bounds(actuation)
    for m in models:
        if m.nu:
            m.set_control_bounds(lb, ub)


def solve_scenario(name, dt=None, knots=None, max_iter=None, xs=None, us=None, torque_limits=False,
                   constrained=False):
    """Builds and solves a legged scenario with FDDP (warm-started from xs, us if given) → Plan.
    torque_limits: the effort limits as control bounds, solved by Box-FDDP. constrained: the scenario's
    hard constraints (torque limits, friction cones on forces and impulses, CoP, joint limits), solved by
    SolverCSQP; MPC then re-solves its windows with the same constraints (SolverCSQP)."""
    import locomo
    from locomo import scenarios
    from locomo.scenarios import legged

    if name not in legged.SCENARIOS:
        if name in scenarios.REGISTRY:
            raise ValueError(f"scenario '{name}' has no robot to simulate "
                             f"(legged scenarios: {', '.join(sorted(legged.SCENARIOS))})")
        scenarios.build(name)  # the unknown-name error, with the closest names
    if max_iter is not None and not (isinstance(max_iter, int) and 0 <= max_iter <= 100000):
        raise ValueError(f"max_iter must be an integer in [0, 100000], got {max_iter!r}")
    if (xs is None) != (us is None):
        raise ValueError("xs and us must be given together")
    robot_name, gait, params = legged.SCENARIOS[name]
    sc = scenarios.build(name, constrained=constrained,
                         **{k: v for k, v in (("dt", dt), ("knots", knots)) if v is not None})
    builder = legged.builder_for(robot_name, constrained=constrained)
    torque_limits = torque_limits or constrained  # constrained nodes carry the effort limits as bounds
    if torque_limits and not constrained:
        bound_torques(list(sc.problem.running_models) + [sc.problem.terminal_model], builder.actuation)
    solver_class = locomo.SolverCSQP if constrained else locomo.SolverBoxFDDP if torque_limits else locomo.SolverFDDP
    solver = solver_class(sc.problem)
    if constrained:  # the gaits' weights reach 1e8: the KKT residual relative to its terms (OSQP's stop)
        solver.relative_kkt = True
    if xs is not None:
        if len(xs) != sc.problem.T + 1 or len(us) != sc.problem.T:
            raise ValueError(f"the results file has {len(xs)} states; scenario '{name}' has "
                             f"{sc.problem.T + 1} (was it solved with other --dt/--knots?)")
        # one iteration from the stored solution: its gains (the file may not hold them)
        solver.solve([np.asarray(x) for x in xs], [np.asarray(u) for u in us], 1)
    else:
        solver.solve(sc.init_xs, sc.init_us, sc.max_iter if max_iter is None else max_iter)
    plan = from_solver(name, solver, builder)
    plan.torque_limits = bool(torque_limits)
    plan.constrained = bool(constrained)
    return plan


def standing_plan(robot_name, duration=0.1, dt=1e-2):
    """A plan that stands still at the robot's reference configuration (all feet in contact, CoM held):
    what the standing controller is tested on."""
    import locomo
    from locomo import robots
    from locomo.scenarios import legged

    robots.info(robot_name)
    if not (np.isfinite(duration) and np.isfinite(dt) and 0 < dt <= duration <= 10):
        raise ValueError(f"need 0 < dt ≤ duration ≤ 10 s, got dt={dt}, duration={duration}")
    builder = legged.builder_for(robot_name)
    x0 = builder.x_default
    node = builder.support_node(dt, builder.feet, builder.com(x0))
    n = int(round(duration / dt))
    problem = locomo.ShootingProblem(x0, [node] * n, node)
    solver = locomo.SolverFDDP(problem)
    solver.solve([x0] * (n + 1), problem.quasi_static([x0] * n), 20)
    name = next((k for k, v in legged.SCENARIOS.items() if v[0] == robot_name), None)
    p = from_solver(name, solver, builder)
    p.name = f"{robot_name}_standing"
    return p
