"""Robots from example-robot-data's URDF + SRDF files, as :class:`locomo.Robot`.

>>> robot = locomo.robots.load("anymal")
>>> q0 = robot.reference_configuration(locomo.robots.info("anymal").reference)
>>> locomo.robots.feet("anymal")
['LF_FOOT', 'RF_FOOT', 'LH_FOOT', 'RH_FOOT']

The models are the ones example-robot-data's Python loaders build (same URDF, SRDF reference
configurations and rotor parameters), so problems built on them match Crocoddyl's. Only the free-flyer
position limits differ: example-robot-data sets them to ±1, here they stay unbounded.
"""
from __future__ import annotations

import importlib.util
import os
import sys
from dataclasses import dataclass

from . import _core

__all__ = ["RobotInfo", "load", "load_urdf", "names", "info", "feet", "robots_dir"]


@dataclass(frozen=True)
class RobotInfo:
    """What locomo knows about a robot: its files (relative to :func:`robots_dir`), its reference
    configuration, its feet (contact frames, in the order gait builders use) and its kind."""

    name: str
    urdf: str
    srdf: str
    reference: str
    feet: tuple
    kind: str  # "quadruped" or "biped"
    floating_base: bool = True
    # Joints removed with everything they support (see Robot.without_subtrees), e.g. Talos' torso.
    removed_subtrees: tuple = ()


_ROBOTS = {
    r.name: r
    for r in (
        RobotInfo("anymal", "anymal_b_simple_description/robots/anymal.urdf",
                  "anymal_b_simple_description/srdf/anymal.srdf", "standing",
                  ("LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"), "quadruped"),
        RobotInfo("solo12", "solo_description/robots/solo12.urdf", "solo_description/srdf/solo.srdf",
                  "standing", ("FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"), "quadruped"),
        RobotInfo("hyq", "hyq_description/robots/hyq_no_sensors.urdf", "hyq_description/srdf/hyq.srdf",
                  "standing", ("lf_foot", "rf_foot", "lh_foot", "rh_foot"), "quadruped"),
        RobotInfo("talos", "talos_data/robots/talos_reduced.urdf", "talos_data/srdf/talos.srdf",
                  "half_sitting", ("left_sole_link", "right_sole_link"), "biped"),
        # Like example-robot-data's TalosLegsLoader: the legs only (the torso subtree and its mass removed).
        RobotInfo("talos_legs", "talos_data/robots/talos_reduced.urdf", "talos_data/srdf/talos.srdf",
                  "half_sitting", ("left_sole_link", "right_sole_link"), "biped",
                  removed_subtrees=("torso_1_joint",)),
        RobotInfo("icub", "icub_description/robots/icub.urdf", "icub_description/srdf/icub.srdf",
                  "half_sitting", ("l_sole", "r_sole"), "biped"),
    )
}


def names() -> list:
    """Names accepted by :func:`load`."""
    return list(_ROBOTS)


def info(name: str) -> RobotInfo:
    """The :class:`RobotInfo` of a known robot; ValueError (with the closest names) otherwise."""
    try:
        return _ROBOTS[name]
    except (KeyError, TypeError):
        close = _core.closest_names(str(name), names(), 3)
        raise ValueError(f"unknown robot {name!r}; closest: {', '.join(close)} "
                         f"(known: {', '.join(names())})") from None


def feet(name: str) -> list:
    """Foot (contact) frame names of a known robot, e.g. ``feet('anymal')``."""
    return list(info(name).feet)


def robots_dir() -> str:
    """example-robot-data's ``robots`` directory (URDF/SRDF files), found from the Python path."""
    candidates = []
    for p in sys.path:
        candidates.append(os.path.join(p, "cmeel.prefix", "share", "example-robot-data", "robots"))
    spec = importlib.util.find_spec("example_robot_data")  # located, not imported
    if spec is not None and spec.origin:
        # <prefix>/lib/pythonX.Y/site-packages/example_robot_data/__init__.py → <prefix>/share/...
        prefix = os.path.abspath(os.path.join(os.path.dirname(spec.origin), *[os.pardir] * 4))
        candidates.append(os.path.join(prefix, "share", "example-robot-data", "robots"))
    candidates.append(os.path.join(sys.prefix, "share", "example-robot-data", "robots"))
    for c in candidates:
        if os.path.isdir(c):
            return c
    raise RuntimeError("example-robot-data's robot files were not found on the Python path; "
                       "install them with `pip install example-robot-data`")


def load(name: str) -> _core.Robot:
    """One of :func:`names` as a :class:`locomo.Robot` (floating base, SRDF reference configurations)."""
    spec = info(name)
    root = robots_dir()
    robot = _core.Robot.from_urdf(os.path.join(root, spec.urdf), os.path.join(root, spec.srdf),
                                  spec.floating_base, spec.name)
    if spec.removed_subtrees:
        # example-robot-data re-adds the fixed links' inertia to their joints; do the same so that
        # the model (and every cost built on it) matches Crocoddyl's.
        robot = robot.without_subtrees(list(spec.removed_subtrees), append_frame_inertias=True, name=spec.name)
    if spec.reference not in robot.reference_configuration_names:
        raise RuntimeError(f"{spec.srdf} has no reference configuration {spec.reference!r}")
    return robot


def load_urdf(urdf: str, srdf: str | None = None, floating_base: bool = True, name: str = "") -> _core.Robot:
    """A robot from any URDF (and optional SRDF for reference configurations and rotor parameters)."""
    return _core.Robot.from_urdf(os.fspath(urdf), os.fspath(srdf) if srdf else "", floating_base, name)
