"""ADMM between the centroidal plan and the whole body (locomo.admm, locomo.tracking; docs/admm.md):
the residuals decrease, ADMM beats the one-way pipeline, bad arguments, the CLI's files. Short
horizons: one 40-cm step of talos_legs (25 knots of 0.03 s)."""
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
    return admm.solve(short_walk(), iterations=5, whole_body_iter=50)


def test_levels_share_the_grid():
    lv = short_walk()
    assert lv.centroidal.T == 25 and lv.whole_body.T == 25
    assert lv.whole_body.problem.T == 26          # one touchdown impulse node
    assert len(lv.whole_body.touchdowns) == 1
    assert lv.centroidal.mass == pytest.approx(lv.whole_body.mass)
    assert np.allclose(lv.centroidal.problem.x0[:3], lv.whole_body.com0)


def test_residual_history(result):
    h = result.residual_history
    assert len(h) == 5
    for key in ("com", "momentum", "force", "dual", "centroidal_cost", "whole_body_cost", "centroidal_time",
                "whole_body_time", "centroidal_iterations", "whole_body_iterations"):
        assert all(np.isfinite(e[key]) for e in h), key
    # measured: CoM 3.45 → 1.82 mm, momentum 6.0 → 2.5 %, dual 0.036 → 0.009
    assert h[-1]["com"] < 0.7 * h[0]["com"]
    assert h[-1]["momentum"] < 0.7 * h[0]["momentum"]
    assert h[-1]["dual"] < 0.5 * h[0]["dual"]


def test_better_than_one_way(result):
    # measured: one way CoM 4.9 mm, momentum 16.5 % of its 18-kg m/s peak; ADMM (5 iterations) 1.8 mm, 2.5 %
    one, fin = result.one_way, result.final
    assert one["momentum"] > 0.10
    assert fin["com"] < 0.6 * one["com"]
    assert fin["com"] < 3e-3
    assert fin["momentum"] < 0.35 * one["momentum"]
    assert fin["momentum"] < 0.05


def test_mismatch_of_the_result_is_the_last_entry(result):
    assert result.final["com"] == pytest.approx(result.residual_history[-1]["com"])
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
    assert main(["admm", "talos_legs_walk_40cm", "--iterations", "2", "--whole-body-iter", "10",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "com mm" in out and "one way:" in out
    summary = json.loads((tmp_path / "admm_talos_legs_walk_40cm.json").read_text())
    assert len(summary["residual_history"]) == 2
    assert {"com", "momentum", "force", "dual"} <= set(summary["residual_history"][0])
    data = np.load(tmp_path / "admm_talos_legs_walk_40cm.npz", allow_pickle=False)
    assert data["com_centroidal"].shape == data["com_whole_body"].shape
    assert (tmp_path / "admm_talos_legs_walk_40cm_residuals.png").stat().st_size > 1000
    assert (tmp_path / "admm_talos_legs_walk_40cm_com_xy.png").stat().st_size > 1000


@pytest.mark.parametrize("argv,message", [
    (["admm", "nope"], "unknown scenario 'nope'"),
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
    # measured (50 knots of 0.02 s, 3 iterations): one way 1.3 mm, 2.3 %; ADMM 1.5 mm, 2.2 %
    r = admm.solve("anymal_jump", iterations=3)
    assert r.levels.whole_body.dim == 3
    assert all(len(f) in (0, 12) for f in r.phi_l.forces)
    assert max(np.max(r.phi_c.com[:, 2]) - r.phi_c.com[0, 2], 0) > 0.05   # it does leave the ground
    assert r.final["com"] < 4e-3 and r.final["momentum"] < 0.04
    assert r.final["momentum"] <= 1.05 * r.one_way["momentum"]
