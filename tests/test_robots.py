"""Robots: every name loads with the right dimensions, reference configuration within the limits, feet on
the ground; the models equal example-robot-data's (mass, frames, armature, CoM); reduced models; errors."""
import os

import numpy as np
import pytest

import locomo
from locomo import robots

EXPECTED = {  # nq, nv, reference configuration, number of feet
    "anymal": (19, 18, "standing", 4),
    "solo12": (19, 18, "standing", 4),
    "hyq": (19, 18, "standing", 4),
    "talos": (39, 38, "half_sitting", 2),
    "talos_legs": (19, 18, "half_sitting", 2),
    "icub": (39, 38, "half_sitting", 2),
}


def test_names():
    assert robots.names() == list(EXPECTED)


@pytest.mark.parametrize("name", list(EXPECTED))
def test_load(name):
    nq, nv, reference, nfeet = EXPECTED[name]
    robot = robots.load(name)
    assert isinstance(robot, locomo.Robot)
    assert (robot.name, robot.nq, robot.nv, robot.floating_base) == (name, nq, nv, True)
    assert robots.info(name).reference == reference
    assert reference in robot.reference_configuration_names
    q0 = robot.reference_configuration(reference)
    assert q0.shape == (nq,)
    assert np.linalg.norm(q0[3:7]) == pytest.approx(1.0, abs=1e-12)  # base quaternion
    lo, hi = robot.lower_position_limit, robot.upper_position_limit
    assert np.all(q0[7:] >= lo[7:]) and np.all(q0[7:] <= hi[7:]), "reference outside the joint limits"
    assert np.all(robot.effort_limit[6:] > 0) and np.all(robot.velocity_limit[6:] > 0)
    assert robot.mass > 1.0
    feet = robots.feet(name)
    assert len(feet) == nfeet and all(robot.has_frame(f) for f in feet)
    # at the reference configuration the feet touch the ground (z ≈ 0, within 2 cm) and the base is above
    state = locomo.StateMultibody(robot)
    x = np.concatenate([q0, np.zeros(nv)])
    for f in feet:
        p = locomo.ResidualEvaluator(locomo.ResidualFrameTranslation(state, f, np.zeros(3))).calc(x).r
        assert abs(p[2]) < 0.02, (f, p)
        assert q0[2] > 0.2


def test_quadruped_feet_order():
    assert robots.feet("anymal") == ["LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"]
    assert robots.feet("solo12") == ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]
    assert robots.feet("talos") == ["left_sole_link", "right_sole_link"]
    assert robots.info("hyq").kind == "quadruped" and robots.info("icub").kind == "biped"


def test_known_values():
    anymal = robots.load("anymal")
    assert anymal.mass == pytest.approx(30.4754, abs=1e-4)
    np.testing.assert_allclose(anymal.reference_configuration("standing")[:3], [0.0, 0.0, 0.4792])
    talos = robots.load("talos")
    assert talos.mass == pytest.approx(90.2722, abs=1e-4)
    # SRDF rotor parameters: armature = rotor inertia · gear ratio² = 1e-5 · 100² on the leg joints
    assert talos.armature[6] == pytest.approx(0.1)
    assert np.all(talos.armature[:6] == 0)


def test_talos_legs():
    talos, legs = robots.load("talos"), robots.load("talos_legs")
    assert legs.joint_names == talos.joint_names[:13]  # root joint + 12 leg joints
    assert all(n.startswith("leg_") for n in legs.joint_names[1:])
    # legs only: the upper body mass is gone (example-robot-data's model, whose 10 g sole links count twice)
    assert legs.mass == pytest.approx(48.70746, abs=1e-5)
    np.testing.assert_allclose(legs.reference_configuration("half_sitting"),
                               talos.reference_configuration("half_sitting")[:19])
    np.testing.assert_allclose(legs.armature, talos.armature[:18])
    assert not legs.has_frame("torso_2_link") and legs.has_frame("left_sole_link")
    # Robot.reduced locks the joints instead: same configuration size, the whole mass kept
    upper = [j for j in talos.joint_names if not j.startswith("leg_") and j != "root_joint"]
    locked = talos.reduced(upper, talos.reference_configuration("half_sitting"), "talos_locked")
    assert (locked.nq, locked.nv, locked.name) == (19, 18, "talos_locked")
    assert locked.mass == pytest.approx(talos.mass)
    assert locked.has_frame("torso_2_link")  # locked bodies stay as frames
    np.testing.assert_allclose(locked.reference_configuration("half_sitting"), legs.reference_configuration("half_sitting"))
    # the same subtree removal without re-adding the frame inertias keeps the URDF's masses only
    assert talos.without_subtrees(["torso_1_joint"]).mass == pytest.approx(48.68746, abs=1e-5)


@pytest.mark.parametrize("name", list(EXPECTED))
def test_same_model_as_example_robot_data(name):
    """Mass, frames, limits, armature, reference configuration and centroidal quantities equal those of
    example-robot-data's loader (the model Crocoddyl's examples use)."""
    erd = pytest.importorskip("example_robot_data")
    pin = pytest.importorskip("pinocchio")
    theirs = erd.load(name).model
    ours = robots.load(name)
    reference = robots.info(name).reference
    assert ours.mass == pytest.approx(pin.computeTotalMass(theirs), rel=1e-14)
    assert ours.frame_names == [f.name for f in theirs.frames]
    assert ours.joint_names == list(theirs.names)[1:]
    np.testing.assert_array_equal(ours.reference_configuration(reference), theirs.referenceConfigurations[reference])
    np.testing.assert_allclose(ours.armature, theirs.armature, atol=0)
    np.testing.assert_allclose(ours.effort_limit[6:], theirs.effortLimit[6:], atol=0)
    np.testing.assert_allclose(ours.lower_position_limit[7:], theirs.lowerPositionLimit[7:], atol=0)
    # inertias: the centroidal momentum at a random state (depends on every body's mass, CoM and inertia)
    state = locomo.StateMultibody(ours)
    x = state.rand()
    q, v = x[:ours.nq], x[ours.nq:]
    ev = locomo.ResidualEvaluator(locomo.ResidualCentroidalMomentum(state, np.zeros(6)))
    hg = pin.computeCentroidalMomentum(theirs, theirs.createData(), q, v).vector
    np.testing.assert_allclose(ev.calc(x).r, hg, atol=1e-10)


def test_unknown_names():
    with pytest.raises(ValueError, match="closest: anymal"):
        robots.load("anymall")
    with pytest.raises(ValueError, match="talos"):
        robots.feet("tallos")
    with pytest.raises(ValueError, match="unknown robot"):
        robots.info(None)
    robot = robots.load("anymal")
    with pytest.raises(ValueError, match="closest: LF_FOOT"):
        robot.frame_id("LF_FOOTT")
    with pytest.raises(ValueError, match="closest: LF_HAA"):
        robot.reduced(["LF_HA"], robot.reference_configuration("standing"))
    with pytest.raises(ValueError, match="floating base"):
        robot.reduced(["root_joint"], robot.reference_configuration("standing"))
    with pytest.raises(ValueError, match="size 3, expected 19"):
        robot.reduced(["LF_HAA"], np.zeros(3))
    with pytest.raises(ValueError, match="root joint"):
        robot.without_subtrees(["root_joint"])
    with pytest.raises(ValueError, match="closest: standing"):
        robot.reference_configuration("standin")


def test_load_urdf(tmp_path):
    info = robots.info("solo12")
    urdf = os.path.join(robots.robots_dir(), info.urdf)
    srdf = os.path.join(robots.robots_dir(), info.srdf)
    with_srdf = robots.load_urdf(urdf, srdf, name="solo")
    assert (with_srdf.name, with_srdf.nq, with_srdf.nv) == ("solo", 19, 18)
    assert "standing" in with_srdf.reference_configuration_names
    fixed = robots.load_urdf(urdf, floating_base=False)
    assert (fixed.nq, fixed.nv, fixed.floating_base) == (12, 12, False)
    assert fixed.reference_configuration_names == []
    with pytest.raises(ValueError, match="not found"):
        robots.load_urdf(tmp_path / "missing.urdf")
    with pytest.raises(ValueError, match="not found"):
        robots.load_urdf(urdf, tmp_path / "missing.srdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint")
    with pytest.raises(ValueError, match="cannot build"):
        robots.load_urdf(bad)


_TWO_LINKS = """<robot name="two_links">
  <link name="base"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="arm"><inertial><mass value="0.5"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="wheel"><inertial><mass value="0.2"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="5"/></joint>
  <joint name="spin" type="continuous"><parent link="arm"/><child link="wheel"/><origin xyz="0 0 0.3"/><axis xyz="1 0 0"/></joint>
</robot>"""


@pytest.mark.parametrize("name", ["anymal", "talos", "solo12", "two_links", "two_links_fixed"])
def test_state_operations_equal_pinocchio(name, tmp_path):
    """⊕, ⊖ and their Jacobians equal Pinocchio's own functions on the whole model: the free-flyer +
    1-dof layout takes a shortcut (the free-flyer's Lie group, unit blocks for the joints), a
    continuous joint (SO(2)) or a fixed base the general path."""
    pin = pytest.importorskip("pinocchio")
    if name.startswith("two_links"):
        path = tmp_path / "two_links.urdf"
        path.write_text(_TWO_LINKS)
        fixed = name.endswith("fixed")
        robot = robots.load_urdf(path, floating_base=not fixed)
        model = pin.buildModelFromUrdf(str(path)) if fixed else pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    else:
        erd = pytest.importorskip("example_robot_data")
        robot, model = robots.load(name), erd.load(name).model
    state = locomo.StateMultibody(robot)
    nq, nv = robot.nq, robot.nv
    assert (model.nq, model.nv) == (nq, nv)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x0, x1 = state.rand(), state.rand()
        dx = rng.standard_normal(2 * nv)
        q0, q1 = x0[:nq], x1[:nq]
        np.testing.assert_allclose(state.diff(x0, x1)[:nv], pin.difference(model, q0, q1), atol=1e-12)
        np.testing.assert_allclose(state.integrate(x0, dx)[:nq], pin.integrate(model, q0, dx[:nv]), atol=1e-12)
        for wrt, arg in (("first", pin.ARG0), ("second", pin.ARG1)):
            np.testing.assert_allclose(state.Jdiff(x0, x1, wrt)[:nv, :nv], pin.dDifference(model, q0, q1, arg), atol=1e-12)
            np.testing.assert_allclose(state.Jintegrate(x0, dx, wrt)[:nv, :nv],
                                       pin.dIntegrate(model, q0, dx[:nv], arg), atol=1e-12)
