"""Model-predictive control: FDDP re-solved from the measured state on a receding horizon.

Every `period` seconds (one node: 10 ms for the quadruped gaits) the controller takes the plan's nodes
from the current time over `horizon` seconds (≥ 0.5 s; 1 s for a constrained biped jump), then
standing nodes after the plan (all feet in contact, CoM held over the final one), warm-starts from
the previous solution shifted by the nodes elapsed (the plan's own solution for the new nodes at the
end) and runs a few FDDP iterations (a constrained plan: one SolverCSQP iteration, the plan's hard
constraints on the window's first CSQP_CONSTRAINED_NODES nodes, the same nodes' soft costs and torque
bounds after them). Between
ticks it applies the first node's Riccati policy u₀ − K₀ (x ⊖ x₀(t)) (Crocoddyl's MPC examples; Mastalli
et al. 2020), saturated at the effort limits (by the controller for a torque-limited or constrained
plan, else by the actuators).
"""
from __future__ import annotations

import math
import time

import numpy as np

from .controllers import Controller, policy

HORIZON_S = 0.5
MAX_PERIOD = 0.02   # s between two solves at most
MAX_ITER = 3   # Solo12's trot falls with 2 (and with 4), stands with 3; ANYmal's gaits: the same with 2 or 3
# constrained plans (SolverCSQP), measured on every quadruped gait (docs/simulation.md): one SQP iteration
# per tick, the hard constraints on the window's first 5 nodes (the others: the same nodes' soft costs and
# torque bounds), QPs solved to 1e-2 (the SQP tolerances, which bound the QP's, loosened to match). Before:
# 2 iterations, every node constrained, QPs to ≤ 1e-3: 14–74 ms CPU per tick, 30–430 ADMM iterations.
CSQP_MAX_ITER = 1
CSQP_CONSTRAINED_NODES = 5
CSQP_SETTINGS = dict(eps_abs=1e-2, th_primal=0.1, termination_tolerance=0.1)
# a constrained biped plan with a flight phase (talos_legs_jump's hop): a 1 s horizon. Under 0.5 s the hop
# stood in 2 of 8 memory layouts (4 distinct plans of 48, 50, 59 and 75 SQP iterations: those of 50 and 75
# fell at 1.36-1.59 s, those of 48 stood 3.2-3.6 cm off); with 1 s, 27 of 27 (the 4 plans, 1.0-2.2 cm, |tau|
# within the limits, ticks 8-17 ms CPU median). 2 SQP iterations per tick also stood in 12 of 12, 0.4-2.4 cm;
# 10 constrained nodes within 3 cm in 2 of 4 (the others 12-14 cm off).
BIPED_JUMP_HORIZON_S = 1.0


def _integrated_like(m, dt):
    """Integrated node m over dt instead of m.dt: the same differential model, integrator, RK4 steps per
    node and control bounds; no hard constraints (the caller sets them)."""
    steps = getattr(m, "steps", None)   # IntegratedActionModelRK4: RK4 steps per node
    node = type(m)(m.differential, dt) if steps is None else type(m)(m.differential, dt, int(steps))
    if m.has_control_bounds:
        node.set_control_bounds(m.u_lb, m.u_ub)
    return node


class MPC(Controller):
    name = "mpc"
    feedback = True   # between ticks: the first node's Riccati policy (False: its u*, held)

    def __init__(self, plan, sim_model, duration, horizon=None, max_iter=None, constrained_nodes=None,
                 solver_settings=None):
        super().__init__(plan, sim_model)
        import locomo

        if horizon is None:
            biped_jump = plan.constrained and len(plan.feet) == 2 and any(not f for f in plan.support)
            horizon = BIPED_JUMP_HORIZON_S if biped_jump else HORIZON_S

        if not (np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be > 0 s, got {duration}")
        if not (np.isfinite(horizon) and 0 < horizon <= 10):
            raise ValueError(f"horizon must be in (0, 10] s, got {horizon}")
        self.locomo = locomo
        dt = float(np.max(plan.dts))
        # ticks every node, or every half node for the bipeds' 30 ms nodes (at most MAX_PERIOD)
        self.period = dt / math.ceil(dt / MAX_PERIOD - 1e-9)
        max_iter_arg = max_iter
        max_iter = (CSQP_MAX_ITER if plan.constrained else MAX_ITER) if max_iter is None else max_iter
        if not (isinstance(max_iter, int) and 1 <= max_iter <= 100):
            raise ValueError(f"max_iter must be an integer in [1, 100], got {max_iter!r}")
        self.max_iter = max_iter
        # nodes so that the horizon spans ≥ `horizon` even from a tick inside a node
        self.H = int(math.ceil((horizon + dt - self.period) / dt - 1e-9))
        # the node sequence: the plan's running nodes, its terminal node, then standing nodes
        models = list(plan.problem.running_models) + [plan.problem.terminal_model]
        xs = list(plan.xs)
        us = list(plan.us)
        terminal_impulse = hasattr(plan.problem.terminal_model, "impulses")  # the biped walk ends on a touchdown
        dts = list(plan.dts) + [0.0 if terminal_impulse else dt]
        x_end = np.asarray(plan.xs[-1])
        standing_nodes = int(math.ceil(max(duration - plan.duration, 0.0) / dt)) + self.H + 2
        builder = plan.builder
        stand = builder.support_node(dt, plan.feet, builder.com(x_end))
        if plan.torque_limits:
            from .plan import bound_torques

            bound_torques([stand], builder.actuation)
        # constrained plans: the same hard constraints in every window (friction cones, torque and joint
        # limits), by SolverCSQP
        self.solver_class = (locomo.SolverCSQP if plan.constrained else
                             locomo.SolverBoxFDDP if plan.torque_limits else locomo.SolverFDDP)
        u_stand = np.asarray(stand.quasi_static(stand.createData(), x_end))
        us.append(np.zeros(0) if terminal_impulse else u_stand)   # the terminal node, now a running one
        for _ in range(standing_nodes):
            models.append(stand)
            xs.append(x_end)
            us.append(u_stand)
            dts.append(dt)
        xs.append(x_end)
        self.models, self.ref_xs, self.ref_us = models, xs, us
        # constrained plans: the hard constraints on the window's first `constrained_nodes` nodes only;
        # the others are the same nodes without their stack (soft costs, torque bounds kept)
        if not plan.constrained:
            self.constrained_nodes = self.H
        else:
            self.constrained_nodes = min(CSQP_CONSTRAINED_NODES if constrained_nodes is None else constrained_nodes, self.H)
        if not 0 <= self.constrained_nodes <= self.H:
            raise ValueError(f"constrained_nodes must be in [0, {self.H}], got {constrained_nodes!r}")
        if self.constrained_nodes == 0:   # no hard constraint left: Box-FDDP on the torque bounds
            self.solver_class = locomo.SolverBoxFDDP
            max_iter = MAX_ITER if max_iter_arg is None else max_iter_arg
            self.max_iter = max_iter
        twins = {}
        self.soft_models = [twins.setdefault(id(m), self._soft(m)) for m in models] \
            if self.constrained_nodes < self.H else models
        csqp = self.solver_class is locomo.SolverCSQP
        self.solver_settings = dict(CSQP_SETTINGS if csqp and solver_settings is None else solver_settings or {})
        # the policy between ticks saturated at the torque bounds the plan and the windows respect (the
        # actuators would clip it there anyway); policy_max_torque_ratio: the largest unsaturated request
        self.u_lb, self.u_ub = (locomo.limits.torque_bounds(builder.actuation) if plan.torque_limits else (None, None))
        self.policy_max_torque_ratio = 0.0
        self.times = np.concatenate([[0.0], np.cumsum(dts)])
        self.impulse = [hasattr(m, "impulses") for m in models]
        self.start = None       # first node of the current window
        self.solver = None
        self.problem = None
        self.term = None
        self.window_t0 = 0.0    # start time of the window's first node (a tick inside a node: the tick)
        self.reuse_problem = hasattr(locomo.ShootingProblem, "circular_append")
        self.reuse_solver = self.reuse_problem
        self.next_tick = 0.0
        self.tick_ms = []       # per tick: window problem + warm start + solve
        self.build_ms = []      # of which building the window problem
        self.tick_cpu_ms = []   # the tick's CPU time (this thread): its cost on one core, without the
                                # time other processes took the core away
        self.iterations = []
        self.qp_iterations = []
        self.statuses = {}

    @staticmethod
    def _soft(m):
        """Node m without its hard constraints (its costs and control bounds kept); impulse nodes as they are."""
        if m.constraints is None or not hasattr(m, "differential"):
            return m
        return _integrated_like(m, float(m.dt))

    def model(self, i, s):
        """Node i of the window starting at node s: constrained within its first `constrained_nodes`."""
        return self.models[i] if i - s < self.constrained_nodes else self.soft_models[i]

    def partial_node(self, k, t):
        """Node k from t to its end: its differential model integrated over the time left, so that a
        tick inside a node (the bipeds' 30 ms nodes, ticks every 15 ms) starts the horizon at t; with the
        node's hard constraints and control bounds."""
        m = self.models[k]
        p = _integrated_like(m, float(self.times[k + 1] - t))
        if m.constraints is not None and self.constrained_nodes > 0:
            p.constraints = m.constraints
        return p

    def window_problem(self, x, s, t=None):
        """The problem over nodes [s, s + H) starting at the measured x (node s from time t on when t
        lies inside it), its terminal node the first support node from s + H on (a touchdown there is
        left out), and the end s + H.

        With `problem.circular_append` (and `reuse_problem`), the previous tick's problem is shifted
        by the nodes elapsed, reusing its buffers; otherwise a new ShootingProblem is built."""
        end = s + self.H
        term = end
        while self.impulse[term]:
            term += 1
        first = self.partial_node(s, t) if t is not None else None
        problem = self.problem
        N = self.constrained_nodes
        if self.reuse_problem and problem is not None and 0 <= s - self.start <= self.H:
            for i in range(self.start + self.H, end):
                problem.circular_append(self.model(i, s))
            for j in range(max(N - (s - self.start), 0), N) if N < self.H else ():
                problem.update_model(j, self.models[s + j])   # now within the constrained nodes
            if first is not None:
                problem.update_model(0, first)
            if term != self.term:
                problem.update_terminal_model(self.soft_models[term] if N < self.H else self.models[term])
            problem.x0 = np.asarray(x)
        else:
            models = [self.model(i, s) for i in range(s, end)]
            if first is not None:
                models[0] = first
            problem = self.locomo.ShootingProblem(np.asarray(x), models,
                                                  self.soft_models[term] if N < self.H else self.models[term])
            self.solver = None   # a solver belongs to one problem

        self.problem, self.term = problem, term
        return problem, end

    def node_at(self, t):
        """(first window node at time t, whether t lies strictly inside it). An impulse node at
        exactly t comes first."""
        s = int(np.searchsorted(self.times, t - 1e-9, side="left"))
        inside = s > 0 and self.times[s] > t + 1e-9
        if inside:
            s -= 1
        last = len(self.models) - self.H - 3
        return (last, False) if s > last else (s, inside)

    def tick(self, t, x):
        t0, c0 = time.perf_counter(), time.thread_time()
        s, inside = self.node_at(t)
        prev = (self.solver, self.start)
        problem, end = self.window_problem(x, s, t if inside else None)
        self.window_t0 = t if inside else float(self.times[s])
        self.build_ms.append(1e3 * (time.perf_counter() - t0))
        n = end - s
        if prev[0] is None:
            init_xs = [np.asarray(v) for v in self.ref_xs[s:end + 1]]
            init_us = [np.asarray(u) for u in self.ref_us[s:end]]
        else:
            shift = s - prev[1]
            prev_xs, prev_us = list(prev[0].xs), list(prev[0].us)
            init_xs = prev_xs[shift:][: n + 1]
            init_us = prev_us[shift:][:n]
            init_xs += [np.asarray(v) for v in self.ref_xs[s + len(init_xs):end + 1]]
            init_us += [np.asarray(u) for u in self.ref_us[s + len(init_us):end]]
        init_xs[0] = np.asarray(x)
        solver = self.solver if (self.reuse_solver and self.solver is not None) else self.solver_class(problem)
        for k, v in self.solver_settings.items():
            setattr(solver, k, v)
        solver.solve(init_xs, init_us, self.max_iter)
        if not all(np.all(np.isfinite(u)) for u in solver.us):
            raise FloatingPointError(f"MPC solve at t={t:.3f} s gave non-finite controls ({solver.status})")
        self.statuses[solver.status] = self.statuses.get(solver.status, 0) + 1
        self.solver, self.start = solver, s
        self.iterations.append(solver.iter)
        self.qp_iterations.append(getattr(solver, "qp_iterations_total", 0))   # ADMM iterations (SolverCSQP)
        self.tick_ms.append(1e3 * (time.perf_counter() - t0))
        self.tick_cpu_ms.append(1e3 * (time.thread_time() - c0))

    def __call__(self, t, x):
        if t >= self.next_tick - 1e-9:
            self.tick(t, x)
            self.next_tick += self.period
        # the window node holding t, and the reference interpolated within it
        j = int(np.searchsorted(self.times, t + 1e-9, side="right")) - 1 - self.start
        j = min(max(j, 0), len(self.solver.us) - 1)
        while self.impulse[self.start + j] and j + 1 < len(self.solver.us):
            j += 1
        solver = self.solver
        if not self.feedback:
            return np.asarray(solver.us[j])
        t_start = self.window_t0 if j == 0 else self.times[self.start + j]
        dt = self.times[self.start + j + 1] - t_start
        alpha = min(max((t - t_start) / dt, 0.0), 1.0) if dt > 0 else 0.0
        state = self.plan.state
        x_ref = state.integrate(solver.xs[j], alpha * state.diff(solver.xs[j], solver.xs[j + 1]))
        u = policy(solver, j, x, x_ref=x_ref, u_ref=solver.us[j])
        if self.u_ub is not None:
            self.policy_max_torque_ratio = max(self.policy_max_torque_ratio, float(np.max(np.abs(u) / self.u_ub)))
            u = np.clip(u, self.u_lb, self.u_ub)
        return u
