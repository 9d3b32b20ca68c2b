"""The workspace contract (docs/architecture.md, "Workspace"): a problem owns one workspace per thread
and binds the running thread's one to each node for one call; a node's calcDiff needs nothing its calc
left there. (tests/cpp/test_workspace.cpp checks a calcDiff in a poisoned, reused workspace against finite
differences; test_reliability.py runs the multibody finite-difference tests with poisoned workspaces.)"""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import locomo
from locomo import robots

from test_solvers import cartpole_problem, lqr_problem


def contact_problem(T=6):
    state = locomo.StateMultibody(robots.load("anymal"))
    actuation = locomo.Actuation.floating_base(state)
    nu = actuation.nu
    contacts = locomo.ContactSet(state, nu)
    for foot in ("LF_FOOT", "RH_FOOT"):
        contacts.add(foot, locomo.ContactModel3D(state, foot, np.zeros(3), [0.0, 50.0], nu))
    costs = locomo.CostSum(state, nu)
    costs.add("foot", locomo.ResidualFramePlacement(state, "RF_FOOT", np.eye(4), nu), 1.0)
    costs.add("com", locomo.ResidualCoMPosition(state, np.array([0.1, 0.0, 0.4]), nu), 1.0)
    costs.add("control", locomo.ResidualControl(state, np.zeros(nu)), 1e-3)
    model = locomo.IntegratedActionModelEuler(
        locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts, costs), 1e-2)
    return locomo.ShootingProblem(state.rand(3), [model] * T, model), state, nu


def test_a_problem_holds_one_workspace_per_thread():
    problem, _, _ = contact_problem()
    assert problem.workspace_count == 1
    problem.nthreads = 4
    assert problem.workspace_count == 4
    problem.nthreads = 2
    assert problem.workspace_count == 2
    # states without a workspace (Euclidean toy models) get none, whatever the thread count
    for plain in (lqr_problem(), cartpole_problem(T=5)):
        plain.nthreads = 3
        assert plain.workspace_count == 0


def test_a_nodes_calcdiff_in_its_own_workspace_after_a_calc_in_the_problems():
    """problem.calc computes node t in the problem's workspace; model.calcDiff on the same data alone
    computes in the data's own one: the derivatives of problem.calcDiff all the same."""
    problem, state, nu = contact_problem()
    xs = [state.rand(10 + t) for t in range(problem.T + 1)]
    us = [np.random.default_rng(t).standard_normal(nu) for t in range(problem.T)]
    problem.calc(xs, us)
    problem.calcDiff(xs, us)
    expected = [(d.Fx.copy(), d.Fu.copy(), d.Lx.copy(), d.Lxx.copy()) for d in problem.running_datas]
    problem.calc(xs, us)
    for t, (model, data) in enumerate(zip(problem.running_models, problem.running_datas)):
        model.calcDiff(data, xs[t], us[t])
        for got, want in zip((data.Fx, data.Fu, data.Lx, data.Lxx), expected[t]):
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


SOLVE = textwrap.dedent("""
    import sys, locomo
    from locomo import scenarios
    sc = scenarios.build("anymal_trot")
    sc.problem.nthreads = int(sys.argv[1])
    s = locomo.SolverFDDP(sc.problem)
    s.solve(sc.init_xs, sc.init_us, 4)
    print("RESULT", s.iter, repr(s.cost), s.status)
""")


def solve_in_child(nthreads, poison):
    env = dict(os.environ, LOCOMO_POISON_WORKSPACE="1" if poison else "0", OMP_NUM_THREADS="2")
    out = subprocess.run([sys.executable, "-c", SOLVE, str(nthreads)], capture_output=True, text=True, env=env,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT")][-1].split()
    return int(line[1]), float(line[2])


@pytest.mark.parametrize("nthreads", [1, 2])
def test_poisoned_workspaces_change_no_solve(nthreads):
    """Poisoned at every node's calc and calcDiff — also in the pipelined backward pass, where a node is
    differentiated on another thread than the one that ran its calc — the workspaces change nothing: a
    stale read would give NaN (status non_finite) or another cost."""
    iterations, cost = solve_in_child(nthreads, poison=True)
    ref_iterations, ref_cost = solve_in_child(1, poison=False)
    assert iterations == ref_iterations == 4
    assert cost == pytest.approx(ref_cost, rel=1e-9)
