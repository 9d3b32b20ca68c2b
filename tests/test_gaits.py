"""Legged scenarios: each converges within its budget, contact feet stay still, swing feet reach their
targets; the problems equal Crocoddyl's (same converged cost); terminal nodes are differentiated right."""
import numpy as np
import pytest

import locomo
from locomo import scenarios
from locomo.scenarios import legged
from fd import check_terminal

SCENARIOS = list(legged.SCENARIOS)


def solve(name):
    sc = scenarios.build(name)
    solver = locomo.SolverFDDP(sc.problem)
    solver.solve(sc.init_xs, sc.init_us, sc.max_iter)
    return sc, solver


@pytest.fixture(scope="module")
def solved():
    return {name: solve(name) for name in SCENARIOS}


def feet_of(model):
    """(support feet, swing targets) of a node, read from its contact set and foot-tracking costs."""
    if isinstance(model, locomo.ActionModelImpulseFwdDynamics):
        costs = model.costs
        support = [model.impulses[n].frame_name for n in model.impulses.active_names]
    else:
        dam = model.differential
        costs = dam.costs
        support = [dam.contacts[n].frame_name for n in dam.contacts.active_names]
    targets = {}
    for name in costs.names:
        if name.endswith("_footTrack"):
            residual = costs[name].residual
            ref = np.asarray(residual.reference)
            targets[name[: -len("_footTrack")]] = ref[:3, 3] if ref.ndim == 2 else ref
    return support, targets


@pytest.mark.parametrize("name", SCENARIOS)
def test_scenario_converges(solved, name):
    sc, solver = solved[name]
    assert solver.status == "converged", (name, solver.status_message, solver.iter)
    assert solver.iter <= sc.max_iter
    assert solver.gap_norm < 1e-9
    assert np.isfinite(solver.cost) and solver.cost > 0


@pytest.mark.parametrize("name", SCENARIOS)
def test_contact_feet_still_and_swing_feet_on_target(solved, name):
    """While a foot is in contact it stays where the contact began (position drift) and moves slowly
    (the constraint is on the acceleration, with Baumgarte damping, so Euler steps leave a small
    velocity); at touchdown the landing feet reach their targets and stop."""
    sc, solver = solved[name]
    problem = sc.problem
    state = problem.running_models[0].state
    evaluators = {}

    def foot(name_, x, kind):
        if (name_, kind) not in evaluators:
            residual = (locomo.ResidualFrameTranslation(state, name_, np.zeros(3), 0) if kind == "p" else
                        locomo.ResidualFrameVelocity(state, name_, np.zeros(6), "world_aligned", 0))
            evaluators[name_, kind] = locomo.ResidualEvaluator(residual)
        return evaluators[name_, kind].calc(x).r.copy()

    anchored = {}  # foot → position where its current contact began
    drift, speeds, target_error, landing_speed = 0.0, [], 0.0, 0.0
    for i, model in enumerate(problem.running_models):
        support, targets = feet_of(model)
        if isinstance(model, locomo.ActionModelImpulseFwdDynamics):
            x = solver.xs[i + 1]  # post-impact state
            for f, target in targets.items():
                target_error = max(target_error, np.linalg.norm(foot(f, x, "p") - target))
            for f in support:
                landing_speed = max(landing_speed, np.linalg.norm(foot(f, x, "v")[:3]))
            continue
        for f in list(anchored):
            if f not in support:
                del anchored[f]  # lift-off
        for f in support:
            p = foot(f, solver.xs[i + 1], "p")
            anchored.setdefault(f, foot(f, solver.xs[i], "p"))
            drift = max(drift, np.linalg.norm(p - anchored[f]))
            speeds.append(np.linalg.norm(foot(f, solver.xs[i], "v")[:3]))
    # kp = 0 (Crocoddyl's gains): nothing pulls a drifting foot back; the 30 ms take-off of the biped
    # jump drifts most (1.4 cm), walks and trots below 4 mm
    assert drift < 2e-2, f"{name}: a contact foot drifts {drift:.3g} m during its contact"
    assert np.median(speeds) < 2e-2, f"{name}: contact feet move at {np.median(speeds):.3g} m/s (median)"
    assert landing_speed < 1e-9, f"{name}: a landing foot still moves at {landing_speed:.3g} m/s after impact"
    assert target_error < 1e-2, f"{name}: a landing foot misses its target by {target_error:.3g} m"


def test_walk_moves_forward(solved):
    sc, solver = solved["anymal_walk"]
    start, end = solver.xs[0][:3], solver.xs[-1][:3]
    # right feet take half steps (0.125 m), left feet full ones (0.25 m): the CoM target ends 0.1875 m ahead
    assert end[0] - start[0] == pytest.approx(0.1875, abs=0.03)
    assert abs(end[1] - start[1]) < 0.02


def test_terminal_contact_node_derivatives():
    sc = scenarios.build("anymal_trot")
    terminal = sc.problem.terminal_model
    x = terminal.state.rand()
    assert check_terminal(terminal, x)["Lx"] < 1e-6


def test_same_converged_cost_as_crocoddyl():
    crocoddyl = pytest.importorskip("crocoddyl", reason="crocoddyl (pin==4.0.0) not installed")
    import sys, os
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "bench"))
    from vs_crocoddyl import crocoddyl_problem

    c_problem, x0 = crocoddyl_problem(crocoddyl, "anymal_trot")
    l_problem = legged.build_legged("anymal_trot").problem
    xs = [x0] * (c_problem.T + 1)
    us = list(c_problem.quasiStatic([x0] * c_problem.T))
    cs = crocoddyl.SolverFDDP(c_problem)
    cs.solve(xs, us, 100, False)
    ls = locomo.SolverFDDP(l_problem)
    assert ls.solve(xs, us, 100)
    assert ls.cost == pytest.approx(cs.cost, rel=1e-6)
    # the feedback gains in Crocoddyl's convention (u = u* − K (x ⊖ x*)): the same K at the optimum
    checked = 0
    for t in range(0, c_problem.T, 7):
        K_c = np.array(cs.K[t])
        assert np.shape(ls.K[t]) == K_c.shape
        if K_c.size == 0:
            continue
        checked += 1
        np.testing.assert_allclose(ls.K[t], K_c, rtol=0, atol=1e-4 * np.abs(K_c).max())
        np.testing.assert_allclose(ls.policy(t, xs[0]), cs.us[t] - K_c @ l_problem.running_models[t].state.diff(
            cs.xs[t], xs[0]), rtol=0, atol=1e-4 * np.abs(K_c).max())
    assert checked >= 5


@pytest.mark.parametrize("argv,message", [
    (["solve", "anymal_walk", "--dt", "-0.01"], "dt must be > 0"),
    (["solve", "anymal_trot", "--knots", "0"], "knots must be > 0, got 0"),
    (["solve", "anymal_trot", "--dt", "1e6"], "--dt must be in [0.0, 10.0]"),
    (["solve", "anymal_jmp"], "unknown scenario 'anymal_jmp'; closest: anymal_jump"),
])
def test_bad_legged_cli_input(argv, message, capsys):
    from locomo.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
