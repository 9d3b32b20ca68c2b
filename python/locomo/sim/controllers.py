"""Controllers that execute a Plan: each maps (t, x) → joint torques u, x in locomo's convention.

- OpenLoop: u*(t), the plan's torques (zero-order hold per node);
- JointPD: u*(t) + Kp (q*(t) − q) + Kd (v*(t) − v) on the joints, gains scaled by each joint's inertia;
- Riccati: the solver's feedback policy u* − K (x ⊖ x*) (Crocoddyl's sign), saturated at the effort limits;
- MPC (mpc.py): re-solves from the measured state on a receding horizon;
- SubstepRiccati, StanceRiccati (MANEUVER_CONTROLLERS): the maneuvers' plans (sub-step nodes, flights).
After the plan's end, OpenLoop holds the last torques, JointPD and Riccati hold the last node's
reference (x*, u*) and gains.
"""
from __future__ import annotations

import numpy as np

PD_BANDWIDTH = 40.0      # rad/s: the joints' closed-loop natural frequency, ω·dt = 0.04 at 1 ms
PD_DAMPING = 1.0         # damping ratio


def policy(solver, k, x, x_ref=None, gains=None, u_ref=None):
    """The Riccati feedback of node k at x: u = u*_k − K_k (x ⊖ x*), Crocoddyl's sign.

    Uses `solver.policy(k, x)` when the solver has it and no other reference is asked for; otherwise
    the solver's (or the given) gains. x_ref: the reference state (default xs[k]); gains: per node K in
    Crocoddyl's sign (a results file's "K"). Before locomo switched to Crocoddyl's sign, its solvers' K
    gave u = u* + K (x ⊖ x*)."""
    if x_ref is None and gains is None and u_ref is None and hasattr(solver, "policy"):
        return np.asarray(solver.policy(k, x))
    state = solver.problem.running_models[0].state
    x_ref = solver.xs[k] if x_ref is None else x_ref
    u_ref = solver.us[k] if u_ref is None else u_ref
    dx = state.diff(x_ref, x)
    if gains is not None:
        return np.asarray(u_ref) - np.asarray(gains[k]) @ dx
    K = np.asarray(solver.K[k])
    if hasattr(solver, "policy"):          # the solver uses Crocoddyl's sign
        return np.asarray(u_ref) - K @ dx
    return np.asarray(u_ref) + K @ dx      # locomo's sign until solver.policy landed


def joint_inertia(sim_model, x):
    """Diagonal of the joint-space mass matrix (with armature) at x, for the actuated joints."""
    import pinocchio as pin

    model = sim_model.pin_model
    data = model.createData()
    M = pin.crba(model, data, np.asarray(x[:model.nq]))
    return np.diag(M)[6:].copy()


def pd_gains(sim_model, x, bandwidth=PD_BANDWIDTH, damping=PD_DAMPING):
    """(kp, kd) per joint: kp = I ω², kd = 2 ζ I ω with I the joint's inertia at x (armature included),
    so every joint has the same closed-loop dynamics whatever its size (Solo12's legs, Talos' grippers)."""
    inertia = joint_inertia(sim_model, x)
    return inertia * bandwidth ** 2, 2 * damping * inertia * bandwidth


class Controller:
    name = "controller"

    def __init__(self, plan, sim_model):
        self.plan, self.sim_model = plan, sim_model
        self.nq = plan.state.nq

    def __call__(self, t, x):
        raise NotImplementedError

    def last_running(self):
        k = len(self.plan.us) - 1
        while self.plan.impulse[k]:
            k -= 1
        return k


class OpenLoop(Controller):
    name = "open-loop"

    def __call__(self, t, x):
        _, k = self.plan.reference(t)
        return np.asarray(self.plan.us[k])


class JointPD(Controller):
    """u*(t) + joint PD around the plan's joint positions and velocities (thesis' tracking baseline).
    After the plan: PD around the final state with the torques that hold it still (the standing controller)."""

    name = "pd"

    def __init__(self, plan, sim_model):
        super().__init__(plan, sim_model)
        self.kp, self.kd = pd_gains(sim_model, plan.xs[0])
        k = self.last_running()
        model = plan.problem.running_models[k]
        self.u_hold = np.asarray(model.quasi_static(model.createData(), plan.xs[-1]))

    def __call__(self, t, x):
        x_ref, k = self.plan.reference(t)
        u_ref = self.u_hold if t >= self.plan.duration else np.asarray(self.plan.us[k])
        nq = self.nq
        return (u_ref + self.kp * (x_ref[7:nq] - x[7:nq]) + self.kd * (x_ref[nq + 6:] - x[nq + 6:]))


class Riccati(Controller):
    """The solver's feedback policy along the plan, the reference state interpolated within each node.
    After the plan: the last node's policy, held (its reference: the plan's final state)."""

    name = "riccati"

    def __call__(self, t, x):
        x_ref, k = self.plan.reference(t)
        return policy(self.plan.solver, k, x, x_ref=x_ref, gains=self.plan.gains, u_ref=self.plan.us[k])


def standing(plan, sim_model):
    """The standing controller: JointPD around the plan's final state."""
    return JointPD(plan, sim_model)


CONTROLLERS = {"open-loop": OpenLoop, "pd": JointPD, "riccati": Riccati}


class SubstepRiccati(Riccati):
    """The Riccati policy for plans with sub-step nodes (the maneuvers' split takeoffs and touchdowns).

    A node's gain is computed for a control held over the node's dt; a 0.25-ms node's, held over the
    1-ms simulation step, overshoots (ANYmal's box jump asked 1250 × the effort limits there). A running
    node shorter than `min_dt` (default: the simulation's step, at which the controller runs) uses:
    `substep_gains="nearest"`, the gains of the nearest running node of the same support (the same feet
    in contact) at least min_dt long (ties: the earlier); "scale", its own scaled by dt / min_dt; "own",
    its own (the Riccati controller's).
    flight: in the nodes with no foot in contact, "riccati" (the policy as above) or "pd" (JointPD: u*
    and the joints' PD around the plan). ANYmal's box jump: the flight's Riccati feedback diverges from
    the takeoff's error (on the plan's own model too, at 1 ms, from states 0.02 off the plan's; not
    from 1e-3), the joints' PD doesn't.
    after: after the plan, "standing" (JointPD around the final state) or "hold" (the last node's policy).
    """

    name = "riccati-substep"
    FLIGHT = "riccati"

    def __init__(self, plan, sim_model, min_dt=None, substep_gains="nearest", flight=None, after="standing"):
        super().__init__(plan, sim_model)
        flight = self.FLIGHT if flight is None else flight
        for arg, value, allowed in (("substep_gains", substep_gains, ("nearest", "scale", "own")),
                                    ("flight", flight, ("riccati", "pd")), ("after", after, ("standing", "hold"))):
            if value not in allowed:
                raise ValueError(f"{arg} must be one of {', '.join(map(repr, allowed))}, got {value!r}")
        if min_dt is None:
            min_dt = float(sim_model.mj_model.opt.timestep)
        if isinstance(min_dt, bool) or not isinstance(min_dt, (int, float)) or not (np.isfinite(min_dt) and min_dt > 0):
            raise ValueError(f"min_dt must be a number of seconds > 0, got {min_dt!r}")
        self.min_dt, self.substep_gains, self.flight, self.after = float(min_dt), substep_gains, flight, after
        gains = plan.gains if plan.gains is not None else [np.asarray(K) for K in plan.solver.K]
        n = len(plan.dts)
        full = [j for j in range(n) if not plan.impulse[j] and plan.dts[j] >= self.min_dt - 1e-12]
        self.gain_node = list(range(n))      # node k's gains are node gain_node[k]'s
        self.gains = [np.asarray(K) for K in gains]
        for k in range(n):
            if plan.impulse[k] or plan.dts[k] >= self.min_dt - 1e-12 or substep_gains == "own":
                continue
            if substep_gains == "scale":
                self.gains[k] = self.gains[k] * (plan.dts[k] / self.min_dt)
                continue
            same = [j for j in full if set(plan.support[j]) == set(plan.support[k])]
            if same:
                j = min(same, key=lambda j: (abs(j - k), j))
                self.gain_node[k], self.gains[k] = j, np.asarray(gains[j])
        self.pd = JointPD(plan, sim_model) if flight == "pd" or after == "standing" else None

    def __call__(self, t, x):
        x_ref, k = self.plan.reference(t)
        if t >= self.plan.duration:
            if self.after == "standing":
                return self.pd(t, x)
        elif self.flight == "pd" and not self.plan.support[k]:
            return self.pd(t, x)
        return policy(self.plan.solver, k, x, x_ref=x_ref, gains=self.gains, u_ref=self.plan.us[k])


class StanceRiccati(SubstepRiccati):
    """SubstepRiccati with flight="pd": the Riccati policy while a foot is on the ground, the joints' PD
    in flight, the standing controller after the plan. The one that executes ANYmal's box jump."""

    name = "riccati-stance"
    FLIGHT = "pd"


# controllers for the maneuvers' plans (locomo.scenarios.maneuvers.simulate): name → class (plan, sim_model)
MANEUVER_CONTROLLERS = {"riccati-substep": SubstepRiccati, "riccati-stance": StanceRiccati}
