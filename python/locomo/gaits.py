"""Legged gait problems: quadruped walking, trotting, pacing, bounding and jumping; biped walking and
jumping. The formulation and weights are those of Crocoddyl's published gait examples (its
`utils.quadruped` / `utils.biped`), so that both libraries solve identical problems:

- a support node: contact dynamics on the support feet (3D point contacts for quadrupeds, 6D surface
  contacts for bipeds; Baumgarte damping gain only), symplectic Euler;
- costs: CoM tracking 1e6, swing-foot tracking 1e6, friction / wrench cone on each support foot 1e1
  (quadratic barrier), state regularization 1e1 (weighted), control regularization 1e-1, state bounds
  1e3 (quadratic barrier on joint position and velocity limits);
- a touchdown node: impulse dynamics on the landing feet with foot tracking 1e7 (1e8 for bipeds) and a
  state regularization;
- the problem's terminal node is the last support node.

Each builder returns the list of nodes; `problem(nodes)` turns it into a ShootingProblem.

`constrained=True` adds hard constraints for SolverCSQP (the costs stay, so an inactive constraint leaves
the FDDP solution): torque limits from the URDF (control bounds), the exact friction cone ‖f_t‖ ≤ μ f_n
(a second-order cone) on every support force and every touchdown impulse, the CoP inside the sole for 6D
contacts, and the joint position and velocity limits.
"""
from dataclasses import dataclass
from typing import Dict, List, Sequence

import numpy as np

import locomo
from locomo import robots


@dataclass
class FootTarget:
    foot: str
    position: np.ndarray


class GaitBuilder:
    """Shared pieces of the quadruped and biped builders."""

    contact_gains = (0.0, 50.0)
    impulse_foot_weight = 1e7
    state_bounds = True  # barrier on joint position / velocity limits in support nodes

    def __init__(self, robot, feet: Sequence[str], reference: str, mu: float = 0.7, integrator: str = "euler",
                 constrained: bool = False):
        if integrator not in ("euler", "rk4"):
            raise ValueError(f"integrator must be 'euler' or 'rk4', got '{integrator}'")
        if not mu > 0:
            raise ValueError(f"mu must be > 0, got {mu}")
        self.robot = robot
        self.state = locomo.StateMultibody(robot)
        self.actuation = locomo.Actuation.floating_base(self.state)
        self.nu = self.actuation.nu
        self.feet = list(feet)
        for foot in self.feet:
            robot.frame_id(foot)  # clear error for unknown names
        q0 = robot.reference_configuration(reference)
        self.x_default = np.concatenate([q0, np.zeros(robot.nv)])
        self.mu = mu
        self.surface_rotation = np.eye(3)
        self.integrator = integrator
        self.rk4_steps = 1  # RK4 steps per node (integrator 'rk4'), the control held over the node
        self.constrained = bool(constrained)
        self.state_lb, self.state_ub = locomo.state_limit_bounds(self.state)
        effort = robot.effort_limit[robot.nv - self.nu:]  # the actuated joints (the free flyer has none)
        self.torque_limit = np.where(effort > 0, effort, np.inf)
        self._kinematics = {foot: locomo.ResidualEvaluator(
            locomo.ResidualFrameTranslation(self.state, foot, np.zeros(3), 0)) for foot in self.feet}
        self._com = locomo.ResidualEvaluator(locomo.ResidualCoMPosition(self.state, np.zeros(3), 0))

    # ------------------------------------------------------------------ kinematics of a state
    def foot_positions(self, x) -> Dict[str, np.ndarray]:
        return {foot: ev.calc(x).r.copy() for foot, ev in self._kinematics.items()}

    def com(self, x) -> np.ndarray:
        return self._com.calc(x).r.copy()

    # ------------------------------------------------------------------ nodes
    def state_weights(self):
        nv = self.robot.nv
        return np.array([0.0] * 3 + [500.0] * 3 + [0.01] * (nv - 6) + [10.0] * 6 + [1.0] * (nv - 6))

    def impulse_state_weights(self):
        nv = self.robot.nv
        return np.array([1.0] * 6 + [10.0] * (nv - 6) + [10.0] * nv)

    def contact(self, foot):
        raise NotImplementedError

    def impulse(self, foot):
        raise NotImplementedError

    def support_cone_cost(self, costs, foot):
        raise NotImplementedError

    def support_constraints(self, stack, foot, contact_name, nu):
        """Hard contact constraints of one support force (or touchdown impulse): the exact friction cone."""
        stack.add(f"{contact_name}_friction",
                  locomo.ResidualContactFrictionSOC(self.state, contact_name, self.surface_rotation, self.mu, nu),
                  locomo.SecondOrderCone(3))

    def _constrain_support(self, model, support):
        stack = locomo.ConstraintStack(self.state, self.nu)
        for foot in support:
            self.support_constraints(stack, foot, f"{foot}_contact", self.nu)
        stack.add("stateLimits", locomo.ResidualState(self.state, self.state.zero(), self.nu),
                  locomo.BoxSet(self.state_lb, self.state_ub))
        model.constraints = stack
        model.set_control_bounds(-self.torque_limit, self.torque_limit)

    def foot_residual(self, target: FootTarget, nu):
        return locomo.ResidualFrameTranslation(self.state, target.foot, target.position, nu)

    def support_node(self, dt, support: Sequence[str], com_target=None, swing: Sequence[FootTarget] = ()):
        """Contact dynamics on the `support` feet, tracking the CoM and the swing feet."""
        nu = self.nu
        contacts = locomo.ContactSet(self.state, nu)
        for foot in support:
            contacts.add(f"{foot}_contact", self.contact(foot))
        costs = locomo.CostSum(self.state, nu)
        if com_target is not None:
            costs.add("comTrack", locomo.ResidualCoMPosition(self.state, np.asarray(com_target), nu), 1e6)
        for foot in support:
            self.support_cone_cost(costs, foot)
        for target in swing:
            costs.add(f"{target.foot}_footTrack", self.foot_residual(target, nu), 1e6)
        costs.add("stateReg", locomo.ResidualState(self.state, self.x_default, nu), 1e1,
                  locomo.ActivationWeightedQuadratic(self.state_weights() ** 2))
        costs.add("ctrlReg", locomo.ResidualControl(self.state, np.zeros(nu)), 1e-1)
        if self.state_bounds:
            costs.add("stateBounds", locomo.ResidualState(self.state, self.state.zero(), nu), 1e3,
                      locomo.ActivationQuadraticBarrier(self.state_lb, self.state_ub))
        dam = locomo.DifferentialActionModelContactFwdDynamics(self.state, self.actuation, contacts, costs, 0.0)
        if self.integrator == "rk4":
            model = locomo.IntegratedActionModelRK4(dam, dt, self.rk4_steps)
        else:
            model = locomo.IntegratedActionModelEuler(dam, dt)
        if self.constrained:
            self._constrain_support(model, support)
        return model

    def touchdown_node(self, landing: Sequence[str], swing: Sequence[FootTarget]):
        """Impulse dynamics when the `landing` feet touch down, pulling them onto their targets."""
        impulses = locomo.ImpulseSet(self.state)
        for foot in landing:
            impulses.add(f"{foot}_impulse", self.impulse(foot))
        costs = locomo.CostSum(self.state, 0)
        for target in swing:
            costs.add(f"{target.foot}_footTrack", self.foot_residual(target, 0), self.impulse_foot_weight)
        costs.add("stateReg", locomo.ResidualState(self.state, self.x_default, 0), 1e1,
                  locomo.ActivationWeightedQuadratic(self.impulse_state_weights() ** 2))
        model = locomo.ActionModelImpulseFwdDynamics(self.state, impulses, costs, 0.0, 1e-12)
        if self.constrained:  # friction on the impulses too
            stack = locomo.ConstraintStack(self.state, 0)
            for foot in landing:
                stack.add(f"{foot}_impulse_friction",
                          locomo.ResidualContactFrictionSOC(self.state, f"{foot}_impulse", self.surface_rotation,
                                                            self.mu, 0),
                          locomo.SecondOrderCone(3))
            model.constraints = stack
        return model

    def footstep(self, com, swing_start: Dict[str, np.ndarray], step_length, step_height, dt, knots,
                 support: Sequence[str]):
        """One step of the `swing_start` feet: knots support nodes along a swing trajectory (up for half
        the knots, down for the other half), then the touchdown. Updates com and swing_start in place."""
        swing_feet = list(swing_start)
        share = len(swing_feet) / (len(support) + len(swing_feet))  # the CoM moves this share of the step
        half = knots / 2
        nodes = []
        targets: List[FootTarget] = []
        for k in range(knots):
            if k < half:
                height = step_height * k / half
            elif k == half:
                height = step_height
            else:
                height = step_height * (1 - (k - half) / half)
            forward = step_length * (k + 1) / knots
            targets = [FootTarget(f, swing_start[f] + np.array([forward, 0.0, height])) for f in swing_feet]
            com_target = com + np.array([forward * share, 0.0, 0.0])
            nodes.append(self.support_node(dt, support, com_target, targets))
        nodes.append(self.touchdown_node(swing_feet, targets))
        com += np.array([step_length * share, 0.0, 0.0])
        for f in swing_feet:
            swing_start[f] += np.array([step_length, 0.0, 0.0])
        return nodes

    def jumping(self, x0, jump_height, jump_length, dt, ground_knots, flying_knots, landed_knots=None):
        """Take off on all feet, fly (CoM up to jump_height, then free), land with an impulse, settle."""
        check_positive(dt=dt, ground_knots=ground_knots, flying_knots=flying_knots)
        jump_length = np.asarray(jump_length, dtype=float)
        feet0 = self.foot_positions(x0)
        height_change = jump_length[2] - feet0[self.feet[0]][2]
        for p in feet0.values():
            p[2] = 0.0
        com = np.mean(list(feet0.values()), axis=0)
        com[2] = self.com(x0)[2]
        nodes = [self.support_node(dt, self.feet) for _ in range(ground_knots)]
        apex = np.array([jump_length[0] / 2, jump_length[1] / 2, jump_length[2] / 2 + jump_height])
        nodes += [self.support_node(dt, [], apex * (k + 1) / flying_knots + com) for k in range(flying_knots)]
        nodes += [self.support_node(dt, []) for _ in range(flying_knots)]
        landing = [FootTarget(f, feet0[f] + jump_length) for f in self.feet]
        nodes.append(self.touchdown_node(self.feet, landing))
        settle = com + np.array([jump_length[0], jump_length[1], height_change])
        knots = ground_knots if landed_knots is None else landed_knots
        nodes += [self.support_node(dt, self.feet, settle) for _ in range(knots)]
        return nodes

    def problem(self, x0, nodes):
        terminal = nodes[-1]
        if terminal.constraints is not None:
            # a terminal node has no control: its forces (at u = 0) are no plan's; only the state limits stay
            stack = locomo.ConstraintStack(self.state, terminal.nu)
            if "stateLimits" in terminal.constraints:
                stack.add("stateLimits", locomo.ResidualState(self.state, self.state.zero(), terminal.nu),
                          locomo.BoxSet(self.state_lb, self.state_ub))
            terminal.constraints = stack
        return locomo.ShootingProblem(x0, nodes[:-1], terminal)


class QuadrupedGait(GaitBuilder):
    """Quadruped gaits with 3D point contacts; feet ordered (LF, RF, LH, RH)."""

    def __init__(self, robot, feet=None, mu=0.7, integrator="euler", reference="standing", constrained=False):
        feet = feet or robots.feet(robot.name)
        if len(feet) != 4:
            raise ValueError(f"a quadruped needs 4 feet (LF, RF, LH, RH), got {len(feet)}")
        super().__init__(robot, feet, reference, mu, integrator, constrained)
        self.lf, self.rf, self.lh, self.rh = feet

    def contact(self, foot):
        return locomo.ContactModel3D(self.state, foot, np.zeros(3), np.array(self.contact_gains), self.nu,
                                     reference_frame="world_aligned")

    def impulse(self, foot):
        return locomo.ImpulseModel3D(self.state, foot, reference_frame="world_aligned")

    def support_cone_cost(self, costs, foot):
        cone = locomo.FrictionCone(self.surface_rotation, self.mu, 4, False)
        costs.add(f"{foot}_frictionCone", locomo.ResidualContactFrictionCone(self.state, f"{foot}_contact", cone, self.nu),
                  1e1, locomo.ActivationQuadraticBarrier(cone.lb, cone.ub))

    def walking(self, x0, step_length=0.25, step_height=0.15, dt=1e-2, step_knots=25, support_knots=2):
        """One foot at a time: RH, RF (half steps), then LH, LF."""
        return self._sequence(x0, [[self.rh], [self.rf]], [[self.lh], [self.lf]], step_length, step_height, dt,
                              step_knots, support_knots, half_first=True)

    def trotting(self, x0, step_length=0.15, step_height=0.1, dt=1e-2, step_knots=25, support_knots=2):
        """Diagonal pairs: RF+LH (half step), then LF+RH."""
        return self._sequence(x0, [[self.rf, self.lh]], [[self.lf, self.rh]], step_length, step_height, dt,
                              step_knots, support_knots, half_first=True)

    def pacing(self, x0, step_length=0.15, step_height=0.1, dt=1e-2, step_knots=25, support_knots=5):
        """Lateral pairs: RF+RH (half step), then LF+LH."""
        return self._sequence(x0, [[self.rf, self.rh]], [[self.lf, self.lh]], step_length, step_height, dt,
                              step_knots, support_knots, half_first=True)

    def bounding(self, x0, step_length=0.15, step_height=0.1, dt=1e-2, step_knots=25, support_knots=5):
        """Front pair, then hind pair, full steps."""
        return self._sequence(x0, [[self.lf, self.rf]], [[self.lh, self.rh]], step_length, step_height, dt,
                              step_knots, support_knots, half_first=False)

    def _sequence(self, x0, first, second, step_length, step_height, dt, step_knots, support_knots, half_first):
        """support, the steps of `first` (half length if half_first), support, the steps of `second`, and a
        final support node (the terminal node)."""
        check_positive(dt=dt, step_knots=step_knots, support_knots=support_knots)
        if step_length < 0 or step_height < 0:
            raise ValueError("step_length and step_height must be ≥ 0")
        feet0 = self.foot_positions(x0)
        com = np.mean(list(feet0.values()), axis=0)
        com[2] = self.com(x0)[2]
        nodes = []
        for groups, half in ((first, half_first), (second, False)):
            # every node its own model objects (Crocoddyl's example reuses them): a reference set on one
            # node (MPC, ADMM) never changes another
            nodes += [self.support_node(dt, self.feet) for _ in range(support_knots)]
            for group in groups:
                support = [f for f in self.feet if f not in group]
                swing_start = {f: feet0[f] for f in group}  # updated in place by each step
                nodes += self.footstep(com, swing_start, 0.5 * step_length if half else step_length, step_height,
                                       dt, step_knots, support)
        nodes.append(self.support_node(dt, self.feet))
        return nodes


# the constrained biped jump's flight: flying_knots / FLIGHT_DIVISOR nodes up, as many down (BipedGait.jumping)
FLIGHT_DIVISOR = 4


class BipedGait(GaitBuilder):
    """Biped gaits with 6D surface contacts; feet ordered (right, left)."""

    contact_gains = (0.0, 30.0)
    impulse_foot_weight = 1e8
    state_bounds = False

    def __init__(self, robot, feet=None, mu=0.7, integrator="euler", reference="half_sitting",
                 foot_size=(0.1, 0.05), constrained=False):
        if feet is None:  # right foot first
            feet = sorted(robots.feet(robot.name), key=lambda f: 0 if ("right" in f or f.startswith("r_")) else 1)
        if len(feet) != 2:
            raise ValueError(f"a biped needs 2 feet (right, left), got {len(feet)}")
        super().__init__(robot, feet, reference, mu, integrator, constrained)
        self.right, self.left = feet
        self.foot_half_size = np.asarray(foot_size, dtype=float) / 2

    def state_weights(self):
        nv = self.robot.nv
        return np.array([0.0] * 3 + [500.0] * 3 + [0.01] * (nv - 6) + [10.0] * nv)

    def impulse_state_weights(self):
        nv = self.robot.nv
        return np.array([1.0] * 6 + [0.1] * (nv - 6) + [10.0] * nv)

    def contact(self, foot):
        return locomo.ContactModel6D(self.state, foot, np.eye(4), np.array(self.contact_gains), self.nu,
                                     reference_frame="world_aligned")

    def impulse(self, foot):
        return locomo.ImpulseModel6D(self.state, foot, reference_frame="world_aligned")

    def support_cone_cost(self, costs, foot):
        cone = locomo.WrenchCone(self.surface_rotation, self.mu, self.foot_half_size)
        costs.add(f"{foot}_wrenchCone", locomo.ResidualContactWrenchCone(self.state, f"{foot}_contact", cone, self.nu),
                  1e1, locomo.ActivationQuadraticBarrier(cone.lb, cone.ub))

    def support_constraints(self, stack, foot, contact_name, nu):
        """The friction cone on the sole's force, and its CoP inside the sole (support forces only)."""
        super().support_constraints(stack, foot, contact_name, nu)
        if contact_name.endswith("_contact"):
            support = locomo.CoPSupport(self.surface_rotation, self.foot_half_size)
            stack.add(f"{contact_name}_cop", locomo.ResidualContactCoPPosition(self.state, contact_name, support, nu),
                      locomo.BoxSet.negative_orthant(4))

    def foot_residual(self, target: FootTarget, nu):
        placement = np.eye(4)
        placement[:3, 3] = target.position
        return locomo.ResidualFramePlacement(self.state, target.foot, placement, nu)

    def walking(self, x0, step_length=0.6, step_height=0.1, dt=0.03, step_knots=15, support_knots=4):
        """Double support, a half step of the right foot, double support, a step of the left foot."""
        check_positive(dt=dt, step_knots=step_knots, support_knots=support_knots)
        feet0 = self.foot_positions(x0)
        com = (feet0[self.right] + feet0[self.left]) / 2
        com[2] = self.com(x0)[2]
        nodes = [self.support_node(dt, self.feet) for _ in range(support_knots)]
        nodes += self.footstep(com, {self.right: feet0[self.right]}, 0.5 * step_length, step_height, dt, step_knots,
                               [self.left])
        nodes += [self.support_node(dt, self.feet) for _ in range(support_knots)]  # own models per node
        nodes += self.footstep(com, {self.left: feet0[self.left]}, step_length, step_height, dt, step_knots,
                               [self.right])
        return nodes

    def jumping(self, x0, jump_height=0.1, jump_length=(0.0, 0.3, 0.0), dt=0.03, ground_knots=10, flying_knots=8):
        """The published jump (Crocoddyl's): flying_knots nodes rising to the apex, flying_knots falling,
        landed_knots = ground_knots / 2. Its 0.48 s flight needs a 2.35 m/s takeoff and its plan asks
        2.1× Talos' torques. The constrained variant is a hop: a quarter of the flight (flying_knots / 4
        nodes up, as many down: 0.12 s), the apex at most the ballistic g t²/8 of that flight (1.8 cm), the
        jump's length scaled with the flight (0.075 m: the same lateral takeoff speed), and it settles as
        long as it pushed off (ground_knots). With the same length and half the flight SolverCSQP stops
        "infeasible" at the push-off's friction cones; with half the flight (0.24 s, 7 cm, 0.15 m) its
        plan is within the limits but under constrained MPC the robot lands with its feet pitched and
        yawed (up to 32° and 18°) and 4-6 cm off their targets, its CoM ahead of the soles, and tips
        over on its toes: in 8 runs 3 fell and 2 ended 42 and 89 cm away (docs/simulation.md). The hop
        stood in about half the runs under MPC on a 0.5 s horizon (a sole landing inside its target
        and lifting off while standing, 0.7-0.9 s after the plan); on 1 s (mpc.BIPED_JUMP_HORIZON_S)
        in 27 of 27, 1.0-2.2 cm from its plan."""
        if not self.constrained:
            return super().jumping(x0, jump_height, jump_length, dt, ground_knots, flying_knots,
                                   landed_knots=int(ground_knots / 2))
        check_positive(dt=dt, flying_knots=flying_knots)
        half = max(int(flying_knots) // FLIGHT_DIVISOR, 1)
        flight = 2 * half * dt
        jump_height = min(jump_height, 9.81 * flight ** 2 / 8)
        jump_length = np.asarray(jump_length, dtype=float) * (half / flying_knots)
        return super().jumping(x0, jump_height, jump_length, dt, ground_knots, half, landed_knots=ground_knots)


def check_positive(**values):
    for name, value in values.items():
        if not value > 0:
            raise ValueError(f"{name} must be > 0, got {value}")
