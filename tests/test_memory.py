"""The huge-page hint for the node data (locomo/core/memory.hpp): used when the kernel offers transparent
huge pages on request, off with LOCOMO_HUGE_PAGES=0, and it changes no result."""
import os
import platform
import subprocess
import sys

import pytest

SCRIPT = """
import locomo
from locomo.scenarios import legged
sc = legged.build_legged("anymal_walk")
solver = locomo.SolverFDDP(sc.problem)
solver.solve(sc.init_xs, sc.init_us, 3)
huge_kb = sum(int(line.split()[1]) for line in open("/proc/self/smaps") if line.startswith("AnonHugePages:"))
print(huge_kb, repr(solver.cost))
"""


def thp_mode():
    try:
        with open("/sys/kernel/mm/transparent_hugepage/enabled") as f:
            return f.read().split("[")[1].split("]")[0]
    except (OSError, IndexError):
        return None


def kernel_collapses():
    """MADV_COLLAPSE (the pages allocated before the hint) needs Linux ≥ 6.1."""
    try:
        major, minor = (int(x) for x in platform.release().split(".")[:2])
    except ValueError:
        return False
    return (major, minor) >= (6, 1)


def run(enabled):
    env = dict(os.environ, LOCOMO_HUGE_PAGES="1" if enabled else "0", OPENBLAS_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    huge_kb, cost = out.stdout.split()
    return int(huge_kb), float(cost)


@pytest.mark.skipif(platform.system() != "Linux" or thp_mode() != "madvise" or not kernel_collapses(),
                    reason="needs Linux ≥ 6.1 with transparent huge pages on request (enabled = madvise)")
def test_node_data_gets_huge_pages_on_request():
    (huge_on, cost_on), (huge_off, cost_off) = run(True), run(False)
    assert huge_on >= 8 * 2048  # anymal_walk's 108 nodes hold ~30 MB (~70 MB with a Pinocchio Data per node)
    assert huge_off == 0
    assert cost_on == pytest.approx(cost_off, rel=1e-12)
