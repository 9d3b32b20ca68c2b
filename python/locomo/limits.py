"""Joint position, velocity and torque limits as costs (residual + quadratic barrier) or bounds.

A limit is a :class:`locomo.ActivationQuadraticBarrier` on a residual: zero inside [lb, ub], quadratic
outside, so add it with a large weight::

    state = locomo.StateMultibody(robot)
    actuation = locomo.Actuation.floating_base(state)
    residual, activation = locomo.limits.state_limits(state, actuation.nu)
    costs.add("state_limits", residual, 1e3, activation)        # joint positions and velocities
    residual, activation = locomo.limits.torque_limits(actuation)
    costs.add("torque_limits", residual, 1e1, activation)       # |τ| ≤ effort limit
    model.set_control_bounds(*locomo.limits.torque_bounds(actuation))  # or hard bounds (Box-FDDP)

The state residual is ``r = x ⊖ state.zero()`` (neutral configuration, zero velocity): for revolute and
prismatic joints its entries are the joint positions themselves, so the bounds are the URDF limits; the
free flyer (and continuous joints) are left unbounded.
"""
from __future__ import annotations

import numpy as np

from . import _core

__all__ = ["state_bounds", "state_limits", "torque_bounds", "torque_limits"]


def state_bounds(state, position_margin: float = 0.0, velocity_scale: float = 1.0):
    """(lb, ub) of size ndx on ``x ⊖ state.zero()``: joint position limits shrunk by ``position_margin``
    (rad or m, each side), then ± ``velocity_scale`` × the velocity limits. Unbounded entries are ±inf."""
    if position_margin < 0 or not 0 < velocity_scale:
        raise ValueError("position_margin must be ≥ 0 and velocity_scale > 0")
    lb, ub = (np.array(b, dtype=float) for b in _core.state_limit_bounds(state))
    nv = state.nv
    finite = np.isfinite(lb[:nv]) & np.isfinite(ub[:nv])
    if np.any(ub[:nv][finite] - lb[:nv][finite] < 2 * position_margin):
        raise ValueError(f"position_margin {position_margin} is larger than half a joint range")
    lb[:nv] += position_margin
    ub[:nv] -= position_margin
    lb[nv:] *= velocity_scale
    ub[nv:] *= velocity_scale
    return lb, ub


def state_limits(state, nu: int, position_margin: float = 0.0, velocity_scale: float = 1.0):
    """(ResidualState(state, state.zero(), nu), ActivationQuadraticBarrier(lb, ub)) for
    :meth:`CostSum.add`, with (lb, ub) from :func:`state_bounds`."""
    lb, ub = state_bounds(state, position_margin, velocity_scale)
    return _core.ResidualState(state, state.zero(), nu), _core.ActivationQuadraticBarrier(lb, ub)


def torque_bounds(actuation, scale: float = 1.0):
    """(lb, ub) on the controls u from the robot's effort limits through τ = S u: a control driving one
    joint alone (one nonzero entry s in its column of S) gets ± scale · effort / |s|, others ±inf."""
    if not scale > 0:
        raise ValueError("scale must be > 0")
    S = np.asarray(actuation.selection)
    effort = np.asarray(actuation.state.robot.effort_limit, dtype=float)
    ub = np.full(S.shape[1], np.inf)
    for i in range(S.shape[1]):
        rows = np.flatnonzero(S[:, i])
        if len(rows) == 1 and np.isfinite(effort[rows[0]]) and 0 < effort[rows[0]] < 1e10:
            ub[i] = scale * effort[rows[0]] / abs(S[rows[0], i])
    return -ub, ub


def torque_limits(actuation, scale: float = 1.0):
    """(ResidualControl(state, 0), ActivationQuadraticBarrier(lb, ub)) with (lb, ub) from
    :func:`torque_bounds`."""
    lb, ub = torque_bounds(actuation, scale)
    return (_core.ResidualControl(actuation.state, np.zeros(actuation.nu)),
            _core.ActivationQuadraticBarrier(lb, ub))
