"""locomo: optimal control for legged locomotion.

The C++ core (action models, contact dynamics, DDP-family solvers) is exposed from ``locomo._core``;
everything is re-exported here, so ``locomo.SolverFDDP`` etc. work directly.
"""
from . import _core
from ._core import *  # noqa: F401,F403

from . import limits, robots  # noqa: E402,F401  (locomo.robots.load, locomo.limits.state_limits)

__version__ = "0.1.0"
