"""Contact sequences: validation, JSON files, the time grid, and the sequence of the whole-body gaits."""
import json
import os

import numpy as np
import pytest

import locomo
from locomo import gaits, robots
from locomo.contacts import Contact, ContactSequence, ContactSequenceError, Phase, from_gait


def placement(x=0.0, y=0.0, z=0.0, yaw=0.0):
    M = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    M[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    M[:3, 3] = [x, y, z]
    return M


def quadruped_sequence():
    feet = {"LF_FOOT": (0.3, 0.2), "RF_FOOT": (0.3, -0.2), "LH_FOOT": (-0.3, 0.2), "RH_FOOT": (-0.3, -0.2)}
    all4 = [Contact(f, placement(*xy), mu=0.7) for f, xy in feet.items()]
    return ContactSequence([Phase(0.2, all4), Phase(0.3, [all4[0], all4[3]]), Phase(0.1, [])])


@pytest.fixture(scope="module")
def anymal():
    return robots.load("anymal")


def test_knots_share_one_grid():
    seq = quadruped_sequence()
    assert seq.duration == pytest.approx(0.6)
    grid = seq.knots(0.05)
    assert len(grid.times) == 12
    np.testing.assert_allclose(grid.times, np.arange(12) * 0.05, atol=1e-12)
    np.testing.assert_array_equal(grid.phase, [0] * 4 + [1] * 6 + [2] * 2)
    assert seq.phase_at(0.0) == 0 and seq.phase_at(0.2) == 1 and seq.phase_at(0.55) == 2
    with pytest.raises(ContactSequenceError, match=r"phases\[1\].*whole number.*dt"):
        seq.knots(0.04)  # 0.3 s is not 7.5 steps
    for dt in (0.0, -0.01, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="dt must be > 0"):
            seq.knots(dt)
    with pytest.raises(ValueError, match="t must be in"):
        seq.phase_at(0.7)


def test_placement_as_matrix_or_rotation_and_translation():
    M = placement(0.1, 0.2, 0.3, yaw=0.5)
    a = Contact("LF_FOOT", M)
    b = Contact("LF_FOOT", (M[:3, :3], M[:3, 3]))
    assert a == b
    np.testing.assert_array_equal(a.position, [0.1, 0.2, 0.3])
    assert Contact("x").placement.tolist() == np.eye(4).tolist()


def test_json_round_trip(tmp_path, anymal):
    seq = ContactSequence([Phase(0.5, [Contact("left_sole_link", placement(0.0, 0.1, yaw=0.3), "6d", 0.5,
                                               (0.1, 0.05)), Contact("right_sole_link", placement(0, -0.1))])])
    path = seq.save(tmp_path / "plan.json")
    assert os.listdir(tmp_path) == ["plan.json"]  # no temporary file left
    back = ContactSequence.load(path)
    assert back == seq
    assert back[0].contact("left_sole_link").half_size == (0.1, 0.05)
    assert back[0].contact("left_sole_link").mu == 0.5
    # frames are checked against a robot when one is given
    with pytest.raises(ContactSequenceError, match=r"unknown frame 'left_sole_link' for robot 'anymal'"):
        ContactSequence.load(path, robot=anymal)
    quad = quadruped_sequence()
    quad.save(tmp_path / "quad.json")
    assert ContactSequence.load(tmp_path / "quad.json", robot=anymal) == quad


@pytest.mark.parametrize("make, message", [
    (lambda: Phase(0.0, []), "duration must be > 0"),
    (lambda: Phase(-0.1, []), "duration must be > 0"),
    (lambda: Phase(float("nan"), []), "duration must be > 0"),
    (lambda: Phase("soon", []), "duration must be a number"),
    (lambda: Phase(True, []), "duration must be a number"),
    (lambda: Contact("LF_FOOT", mu=True), "mu must be a number"),
    (lambda: Contact("LF_FOOT", ([[1, 0], [0, 1]], [0, 0, 0])), "4×4 matrix or"),
    (lambda: Contact("LF_FOOT", (np.eye(3), [0, 0])), "translation p must have 3 entries"),
    (lambda: Contact("LF_FOOT", mu=0.0), "mu must be > 0"),
    (lambda: Contact("LF_FOOT", mu=-1.0), "mu must be > 0"),
    (lambda: Contact("LF_FOOT", mu=float("inf")), "mu must be > 0"),
    (lambda: Phase(0.1, [Contact("LF_FOOT"), Contact("LF_FOOT", placement(1.0))]), "'LF_FOOT' appears twice"),
    (lambda: Contact("LF_FOOT", np.full((4, 4), np.nan)), "not finite"),
    (lambda: Contact("LF_FOOT", (np.eye(3), [0.0, 0.0, np.inf])), "not finite"),
    (lambda: Contact("LF_FOOT", 2 * np.eye(4)), "last row"),
    (lambda: Contact("LF_FOOT", np.diag([1.0, 1.0, -1.0, 1.0])), "not a rotation"),
    (lambda: Contact("LF_FOOT", np.eye(3)), "4×4"),
    (lambda: Contact("LF_FOOT", kind="2d"), "kind must be one of"),
    (lambda: Contact("LF_FOOT", kind="6d"), "half_size .* is required"),
    (lambda: Contact("LF_FOOT", kind="6d", half_size=(0.1, 0.0)), "half_size must be two finite numbers > 0"),
    (lambda: Contact("LF_FOOT", half_size=(0.1, 0.1)), "6d contacts only"),
    (lambda: Contact(""), "frame must be a non-empty string"),
    (lambda: ContactSequence([]), "at least one phase"),
    (lambda: ContactSequence([0.1]), r"phases\[0\] must be a Phase"),
])
def test_bad_sequences_are_rejected(make, message):
    with pytest.raises(ContactSequenceError, match=message):
        make()


def test_contact_sequence_error_is_a_value_error():
    assert issubclass(ContactSequenceError, ValueError)


@pytest.mark.parametrize("content, message", [
    ("{not json", "not valid JSON"),
    ("[]", "JSON object"),
    ('{"format": "other", "phases": []}', "format must be"),
    ('{"format": "locomo.contact_sequence/1", "phases": {}}', "phases must be a list"),
    ('{"format": "locomo.contact_sequence/1", "phases": [{"contacts": []}]}', r"phases\[0\] must be an object with a duration"),
    ('{"format": "locomo.contact_sequence/1", "phases": [{"duration": 0, "contacts": []}]}', r"phases\[0\].*duration must be > 0"),
    ('{"format": "locomo.contact_sequence/1", "phases": [{"duration": 1, "contacts": [{"frame": "a"}]}]}',
     r"phases\[0\]\.contacts\[0\]: missing field 'position'"),
    ('{"format": "locomo.contact_sequence/1", "phases": [{"duration": 1, "contacts": '
     '[{"frame": "a", "position": [0, 0, 0], "mu": 0}]}]}', r"phases\[0\].*mu must be > 0"),
    ('{"format": "locomo.contact_sequence/1", "phases": [{"duration": 1, "contacts": '
     '[{"frame": "a", "position": [0, 0, 0], "colour": 1}]}]}', r"unknown field"),
])
def test_bad_files_are_rejected(tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(ContactSequenceError, match=message):
        ContactSequence.load(path)


def test_missing_file():
    with pytest.raises(ContactSequenceError, match="can't read"):
        ContactSequence.load("/nonexistent/plan.json")


def test_trot_sequence_from_the_gait_builder(anymal):
    builder = gaits.QuadrupedGait(anymal)
    x0 = builder.x_default
    nodes = builder.trotting(x0, step_length=0.15, step_height=0.1, dt=1e-2, step_knots=25, support_knots=2)
    seq = from_gait(builder, nodes, [x0] * len(nodes))
    assert [ph.frames for ph in seq] == [
        ["LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"], ["LF_FOOT", "RH_FOOT"],
        ["LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"], ["RF_FOOT", "LH_FOOT"]]
    assert [ph.duration for ph in seq] == [0.02, 0.25, 0.02, 0.25]
    # one knot per running support node: the two levels share the grid
    running = [n for n in nodes[:-1] if not hasattr(n, "impulses")]
    grid = seq.knots(1e-2)
    assert len(grid.times) == len(running) == 54
    feet = builder.foot_positions(x0)
    for ph in seq:
        for c in ph.contacts:
            assert c.kind == "3d" and c.mu == 0.7
            np.testing.assert_allclose(c.position, feet[c.frame], atol=1e-12)


def test_biped_contacts_are_surfaces_and_read_from_the_states():
    robot = robots.load("talos_legs")
    builder = gaits.BipedGait(robot)
    x0 = builder.x_default
    nodes = builder.walking(x0, step_knots=4, support_knots=2)
    # a trajectory where the base moves 0.3 m forward at the knot where the right foot lands
    xs = [x0.copy() for _ in nodes]
    landing = next(i for i, n in enumerate(nodes) if hasattr(n, "impulses"))
    for x in xs[landing + 1:]:
        x[0] += 0.3
    seq = from_gait(builder, nodes, xs)
    assert [ph.frames for ph in seq] == [["right_sole_link", "left_sole_link"], ["left_sole_link"],
                                         ["right_sole_link", "left_sole_link"], ["right_sole_link"]]
    feet = builder.foot_positions(x0)
    right_after = seq[2].contact("right_sole_link")
    np.testing.assert_allclose(right_after.position, feet["right_sole_link"] + [0.3, 0, 0], atol=1e-9)
    # the left foot stays in contact from the start: it keeps its first placement
    np.testing.assert_allclose(seq[2].contact("left_sole_link").position, feet["left_sole_link"], atol=1e-12)
    for ph in seq:
        for c in ph.contacts:
            assert c.kind == "6d" and c.half_size == (0.05, 0.025)
            R = c.rotation
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    with pytest.raises(TypeError, match="builder must be a locomo.gaits builder"):
        from_gait(object(), nodes, xs)
    with pytest.raises(ValueError, match="xs must hold one state per node"):
        from_gait(builder, nodes, xs[:-1])
    bad = [x.copy() for x in xs]
    bad[3][0] = np.nan
    with pytest.raises(ValueError, match=r"xs\[3\] must be a finite state"):
        from_gait(builder, nodes, bad)


def test_jump_has_a_flight_phase(anymal):
    builder = gaits.QuadrupedGait(anymal)
    x0 = builder.x_default
    nodes = builder.jumping(x0, 0.15, [0.3, 0.0, 0.0], 1e-2, 5, 4)
    seq = from_gait(builder, nodes, [x0] * len(nodes))
    assert [len(ph.contacts) for ph in seq] == [4, 0, 4]
    assert [round(ph.duration, 12) for ph in seq] == [0.05, 0.08, 0.04]


def test_placements_of_a_solved_trot_are_where_the_feet_land(anymal):
    builder = gaits.QuadrupedGait(anymal)
    x0 = builder.x_default
    nodes = builder.trotting(x0, step_length=0.15, step_height=0.1, dt=1e-2, step_knots=10, support_knots=2)
    problem = builder.problem(x0, nodes)
    solver = locomo.SolverFDDP(problem)
    solver.solve([x0] * (problem.T + 1), problem.quasi_static([x0] * problem.T), 50)
    assert solver.status == "converged"
    seq = from_gait(builder, nodes, solver.xs)
    feet = builder.foot_positions(x0)
    # the first pair (RF, LH) makes a half step of 0.075 m, onto the touchdown node's foot targets
    # (Crocoddyl's swing profile ends 2·step_height/step_knots = 0.02 m above the start height)
    for f in ("RF_FOOT", "LH_FOOT"):
        np.testing.assert_allclose(seq[2].contact(f).position - feet[f], [0.075, 0.0, 0.02], atol=2e-3)
    for f in ("LF_FOOT", "RH_FOOT"):   # in contact since the start: they have not moved
        np.testing.assert_allclose(seq[2].contact(f).position, feet[f], atol=2e-3)
    assert len(seq.knots(1e-2).times) == sum(1 for n in nodes[:-1] if not hasattr(n, "impulses"))
