"""MuJoCo models generated from the Pinocchio model of a locomo robot.

The kinematic tree, inertias (Pinocchio's, fixed links already merged), armature, joint axes and
position limits come from the same Pinocchio model locomo's dynamics use; the effort limits become the
actuators' force ranges. Only the feet collide: the URDF's foot spheres (ANYmal, HyQ), a sphere through
the foot mesh's lowest point (Solo12), and a thin box under the sole mesh (Talos, iCub), each placed so
that its lowest point touches the floor at x0. Contacts use an elliptic friction cone with the gaits' μ.
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

TIMESTEP = 1e-3          # s, physics step
FRICTION = 0.7           # μ, the gait builders' friction coefficient (locomo.gaits.GaitBuilder)
TORSIONAL_FRICTION = 0.005
ROLLING_FRICTION = 1e-4
# Contact softness (MuJoCo solref = time constant, damping ratio): stiff enough that a foot sinks
# ~1 mm under ANYmal's weight, and the time constant ≥ 2 physics steps as MuJoCo requires.
SOLREF = (0.004, 1.0)
SOLIMP = (0.95, 0.99, 0.001)
SOLE_THICKNESS = 0.01    # m, the box under a 6D contact's sole
SOLE_BAND = 0.005        # m, mesh vertices this close to the lowest one form the sole's footprint


@dataclass
class SimModel:
    """A MuJoCo model of a locomo robot, with what the controllers need to talk to it."""

    robot_name: str
    xml: str
    pin_model: object            # pinocchio.Model with locomo's layout (q, v, armature)
    feet: list
    floor_height: float          # z of the floor (the feet's lowest points at x0)
    effort_limit: np.ndarray     # per actuated joint
    mj_model: object = None
    foot_offsets: dict = field(default_factory=dict)   # vertical shift applied to each foot's geometry

    @property
    def nu(self):
        return self.pin_model.nv - 6


# ---------------------------------------------------------------------------- Pinocchio model
def _remove_subtrees(pin, model, roots):
    """A copy of `model` without the joints in the subtrees of `roots` (and their masses), like
    example-robot-data's Talos legs loader and locomo's Robot.without_subtrees."""
    removed = set()
    for name in roots:
        jid = model.getJointId(name)
        removed.add(jid)
        removed.update(model.subtrees[jid])
    out = pin.Model()
    out.name = model.name
    new_id = {0: 0}
    for jid in range(1, model.njoints):
        if jid in removed:
            continue
        j = model.joints[jid]
        idx_v, nv = j.idx_v, j.nv
        idx_q, nq = j.idx_q, j.nq
        nid = out.addJoint(new_id[model.parents[jid]], j, model.jointPlacements[jid], model.names[jid],
                           model.effortLimit[idx_v:idx_v + nv], model.velocityLimit[idx_v:idx_v + nv],
                           model.lowerPositionLimit[idx_q:idx_q + nq],
                           model.upperPositionLimit[idx_q:idx_q + nq])
        out.appendBodyToJoint(nid, model.inertias[jid], pin.SE3.Identity())
        new_id[jid] = nid
    for f in model.frames:
        if f.parentJoint in new_id and f.name != "universe" and not out.existFrame(f.name, f.type):
            frame = pin.Frame(f.name, new_id[f.parentJoint], 0, f.placement, f.type, f.inertia)
            out.addFrame(frame, True)  # as example-robot-data: the frame's own inertia too
    return out, new_id


def pinocchio_model(robot_name):
    """(pinocchio.Model, full URDF model, joint id map full → reduced) for a robot of locomo.robots, with
    locomo's armature. Checks that its sizes and mass agree with `locomo.robots.load(robot_name)`."""
    import pinocchio as pin

    from locomo import robots

    info = robots.info(robot_name)
    robot = robots.load(robot_name)
    urdf = os.path.join(robots.robots_dir(), info.urdf)
    full = pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer())
    if info.removed_subtrees:
        model, id_map = _remove_subtrees(pin, full, info.removed_subtrees)
    else:
        model, id_map = full, {j: j for j in range(full.njoints)}
    if (model.nq, model.nv) != (robot.nq, robot.nv):
        raise RuntimeError(f"{robot_name}: Pinocchio model has nq={model.nq}, nv={model.nv}; "
                           f"locomo's has {robot.nq}, {robot.nv}")
    if list(model.names)[1:] != list(robot.joint_names):
        raise RuntimeError(f"{robot_name}: joint order differs from locomo's model")
    mass = sum(i.mass for i in model.inertias)
    if abs(mass - robot.mass) > 1e-9 * max(1.0, robot.mass):
        raise RuntimeError(f"{robot_name}: Pinocchio model mass {mass} differs from locomo's {robot.mass}")
    model.armature = np.array(robot.armature, dtype=float)
    return model, full, id_map, robot


# ---------------------------------------------------------------------------- MJCF
def _fmt(values):
    return " ".join(f"{float(v):.17g}" for v in np.atleast_1d(values))


def _quat_wxyz(rotation):
    import pinocchio as pin

    q = pin.Quaternion(np.asarray(rotation)).normalized()
    return np.array([q.w, q.x, q.y, q.z])


def _joint_xml(pin, body, jmodel, name, lower, upper):
    kind = jmodel.shortname()
    if kind == "JointModelFreeFlyer":
        ET.SubElement(body, "freejoint", name=name)
        return
    axes = {"X": (1, 0, 0), "Y": (0, 1, 0), "Z": (0, 0, 1)}
    if kind in ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelPX", "JointModelPY", "JointModelPZ"):
        axis = axes[kind[-1]]
        jtype = "hinge" if kind[10] == "R" else "slide"
    elif kind in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        axis = np.asarray(jmodel.extract().axis)
        jtype = "hinge" if "Revolute" in kind else "slide"
    else:
        raise ValueError(f"joint '{name}' of type {kind} has no MuJoCo counterpart here")
    attrs = dict(name=name, type=jtype, axis=_fmt(axis))
    if np.isfinite(lower) and np.isfinite(upper) and lower < upper:
        attrs.update(limited="true", range=_fmt([lower, upper]))
    else:
        attrs["limited"] = "false"
    ET.SubElement(body, "joint", **attrs)


def _foot_geoms(pin, full, model, id_map, robot_name, x0, shared_dir):
    """Per foot: (joint id in `model`, list of (type, size, placement in the joint frame)), from the
    URDF's collision geometry; primitives copied, meshes replaced by a sphere (point feet) or a sole box
    (surface feet). Placements are then shifted so that every foot's lowest point is at the same height."""
    from locomo import robots

    info = robots.info(robot_name)
    urdf = os.path.join(robots.robots_dir(), info.urdf)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gmodel = pin.buildGeomFromUrdf(full, urdf, pin.GeometryType.COLLISION, [shared_dir])
    data = model.createData()
    pin.framesForwardKinematics(model, data, x0[:model.nq])
    fdata = full.createData()
    q_full = pin.neutral(full)
    # the full model's configuration matching x0 (joints of removed subtrees at neutral)
    for jid, nid in id_map.items():
        if jid == 0:
            continue
        jf, jn = full.joints[jid], model.joints[nid]
        q_full[jf.idx_q:jf.idx_q + jf.nq] = x0[jn.idx_q:jn.idx_q + jn.nq]
    pin.framesForwardKinematics(full, fdata, q_full)
    surface = info.kind == "biped"
    feet = {}
    for foot in info.feet:
        fid_full = full.getFrameId(foot)
        frame = full.frames[fid_full]
        joint = frame.parentJoint
        candidates = [g for g in gmodel.geometryObjects if g.parentJoint == joint]
        # the geometry on the foot's own link (frame or its parent body) first
        own = [g for g in candidates if full.frames[g.parentFrame].name in (foot, full.frames[frame.parentFrame].name)]
        geoms = own or candidates
        oMj = fdata.oMi[joint]
        oMf = fdata.oMf[fid_full]
        spheres = [g for g in geoms if type(g.geometry).__name__ == "Sphere"]
        if not surface and spheres:
            g = spheres[0]
            shape = ("sphere", np.array([g.geometry.radius]), g.placement)
        else:
            meshes = [g for g in geoms if hasattr(g.geometry, "vertices")]
            if not meshes:
                raise RuntimeError(f"{robot_name}: no collision geometry found for foot '{foot}'")
            verts = []
            for g in meshes:
                v = np.asarray(g.geometry.vertices())
                M = (oMj * g.placement)
                world = (M.rotation @ v.T).T + M.translation
                verts.append(world)
            verts = np.vstack(verts)
            lowest = verts[:, 2].min()
            if not surface:
                # point foot: a sphere centred on the foot frame through the mesh's lowest point
                radius = oMf.translation[2] - lowest
                if not radius > 1e-4:
                    raise RuntimeError(f"{robot_name}: foot frame '{foot}' is not above its mesh")
                shape = ("sphere", np.array([radius]), frame.placement)
            else:
                # surface foot: a box in the sole frame spanning the mesh's footprint
                local = (oMf.rotation.T @ (verts - oMf.translation).T).T
                band = local[local[:, 2] <= local[:, 2].min() + SOLE_BAND]
                lo, hi = band[:, :2].min(axis=0), band[:, :2].max(axis=0)
                zmin = local[:, 2].min()
                centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, zmin + SOLE_THICKNESS / 2])
                half = np.array([(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, SOLE_THICKNESS / 2])
                shape = ("box", half, frame.placement * pin.SE3(np.eye(3), centre))
        feet[foot] = (id_map[joint], shape)
    return feet, data


def _lowest_point(kind, size, oMg):
    if kind == "sphere":
        return oMg.translation[2] - size[0]
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size
    return float((oMg.rotation @ corners.T).T[:, 2].min() + oMg.translation[2])


def build(robot_name, x0=None, timestep=TIMESTEP, mu=FRICTION):
    """The MuJoCo model (SimModel, compiled) of `robot_name` standing at x0 (default: its reference
    configuration). Raises ValueError for an unknown robot or a bad x0, timestep or μ."""
    import mujoco
    import pinocchio as pin

    from locomo import robots

    info = robots.info(robot_name)  # ValueError for unknown names
    if not (np.isfinite(timestep) and 1e-5 <= timestep <= 0.05):
        raise ValueError(f"timestep must be in [1e-5, 0.05] s, got {timestep}")
    if not (np.isfinite(mu) and 0 < mu <= 10):
        raise ValueError(f"mu must be in (0, 10], got {mu}")
    model, full, id_map, robot = pinocchio_model(robot_name)
    if x0 is None:
        x0 = np.concatenate([robot.reference_configuration(info.reference), np.zeros(model.nv)])
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (model.nq + model.nv,) or not np.all(np.isfinite(x0)):
        raise ValueError(f"x0 must be a finite vector of size {model.nq + model.nv}, got shape {x0.shape}")
    shared_dir = os.path.dirname(os.path.dirname(robots.robots_dir()))
    feet, data = _foot_geoms(pin, full, model, id_map, robot_name, x0, shared_dir)

    # the floor at the feet's mean lowest point; each foot's geometry moved (along the world vertical at
    # x0) by its own small difference, so that all touch the floor at x0
    lows = {f: _lowest_point(kind, size, data.oMi[j] * M) for f, (j, (kind, size, M)) in feet.items()}
    floor = float(np.mean(list(lows.values())))
    offsets = {}
    for f, (j, (kind, size, M)) in list(feet.items()):
        dz = floor - lows[f]
        shift = data.oMi[j].rotation.T @ np.array([0.0, 0.0, dz])
        feet[f] = (j, (kind, size, pin.SE3(M.rotation, M.translation + shift)))
        offsets[f] = dz

    root = ET.Element("mujoco", model=robot_name)
    ET.SubElement(root, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
    ET.SubElement(root, "option", timestep=f"{timestep:.17g}", gravity="0 0 -9.81", cone="elliptic",
                  integrator="Euler")
    ET.SubElement(root, "size", memory="20M")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", contype="0", conaffinity="0", solref=_fmt(SOLREF), solimp=_fmt(SOLIMP),
                  friction=_fmt([mu, TORSIONAL_FRICTION, ROLLING_FRICTION]))
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "geom", name="floor", type="plane", size="0 0 1", pos=_fmt([0, 0, floor]),
                  contype="1", conaffinity="1", condim="3")
    ET.SubElement(world, "light", pos=_fmt([x0[0], x0[1], floor + 3]), dir="0 0 -1", directional="true")
    bodies = {0: world}
    foot_by_joint = {}
    for f, (j, shape) in feet.items():
        foot_by_joint.setdefault(j, []).append((f, shape))
    for jid in range(1, model.njoints):
        M = model.jointPlacements[jid]
        if jid == 1 and model.joints[1].shortname() == "JointModelFreeFlyer":
            body = ET.SubElement(bodies[model.parents[jid]], "body", name=model.names[jid],
                                 pos=_fmt(x0[:3]), quat=_fmt([x0[6], x0[3], x0[4], x0[5]]))
        else:
            body = ET.SubElement(bodies[model.parents[jid]], "body", name=model.names[jid],
                                 pos=_fmt(M.translation), quat=_fmt(_quat_wxyz(M.rotation)))
        bodies[jid] = body
        inertia = model.inertias[jid]
        I = np.asarray(inertia.inertia)
        if inertia.mass > 0 and np.abs(I).max() <= 1e-15:
            # a point mass (iCub's hips, wrists, neck): MuJoCo wants a moving body's inertia > 1e-15;
            # 2e-15 kg m² (just above MuJoCo's bound) changes accelerations by ~1e-10 relative (the parity test bounds it)
            ET.SubElement(body, "inertial", pos=_fmt(inertia.lever), mass=f"{inertia.mass:.17g}",
                          diaginertia="2e-15 2e-15 2e-15")
        elif inertia.mass > 0:
            ET.SubElement(body, "inertial", pos=_fmt(inertia.lever), mass=f"{inertia.mass:.17g}",
                          fullinertia=_fmt([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]))
        jm = model.joints[jid]
        _joint_xml(pin, body, jm, model.names[jid],
                   model.lowerPositionLimit[jm.idx_q] if jm.nq == 1 else -np.inf,
                   model.upperPositionLimit[jm.idx_q] if jm.nq == 1 else np.inf)
        for f, (kind, size, P) in foot_by_joint.get(jid, []):
            ET.SubElement(body, "geom", name=f"{f}_geom", type=kind, size=_fmt(size), pos=_fmt(P.translation),
                          quat=_fmt(_quat_wxyz(P.rotation)), contype="1", conaffinity="0",
                          condim="3", rgba="0.8 0.3 0.2 1")
    # visual only (no collision, no mass): a capsule from each body to each child body
    for jid in range(2, model.njoints):
        p = np.asarray(model.jointPlacements[jid].translation)
        if np.linalg.norm(p) > 1e-3:
            ET.SubElement(bodies[model.parents[jid]], "geom", type="capsule", size="0.015",
                          fromto=_fmt(np.concatenate([np.zeros(3), p])), rgba="0.3 0.4 0.6 1", group="1")
    for f in info.feet:
        fid = model.getFrameId(f)
        frame = model.frames[fid]
        ET.SubElement(bodies[frame.parentJoint], "site", name=f, pos=_fmt(frame.placement.translation),
                      quat=_fmt(_quat_wxyz(frame.placement.rotation)), size="0.005")
    actuators = ET.SubElement(root, "actuator")
    effort = np.asarray(model.effortLimit, dtype=float)[6:]
    for k, jid in enumerate(range(2, model.njoints)):
        e = effort[k]
        attrs = dict(name=model.names[jid], joint=model.names[jid], gear="1")
        if np.isfinite(e) and e > 0:
            attrs.update(ctrlrange=_fmt([-e, e]), forcerange=_fmt([-e, e]))
        ET.SubElement(actuators, "motor", **attrs)
    # armature: model.armature is indexed by v; MuJoCo's joint armature is per dof
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        arm = np.asarray(model.armature)[jm.idx_v:jm.idx_v + jm.nv]
        if jm.nv == 1 and arm[0] != 0:
            for el in bodies[jid].iter("joint"):
                if el.get("name") == model.names[jid]:
                    el.set("armature", f"{arm[0]:.17g}")
        elif jm.nv > 1 and np.any(arm != 0):
            raise ValueError(f"joint '{model.names[jid]}' has armature on its free-flyer dofs")
    xml = ET.tostring(root, encoding="unicode")
    mj_model = mujoco.MjModel.from_xml_string(xml)
    names = [mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(mj_model.njnt)]
    if names != list(model.names)[1:]:
        raise RuntimeError(f"{robot_name}: MuJoCo joint order {names[:4]}… differs from Pinocchio's")
    return SimModel(robot_name, xml, model, list(info.feet), floor, effort, mj_model, offsets)


# ---------------------------------------------------------------------------- state conventions
def _rotation_wxyz(qw):
    w, x, y, z = qw
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def to_mujoco(x, nq):
    """locomo/Pinocchio x = (q, v) → MuJoCo (qpos, qvel). Pinocchio's free flyer: quaternion (x,y,z,w),
    linear and angular velocity in the base frame; MuJoCo's: quaternion (w,x,y,z), linear velocity in
    the world frame, angular in the base frame."""
    q, v = np.asarray(x[:nq]), np.asarray(x[nq:])
    qpos = np.concatenate([q[:3], [q[6], q[3], q[4], q[5]], q[7:]])
    R = _rotation_wxyz(qpos[3:7] / np.linalg.norm(qpos[3:7]))
    qvel = np.concatenate([R @ v[:3], v[3:]])
    return qpos, qvel


def from_mujoco(qpos, qvel):
    """MuJoCo (qpos, qvel) → locomo/Pinocchio x = (q, v) (see to_mujoco)."""
    quat = qpos[3:7] / np.linalg.norm(qpos[3:7])
    R = _rotation_wxyz(quat)
    q = np.concatenate([qpos[:3], quat[1:], [quat[0]], qpos[7:]])
    v = np.concatenate([R.T @ qvel[:3], qvel[3:]])
    return np.concatenate([q, v])


def acceleration_from_mujoco(qpos, qvel, qacc):
    """MuJoCo qacc → Pinocchio's a = v̇ (base velocity in the base frame): p̈ = R (a_lin + ω × v_lin)."""
    R = _rotation_wxyz(qpos[3:7] / np.linalg.norm(qpos[3:7]))
    v_lin = R.T @ qvel[:3]
    omega = qvel[3:6]
    a_lin = R.T @ qacc[:3] - np.cross(omega, v_lin)
    return np.concatenate([a_lin, qacc[3:]])
