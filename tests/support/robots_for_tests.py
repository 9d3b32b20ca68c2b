"""Robots for the multibody tests, built straight from example-robot-data's URDF/SRDF files, with the
same model in Python Pinocchio (for reference computations)."""
import functools
import os
import sys

import locomo
import pinocchio as pin

ROBOTS = {
    "anymal": ("anymal_b_simple_description/robots/anymal.urdf", "anymal_b_simple_description/srdf/anymal.srdf",
               "standing", ("LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT")),
    "talos": ("talos_data/robots/talos_reduced.urdf", "talos_data/srdf/talos.srdf", "half_sitting",
              ("left_sole_link", "right_sole_link")),
}


def robots_dir():
    for d in sys.path:
        p = os.path.join(d, "cmeel.prefix", "share", "example-robot-data", "robots")
        if os.path.isdir(p):
            return p
    raise RuntimeError("example-robot-data not found in this environment (pip install example-robot-data)")


@functools.lru_cache(maxsize=None)
def load(name):
    """(robot, state, actuation) with a floating base and floating-base actuation."""
    urdf, srdf, _, _ = ROBOTS[name]
    d = robots_dir()
    robot = locomo.Robot.from_urdf(os.path.join(d, urdf), os.path.join(d, srdf))
    state = locomo.StateMultibody(robot)
    return robot, state, locomo.Actuation.floating_base(state)


@functools.lru_cache(maxsize=None)
def pinocchio_model(name):
    """The same model in Python Pinocchio (reference configurations and rotor parameters loaded)."""
    urdf, srdf, _, _ = ROBOTS[name]
    d = robots_dir()
    model = pin.buildModelFromUrdf(os.path.join(d, urdf), pin.JointModelFreeFlyer())
    pin.loadReferenceConfigurations(model, os.path.join(d, srdf), False)
    try:
        pin.loadRotorParameters(model, os.path.join(d, srdf), False)
    except Exception:  # no rotor parameters in this SRDF
        pass
    return model


def reference(name):
    return ROBOTS[name][2]


def feet(name):
    return list(ROBOTS[name][3])
