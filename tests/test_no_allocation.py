"""Solvers and problems allocate no heap memory during solve() after set-up: the solve runs in a
subprocess with an allocation counter preloaded (it counts malloc & co. on every thread)."""
import os
import subprocess
import sys
import textwrap

import pytest

import locomo

COUNTER = os.path.join(os.path.dirname(locomo._core.__file__), "liblocomo_alloc_counter.so")

SCRIPT = textwrap.dedent(
    """
    import numpy as np, locomo, sys
    sys.path.insert(0, {tests!r})
    from test_solvers import cartpole_problem, lqr_problem, unicycle_problem
    problems = {{"lqr": lqr_problem, "unicycle": unicycle_problem, "cartpole": cartpole_problem,
                "cartpole-rk4": lambda: cartpole_problem(integrator=locomo.IntegratedActionModelRK4)}}
    solvers = {{"ddp": locomo.SolverDDP, "fddp": locomo.SolverFDDP, "box-fddp": locomo.SolverBoxFDDP,
               "box-ddp": locomo.SolverBoxDDP}}
    problem = problems[sys.argv[1]]()
    if sys.argv[3] == "bounded":
        for m in problem.running_models:
            m.set_control_bounds(-0.5 * np.ones(m.nu), 0.5 * np.ones(m.nu))
    problem.nthreads = int(sys.argv[4])
    solver = solvers[sys.argv[2]](problem)
    state = problem.running_models[0].state
    xs = [problem.x0] + [state.rand() for _ in range(problem.T)]
    us = [np.zeros(m.nu) for m in problem.running_models]
    solver.solve(xs, us, 20)  # set-up: first solve may size buffers
    print(solver._count_solve_allocations(xs, us, 20))
    """
)


@pytest.mark.skipif(not os.path.exists(COUNTER), reason="allocation counter library not built")
@pytest.mark.parametrize("problem", ["lqr", "unicycle", "cartpole", "cartpole-rk4"])
@pytest.mark.parametrize("solver,bounds", [("ddp", "free"), ("fddp", "free"), ("box-fddp", "bounded"), ("box-ddp", "bounded")])
@pytest.mark.parametrize("threads", [1, 2])
def test_solve_does_not_allocate(problem, solver, bounds, threads):
    env = dict(os.environ, LD_PRELOAD=COUNTER)
    script = SCRIPT.format(tests=os.path.dirname(__file__))
    out = subprocess.run([sys.executable, "-c", script, problem, solver, bounds, str(threads)], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    count = int(out.stdout.strip().splitlines()[-1])
    assert count == 0, f"{count} heap allocations during solve()"


@pytest.mark.skipif(not os.path.exists(COUNTER), reason="allocation counter library not built")
def test_counter_detects_allocations():
    """The counter itself works: the KKT solver (documented to allocate) is seen allocating."""
    script = textwrap.dedent(
        """
        import numpy as np, locomo
        m = locomo.ActionModelLQR.random(4, 2)
        p = locomo.ShootingProblem(np.ones(4), [m] * 10, m)
        s = locomo.SolverKKT(p)
        s.solve([], [], 3)
        print(s._count_solve_allocations([], [], 3))
        """
    )
    env = dict(os.environ, LD_PRELOAD=COUNTER)
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.strip().splitlines()[-1]) > 0


LEGGED_SCRIPT = textwrap.dedent(
    """
    import sys, locomo
    from locomo import scenarios
    constrained = len(sys.argv) > 3
    sc = scenarios.build(sys.argv[1], knots=5, constrained=constrained)
    sc.problem.nthreads = int(sys.argv[2])
    solver = (locomo.SolverCSQP if constrained else locomo.SolverFDDP)(sc.problem)
    solver.solve(sc.init_xs, sc.init_us, 3)  # set-up
    print(solver._count_solve_allocations(sc.init_xs, sc.init_us, 3))
    """
)


@pytest.mark.skipif(not os.path.exists(COUNTER), reason="allocation counter library not built")
@pytest.mark.parametrize("name, threads", [("anymal_trot", 1), ("anymal_trot", 2), ("talos_walk", 2)])
def test_legged_solve_does_not_allocate(name, threads):
    """The structured Riccati path, and its OpenMP sections on large nodes at 2 threads, allocate nothing."""
    out = subprocess.run([sys.executable, "-c", LEGGED_SCRIPT, name, str(threads)],
                         env=dict(os.environ, LD_PRELOAD=COUNTER), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    count = int(out.stdout.strip().splitlines()[-1])
    assert count == 0, f"{count} heap allocations during solve()"


@pytest.mark.skipif(not os.path.exists(COUNTER), reason="allocation counter library not built")
@pytest.mark.parametrize("name, threads", [("anymal_jump", 1), ("talos_legs_walk", 2)])
def test_constrained_solve_does_not_allocate(name, threads):
    """SolverCSQP on hard torque limits, friction cones (forces and impulses), CoP and joint limits."""
    out = subprocess.run([sys.executable, "-c", LEGGED_SCRIPT, name, str(threads), "constrained"],
                         env=dict(os.environ, LD_PRELOAD=COUNTER), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    count = int(out.stdout.strip().splitlines()[-1])
    assert count == 0, f"{count} heap allocations during solve()"


@pytest.mark.skipif(not os.path.exists(COUNTER), reason="allocation counter library not built")
@pytest.mark.parametrize("threads", [1, 2])
def test_receding_horizon_does_not_allocate(threads):
    """100 MPC-style steps: circular_append of the next model of a cycle (node 0's data is reused), the
    shifted warm start, x0 set, a 3-iteration solve: no heap allocation."""
    script = textwrap.dedent(
        """
        import numpy as np, locomo
        cp = locomo.DifferentialActionModelCartpole.with_default_costs(np.array([0.0, np.pi, 0.0, 0.0]), False)
        cycle = [locomo.IntegratedActionModelRK4(cp, 0.03) for _ in range(3)]
        p = locomo.ShootingProblem(np.zeros(4), cycle * 20, cycle[0])
        p.nthreads = {threads}
        s = locomo.SolverFDDP(p)
        s.solve(max_iter=30)
        s._count_receding_horizon_allocations(cycle, 3, 3)  # set-up: sizes settle
        print(s._count_receding_horizon_allocations(cycle, 100, 3))
        """
    ).format(threads=threads)
    env = dict(os.environ, LD_PRELOAD=COUNTER)
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    count = int(out.stdout.strip().splitlines()[-1])
    assert count == 0, f"{count} heap allocations over 100 receding-horizon steps"
