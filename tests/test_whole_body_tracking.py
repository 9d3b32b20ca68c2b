"""Whole-body tracking of a centroidal plan (thesis 6.3; issue 17 item 6; `locomo solve NAME --whole-body`):
on one stair, the whole body follows the plan made with the learned feasibility cost to a few cm and its
soles clear the stair; the plan made without it ("very long legs") it cannot follow."""
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import locomo
from locomo import tracking
from locomo.cli import main
from locomo.scenarios.centroidal import stairs_boxes, stairs_sequence

RISE, TREAD = 0.10, 0.30


def one_stair(with_feasibility):
    seq = stairs_sequence(steps=1, rise=RISE, tread=TREAD, start=1.0, end=1.0)
    levels = tracking.build_levels(seq, "talos_legs", 0.05, with_feasibility, 0.05)
    return levels, tracking.track(levels, whole_body_iter=100 if not with_feasibility else 300)


@pytest.fixture(scope="module")
def with_term():
    return one_stair(True)


def test_the_whole_body_follows_the_plan_with_the_feasibility_term(with_term):
    levels, (phi_c, phi_l, errors, timings) = with_term
    assert timings["centroidal"]["converged"] and timings["whole_body"]["converged"]
    # measured: CoM 25.5 mm, momentum 13.9 % of its peak (the touchdown impulses the centroidal model
    # does not have), force 16.3 N
    assert errors["com"] < 0.04
    assert errors["momentum"] < 0.25
    # both levels climb the stair (measured: the CoM ends 7.6 cm higher, the feasibility term keeping
    # the knees a little more bent than the final-CoM cost's target)
    for phi in (phi_c, phi_l):
        assert 0.5 * RISE < phi.com[-1, 2] - phi.com[0, 2] < 1.5 * RISE
    # the whole body's cones use the sequence's μ (0.3), not the gait builder's default
    assert levels.whole_body.builder.mu == pytest.approx(0.3)


def test_without_the_term_the_plan_cannot_be_followed(with_term):
    _, (_, _, errors_with, _) = with_term
    _, (phi_c, _, errors, _) = one_stair(False)
    # measured: 130 mm CoM error without the term, against 25.5 mm with it
    assert errors["com"] > 3 * errors_with["com"]


def terrain_height(boxes, xy):
    inside = [b for b in boxes if abs(xy[0] - b[0]) <= b[3] / 2 and abs(xy[1] - b[1]) <= b[4] / 2]
    return max((b[2] + b[5] / 2 for b in inside), default=0.0)


def test_the_swing_soles_clear_the_stair(with_term):
    """The swing arc lifts the foot above the higher tread before it moves over the edge: no corner of a
    swinging sole goes below the terrain under it. The stance soles sink a little: symplectic Euler with
    acceleration-level contacts drifts by ~½ t dt J̇v (docs/admm.md; measured 33 mm over the 1.4-s
    single support at dt = 0.05 s)."""
    levels, _ = with_term
    wb = levels.whole_body
    boxes = stairs_boxes(1, RISE, TREAD)
    half = np.array(tracking.SOLE_HALF_SIZE)
    corners = np.array([[sx * half[0], sy * half[1], 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    lowest = {"swing": np.inf, "stance": np.inf}
    for foot in wb.builder.feet:
        p_of = locomo.ResidualEvaluator(locomo.ResidualFrameTranslation(wb.state, foot, np.zeros(3), 0))
        r_of = locomo.ResidualEvaluator(locomo.ResidualFrameRotation(wb.state, foot, np.eye(3), 0))
        for t in range(wb.T):
            x = np.asarray(wb.solver.xs[wb.node_of_knot[t] + 1])  # the state the knot's node reaches
            p, R = p_of.calc(x).r.copy(), Rotation.from_rotvec(r_of.calc(x).r).as_matrix()
            role = "stance" if foot in wb.support[t] else "swing"
            for c in corners:
                w = p + R @ c
                lowest[role] = min(lowest[role], w[2] - terrain_height(boxes, w[:2]))
    assert lowest["swing"] > -0.003   # lift-off from a stance sole 2 mm deep
    assert lowest["stance"] > -0.04


def test_cli_whole_body(tmp_path, capsys):
    assert main(["solve", "talos_stairs_handrail", "--whole-body", "--out", str(tmp_path)]) == 2
    assert "no hand" in capsys.readouterr().err
    assert main(["solve", "anymal_trot", "--whole-body", "--out", str(tmp_path)]) == 2
    assert "talos_stairs" in capsys.readouterr().err
    for extra in (["--knots", "3"], ["--solver", "kkt"], ["--constrained"]):
        assert main(["solve", "talos_jump_forward", "--whole-body", *extra, "--out", str(tmp_path)]) == 2
    assert not list(tmp_path.iterdir())


def test_cli_whole_body_jump_writes_both_levels(tmp_path):
    from locomo import viz
    rc = main(["solve", "talos_jump_forward", "--whole-body", "--quiet", "--out", str(tmp_path)])
    summary = json.loads((tmp_path / "talos_jump_forward_whole_body.json").read_text())
    assert rc == (0 if summary["converged"] else 1)
    assert summary["feasibility_term"] and summary["tracking_com_error_m"] < 0.2
    motion = viz.load_motion(tmp_path / "talos_jump_forward_whole_body.npz")
    assert motion.kind == "admm" and [lv.kind for lv in motion.levels] == ["whole_body", "centroidal"]
    assert motion.levels[0].time[-1] == pytest.approx(motion.levels[1].time[-1])
