"""Small analytical problems: the cart-pole swing-up, the unicycle parking and an LQR."""
import numpy as np

import locomo

from . import Scenario, scenario


def _check_positive(name, value):
    if not (value > 0):
        raise ValueError(f"{name} must be > 0, got {value}")


@scenario("cartpole", "cart-pole swing-up from hanging to upright (Euler, 100 knots of 30 ms)")
def cartpole(dt=0.03, knots=100):
    _check_positive("dt", dt)
    _check_positive("knots", knots)
    target = np.array([0.0, np.pi, 0.0, 0.0])
    running = locomo.IntegratedActionModelEuler(
        locomo.DifferentialActionModelCartpole.with_default_costs(target, False), dt)
    terminal = locomo.IntegratedActionModelEuler(
        locomo.DifferentialActionModelCartpole.with_default_costs(target, True), dt)
    problem = locomo.ShootingProblem(np.zeros(4), [running] * int(knots), terminal)
    return Scenario("cartpole", problem, max_iter=300, dt=dt)


@scenario("unicycle", "unicycle driving to the origin from (-1, -1, 1) rad")
def unicycle(dt=0.1, knots=30):
    _check_positive("dt", dt)
    _check_positive("knots", knots)
    model = locomo.ActionModelUnicycle(dt)
    problem = locomo.ShootingProblem(np.array([-1.0, -1.0, 1.0]), [model] * int(knots), model)
    return Scenario("unicycle", problem, max_iter=100, dt=dt)


@scenario("lqr", "random stable LQR, 12 states, 6 controls (one DDP iteration)")
def lqr(knots=100, dt=None):
    _check_positive("knots", knots)
    model = locomo.ActionModelLQR.random(12, 6, seed=0)
    problem = locomo.ShootingProblem(np.ones(12), [model] * int(knots), model)
    return Scenario("lqr", problem, max_iter=10)
