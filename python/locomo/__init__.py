"""locomo: optimal control for legged locomotion.

The C++ core (action models, contact dynamics, DDP-family solvers) is exposed from ``locomo._core``;
everything is re-exported here, so ``locomo.SolverFDDP`` etc. work directly.
"""
from ._build_config import SIMD  # the instruction set the C++ core was built for: "avx2" or "baseline"


def _cpu_flags():
    """The CPU's feature flags (Linux), or None where they can't be read."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return None


def _check_cpu(simd, flags):
    """An AVX2 build on a CPU without AVX2+FMA would die of an illegal instruction: refuse it clearly."""
    if simd == "avx2" and flags is not None and not {"avx2", "fma"} <= flags:
        raise ImportError("locomo was built for AVX2+FMA, which this CPU lacks: rebuild it on this machine "
                          "(pip install . builds for the CPU it runs on) or with -Ccmake.define.LOCOMO_SIMD=baseline")


_check_cpu(SIMD, _cpu_flags())

from . import _core  # noqa: E402
from . import _arguments  # noqa: E402

_arguments.install(_core)  # clear TypeErrors naming the argument; lists accepted for arrays
from ._core import *  # noqa: E402,F401,F403

from . import limits, robots  # noqa: E402,F401  (locomo.robots.load, locomo.limits.state_limits)

__version__ = "0.1.0"
