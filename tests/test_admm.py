"""ADMM between the centroidal plan and the whole body (locomo.admm, locomo.tracking; docs/admm.md):
the residuals decrease, ADMM beats the one-way pipeline, the centroidal model with the whole body's
discretization defects, the constrained final motion (SolverCSQP), bad arguments, the CLI's files.
Short horizons: one 40-cm step of talos_legs (25 knots of 0.03 s)."""
import json

import numpy as np
import pytest

from locomo import admm, tracking
from locomo.cli import main


def short_walk(with_feasibility=True):
    seq = tracking.walk_sequence(steps=1, start=0.15, single=0.3, end=0.3)
    return tracking.build_levels(seq, "talos_legs", 0.03, with_feasibility, 0.08)


@pytest.fixture(scope="module")
def result():
    """5 iterations, then 2 with the constrained whole body (result.unconstrained: the 5th iteration's)."""
    return admm.solve(short_walk(), iterations=5, whole_body_iter=50, constrained=True, constrained_iterations=2)


def test_levels_share_the_grid():
    lv = short_walk()
    assert lv.centroidal.T == 25 and lv.whole_body.T == 25
    assert lv.whole_body.problem.T == 26          # one touchdown impulse node
    assert len(lv.whole_body.touchdowns) == 1
    assert lv.centroidal.mass == pytest.approx(lv.whole_body.mass)
    assert np.allclose(lv.centroidal.problem.x0[:3], lv.whole_body.com0)


def test_residual_history(result):
    assert [e["constrained"] for e in result.residual_history] == [False] * 5 + [True] * 2
    h = result.residual_history[:5]
    for key in ("com", "momentum", "force", "dual", "centroidal_cost", "whole_body_cost", "centroidal_time",
                "whole_body_time", "centroidal_iterations", "whole_body_iterations"):
        assert all(np.isfinite(e[key]) for e in h), key
    # measured: CoM 1.35 → 0.51 → 0.24 → 0.15 → 0.11 mm, momentum 7.0 → 2.9 → 1.65 → 1.03 → 0.67 %,
    # dual 0.016 → 0.0026 (without the defects: 3.45 → 1.82 mm, 6.0 → 2.5 %)
    for a, b in zip(h, h[1:]):
        assert b["com"] < a["com"] and b["momentum"] < a["momentum"] and b["dual"] < a["dual"]
    assert h[-1]["com"] < 0.2 * h[0]["com"]
    assert h[-1]["momentum"] < 0.2 * h[0]["momentum"]
    assert h[-1]["dual"] < 0.3 * h[0]["dual"]


def test_better_than_one_way(result):
    # measured: one way CoM 4.6 mm, momentum 16.6 % of its 18-kg m/s peak; ADMM (5 iterations) 0.11 mm,
    # 0.67 % (without the defects 1.8 mm, 2.5 %)
    one, fin = result.one_way, result.unconstrained
    assert one["momentum"] > 0.10
    assert fin["com"] < 0.1 * one["com"]
    assert fin["com"] < 5e-4
    assert fin["momentum"] < 0.1 * one["momentum"]
    assert fin["momentum"] < 0.015


def test_defects_make_a_whole_body_motion_a_centroidal_one(result):
    """With the defects (e, δ) of a whole-body motion Φ_l, the centroidal model rolled out with Φ_l's
    contact wrenches reproduces Φ_l: its states plus the offsets (E, D) are Φ_l's CoM and momentum."""
    ce, phi_l = result.levels.centroidal, result.phi_l
    saved = ce.offset
    try:
        e, delta, _, _ = ce.defects(phi_l)
        # the plain model cannot: measured up to 0.68 mm per knot, 1.2 kg m/s and 0.25 kg m²/s (E up to 6.9 mm)
        assert np.max(np.abs(e)) > 1e-4 and np.max(np.abs(delta)) > 0.5
        ce.set_defects(phi_l)
        xs = np.array(ce.problem.rollout([np.asarray(f) for f in phi_l.forces]))
        assert np.allclose(xs[:, :3] + ce.offset.com, phi_l.com, rtol=0, atol=1e-12)
        h = np.c_[ce.mass * xs[:, 3:6], xs[:, 6:]] + ce.offset.momentum
        assert np.allclose(h, phi_l.momentum, rtol=0, atol=1e-10)
        ce.set_defects(None)
        xs = np.array(ce.problem.rollout([np.asarray(f) for f in phi_l.forces]))
        assert np.max(np.abs(xs[:, :3] - phi_l.com)) > 1e-3
    finally:
        ce.offset = saved


def test_constrained_final_motion(result):
    """Two last iterations with the whole body under the gait builders' hard constraints (SolverCSQP from
    the FDDP solution): dynamics, torque limits, exact friction cones, CoP in the soles; on the plan."""
    c = result.constrained
    assert c["status"] == "converged"
    assert c["gaps"] <= 1e-8
    assert c["max_torque_ratio"] <= 1 + 1e-6
    assert c["max_friction_excess"] <= 1e-5
    assert c["max_cop_ratio"] <= 1 + 1e-6
    # the FDDP solution leaves the friction cones (measured ratio 3.7, 0.53 N); the constrained one is on them
    assert result.unconstrained["limits"]["max_friction_ratio"] > 1.0
    assert c["max_friction_ratio"] <= 1 + 1e-6
    # measured: CoM 0.53 → 0.11 mm, momentum 0.89 → 0.33 % from the plan (FDDP's 0.11 mm, 0.67 %), CSQP
    # 20 and 39 iterations, gaps 8e-13, friction excess 3e-8 N
    assert result.final["com"] < 1e-3 and result.final["momentum"] < 0.01
    assert result.levels.whole_body.problem.terminal_model.constraints is not None


def test_mismatch_of_the_result_is_the_last_entry(result):
    assert result.final["com"] == pytest.approx(result.residual_history[-1]["com"])
    assert result.unconstrained["com"] == pytest.approx(result.residual_history[4]["com"])
    xs_c, us_c = result.centroidal
    xs_l, _ = result.whole_body
    assert len(xs_c) == 26 and len(us_c) == 25 and len(xs_l) == 27


@pytest.mark.parametrize("kwargs,message", [
    (dict(iterations=0), "iterations must be an integer"),
    (dict(iterations=2.5), "iterations must be an integer"),
    (dict(whole_body_iter=0), "whole_body_iter must be an integer"),
    (dict(dual_init="zero"), "dual_init must be one of"),
    (dict(rho=tracking.Penalties(com=-1.0)), "penalty com must be > 0"),
    (dict(rho=tracking.Penalties(force=float("nan"))), "penalty force must be > 0"),
    (dict(rho=(1, 1e-2, 1e-4)), "rho must be a locomo.tracking.Penalties"),
    (dict(tolerance=(1e-3, 0.0, 1.0)), "tolerance must be"),
    (dict(whole_body_stop=0.0), "whole_body_stop must be > 0"),
    (dict(whole_body_stop=float("inf")), "whole_body_stop must be > 0"),
    (dict(constrained="yes"), "constrained must be True or False"),
    (dict(defect_correction=1), "defect_correction must be True or False"),
    (dict(constrained_iter=0), "constrained_iter must be an integer"),
    (dict(constrained_iterations=0), "constrained_iterations must be an integer"),
])
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        admm.solve(short_walk(False), **kwargs)


def test_bad_scenario_and_levels():
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        admm.solve("nope")
    with pytest.raises(TypeError, match="levels must be"):
        admm.solve(42)
    with pytest.raises(ValueError, match="dt must be > 0"):
        tracking.build_levels(tracking.walk_sequence(steps=1), "talos_legs", -0.03)
    with pytest.raises(ValueError, match="has contacts on anymal's feet"):
        tracking.build_levels(tracking.walk_sequence(steps=1), "anymal", 0.03)


def test_cli_writes_residual_history(tmp_path, capsys):
    assert main(["admm", "anymal_jump", "--iterations", "2", "--whole-body-iter", "10",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "com mm" in out and "one way:" in out
    summary = json.loads((tmp_path / "admm_anymal_jump.json").read_text())
    assert len(summary["residual_history"]) == 2
    assert {"com", "momentum", "force", "dual"} <= set(summary["residual_history"][0])
    data = np.load(tmp_path / "admm_anymal_jump.npz", allow_pickle=False)
    assert data["com_centroidal"].shape == data["com_whole_body"].shape
    assert len(data["admm_dual_residual"]) == 2
    assert (tmp_path / "admm_anymal_jump_residuals.png").stat().st_size > 1000
    assert (tmp_path / "admm_anymal_jump_com_xy.png").stat().st_size > 1000


def test_cli_constrained_writes_both_levels(tmp_path):
    """`locomo admm --constrained`: the final motion's limits and gaps in the JSON, both levels in the
    viewer's schema (kind `admm`, like `locomo solve --whole-body`)."""
    from locomo import viz
    assert main(["admm", "anymal_jump", "--iterations", "2", "--constrained", "--no-plots", "--out",
                 str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "admm_anymal_jump.json").read_text())
    c = summary["constrained"]
    # measured: converged in 25 iterations, gaps 4e-10, |τ|/limit 0.474, friction excess 8.7e-8 N (0.048 N
    # before); the mismatch from the plan 0.2 mm, 0.26 %
    assert c["status"] == "converged" and c["gaps"] <= 1e-8
    assert c["max_torque_ratio"] <= 1 + 1e-6 and c["max_friction_excess"] <= 1e-5
    assert summary["unconstrained_final"]["max_friction_excess"] > 1e-3
    assert summary["final"]["com_m"] < 2e-3 and summary["final"]["momentum_rel"] < 0.02
    motion = viz.load_motion(tmp_path / "admm_anymal_jump.npz")
    assert motion.kind == "admm" and [lv.kind for lv in motion.levels] == ["whole_body", "centroidal"]
    assert motion.levels[0].time[-1] == pytest.approx(motion.levels[1].time[-1])


@pytest.mark.parametrize("argv,message", [
    (["admm", "nope"], "unknown scenario 'nope'"),
    (["admm", "anymal_jump", "--constrained-iter", "0"], "--constrained-iter must be in"),
    (["admm", "talos_jump_forward", "--iterations", "0"], "--iterations must be in"),
    (["admm", "talos_jump_forward", "--rho-c", "-1"], "--rho-c must be > 0"),
    (["admm", "talos_jump_forward", "--rho-m", "nan"], "--rho-m must be > 0"),
    (["admm", "talos_jump_forward", "--whole-body-stop", "-1"], "--whole-body-stop must be > 0"),
])
def test_cli_bad_input(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_anymal_jump_point_contacts():
    # measured (50 knots of 0.02 s, 3 iterations): one way 1.3 mm, 2.3 %; ADMM 0.004 mm, 0.004 % (without
    # the defects 1.5 mm, 2.2 %)
    r = admm.solve("anymal_jump", iterations=3)
    assert r.levels.whole_body.dim == 3
    assert all(len(f) in (0, 12) for f in r.phi_l.forces)
    assert max(np.max(r.phi_c.com[:, 2]) - r.phi_c.com[0, 2], 0) > 0.05   # it does leave the ground
    assert r.one_way["momentum"] > 0.015
    assert r.final["com"] < 1e-4 and r.final["momentum"] < 1e-3


def test_jump_needs_the_whole_body_discretization():
    """A 0.3-s push-off, 0.3-s flight, 0.3-s landing jump (30 knots of 0.03 s): with the plain centroidal
    model the mismatch stalls (its consensus set is empty: the push-off's defects reach ~19 kg m/s per
    knot); with the whole body's defects it decreases at every iteration."""
    seq = tracking.jump_sequence(ground=0.3, flight=0.3, landed=0.3)
    runs = {dc: admm.solve(tracking.build_levels(seq, "talos_legs", 0.03, True, 0.05), iterations=3,
                           whole_body_iter=40, defect_correction=dc) for dc in (True, False)}
    fixed, plain = runs[True].residual_history, runs[False].residual_history
    # measured (3 iterations, 40 FDDP iterations each): one way 155 mm, 34.6 %; with the defects
    # CoM 58 → 25 → 12 mm, momentum 9.7 → 4.3 → 2.1 %; plain model 73 → 48 mm, 17.5 → 10.5 %
    for a, b in zip(fixed, fixed[1:]):
        assert b["com"] < 0.7 * a["com"] and b["momentum"] < 0.7 * a["momentum"]
    assert runs[True].one_way["com"] > 0.1
    assert fixed[-1]["com"] < 0.5 * plain[-1]["com"] and fixed[-1]["momentum"] < 0.5 * plain[-1]["momentum"]
    assert fixed[-1]["com"] < 0.025 and fixed[-1]["momentum"] < 0.04
