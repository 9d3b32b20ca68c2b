"""Parity with mim-solvers' SolverCSQP on a short ANYmal trot (5 knots per step, 16 nodes) with the same
box constraints on both sides (torque limits, linearized friction cones; bench/vs_mim_solvers.py): the
same problem (initial cost, constraint rows), the same optimum, both solutions within the constraints."""
import importlib.util
import os

import numpy as np
import pytest

try:
    import crocoddyl  # noqa: F401  (before mim_solvers: it needs Crocoddyl's Boost libraries loaded)
    import mim_solvers
except ImportError:
    pytest.skip("mim_solvers (with crocoddyl) is not installed", allow_module_level=True)

BENCH = os.path.join(os.path.dirname(__file__), "..", "bench")


def _bench():
    import sys

    sys.path.insert(0, BENCH)  # vs_mim_solvers imports its neighbours (common, vs_crocoddyl)
    spec = importlib.util.spec_from_file_location("vs_mim_solvers", os.path.join(BENCH, "vs_mim_solvers.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def problems():
    bench = _bench()
    name, knots = "anymal_trot", 5
    limits = bench.Limits(name)
    scen, layout = bench.locomo_problem(name, knots, limits)
    c_problem, x0 = bench.crocoddyl_constrained(crocoddyl, name, knots, limits)
    # one thread: Crocoddyl's default (all cores) makes each of mim-solvers' ADMM iterations an OpenMP
    # region, 40× slower on a machine busy with other jobs
    scen.problem.nthreads = c_problem.nthreads = 1
    xs = [x0] * (c_problem.T + 1)
    us = list(c_problem.quasiStatic([x0] * c_problem.T))
    return bench, scen.problem, layout, c_problem, xs, us, limits


def test_same_problem(problems):
    bench, l_problem, layout, c_problem, xs, us, limits = problems
    assert l_problem.T == c_problem.T == 16
    rel_cost, rows = bench.check_same_problem(l_problem, layout, c_problem, xs, us, limits)
    assert rel_cost <= 1e-9 and rows <= 1e-8
    assert sum(r is not None for r in layout) == 14  # every contact-dynamics node constrained


def test_same_optimum_within_the_constraints(problems):
    bench, l_problem, _, c_problem, xs, us, _ = problems
    ls = bench.make_locomo(l_problem)
    assert ls.solve(xs, us, 100, False), ls.status_message
    # mim-solvers reaches the optimum in a few iterations but its KKT residual stalls above 1e-6:
    # a fixed number of iterations, judged by the iterate
    ms = bench.make_mim(mim_solvers, c_problem)
    ms.solve(xs, us, 15, False)
    l_cost, l_viol, l_gap = bench.evaluate(l_problem, ls.xs, ls.us)
    m_cost, m_viol, m_gap = bench.evaluate(l_problem, ms.xs, ms.us)
    assert l_viol <= 1e-6 and l_gap <= 1e-6
    assert m_viol <= 1e-6 and m_gap <= 1e-6
    assert abs(l_cost - m_cost) <= 1e-4 * abs(m_cost)
    assert l_cost == pytest.approx(ls.cost, rel=1e-12)
    state = l_problem.running_models[0].state
    assert max(np.abs(state.diff(np.asarray(a), np.asarray(b))).max() for a, b in zip(ls.xs, ms.xs)) < 1e-3
    # active constraints (friction cones and torque limits), or the comparison would show little
    assert max(np.abs(y).max() for y in ls.constraint_multipliers if y.size) > 1e-2
    limit = np.concatenate([-m.u_lb for m in l_problem.running_models if m.has_control_bounds])
    torque = np.concatenate([np.abs(u) for m, u in zip(l_problem.running_models, ms.us) if m.has_control_bounds])
    assert np.max(torque / limit) > 1 - 1e-6
