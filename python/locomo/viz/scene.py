"""The 3D animation of a :class:`~locomo.viz.Motion` as one self-contained HTML file.

The scene is built with meshcat's Python scene description (geometries, materials, animation clips)
and encoded as meshcat's msgpack commands; the page embeds meshcat's viewer (three.js and its GUI:
play, pause, reset, a time slider, the speed) and replays the commands when it loads. It needs no
server and no network: open it from file://.

Robot meshes come from example-robot-data through Pinocchio's URDF geometry parser (coal loads the
mesh files); meshes above MAX_TRIANGLES faces are reduced with fast-simplification (quadric error
decimation) and cached on disk, so the file stays a few MB (docs/viewer.md).
"""
import base64
import hashlib
import html
import json
import os
import tempfile

import numpy as np

from locomo._files import atomic_write
from locomo.results import ResultsError

MAX_TRIANGLES = 3000   # per robot mesh, after decimation
MAX_FRAMES = 1500      # animation key frames per level (a 15 s simulation recorded at 100 Hz)
ROBOT_COLOR = 0xb8b8c0
FORCE_COLOR = 0xe03020
CONE_COLOR = 0x3080ff
COM_COLOR = 0x10a040
TARGET_COLOR = 0xff9900
GROUND_COLOR = 0xd8d8d0
TERRAIN_COLOR = 0xa08060
LEVEL_GAP = 1.0        # m between the two levels of an ADMM result (side by side along -y)


# --------------------------------------------------------------------------- small meshes (z up)
def box_mesh(half):
    hx, hy, hz = half
    v = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return v, f


def frustum_mesh(r_bottom, r_top, z_bottom, z_top, sides=24):
    """A closed cylinder / cone / frustum about the z axis."""
    a = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a), np.zeros(sides)], 1)
    bottom, top = ring * [r_bottom, r_bottom, 0] + [0, 0, z_bottom], ring * [r_top, r_top, 0] + [0, 0, z_top]
    v = np.vstack([bottom, top, [[0, 0, z_bottom], [0, 0, z_top]]])
    i = np.arange(sides)
    j = (i + 1) % sides
    f = np.vstack([np.stack([i, j, sides + j], 1), np.stack([i, sides + j, sides + i], 1),
                   np.stack([np.full(sides, 2 * sides), j, i], 1),
                   np.stack([np.full(sides, 2 * sides + 1), sides + i, sides + j], 1)])
    return v, f


def sphere_mesh(radius, rings=10, sides=16):
    th = np.linspace(0, np.pi, rings + 1)
    ph = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    v = radius * np.array([[np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)] for t in th for p in ph])
    f = []
    for r in range(rings):
        for s in range(sides):
            a, b = r * sides + s, r * sides + (s + 1) % sides
            f += [[a, a + sides, b], [b, a + sides, b + sides]]
    return v, np.array(f)


# --------------------------------------------------------------------------- robot geometry
def _cache_dir():
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "locomo", "meshes")


def _reduced_mesh(geometry_object):
    """(vertices, faces) of a visual geometry in its own frame, big meshes decimated."""
    import coal

    geom = geometry_object.geometry
    if isinstance(geom, coal.Box):
        return box_mesh(np.asarray(geom.halfSide))
    if isinstance(geom, coal.Sphere):
        return sphere_mesh(geom.radius)
    if isinstance(geom, (coal.Cylinder, coal.Capsule)):
        return frustum_mesh(geom.radius, geom.radius, -geom.halfLength, geom.halfLength)
    if not hasattr(geom, "num_tris") or geom.num_tris == 0:
        return None
    vertices = np.asarray(geom.vertices(), dtype=float)
    faces = np.array([[geom.tri_indices(k)[i] for i in range(3)] for k in range(geom.num_tris)], dtype=np.int64)
    # weld duplicate vertices (mesh files often repeat them per face), then decimate
    vertices, inverse = np.unique(np.round(vertices, 7), axis=0, return_inverse=True)
    faces = inverse.reshape(-1)[faces]
    if len(faces) > MAX_TRIANGLES:
        import fast_simplification

        # quadric edge collapse (Garland & Heckbert 1997); meshes with borders may stop above the target
        vertices, faces = fast_simplification.simplify(vertices.astype(np.float32), faces,
                                                       target_reduction=1 - MAX_TRIANGLES / len(faces))
    return vertices, faces


def _robot_meshes(robot_name, model, kept_joints, urdf, package_dir):
    """[(name, parent joint name, placement in the joint (4×4), vertices, faces, color)] of the visual
    geometries on the kept joints. Parsing and decimating the meshes takes seconds: the result is cached
    on disk per robot (keyed by the URDF file, the mesh files and MAX_TRIANGLES)."""
    import pinocchio as pin

    st = os.stat(urdf)
    key = hashlib.sha1(json.dumps([robot_name, urdf, st.st_size, st.st_mtime_ns, sorted(kept_joints),
                                   MAX_TRIANGLES, 2]).encode()).hexdigest()
    cached = os.path.join(_cache_dir(), f"{robot_name}-{key[:16]}.npz")
    if os.path.isfile(cached):
        try:
            with np.load(cached, allow_pickle=False) as f:
                v_split, f_split = np.cumsum(f["n_vertices"])[:-1], np.cumsum(f["n_faces"])[:-1]
                return list(zip(map(str, f["names"]), map(str, f["joints"]), f["placements"],
                                np.split(f["vertices"], v_split), np.split(f["faces"], f_split),
                                map(int, f["colors"])))
        except Exception:  # a broken cache file: rebuild it
            pass
    visual = pin.buildGeomFromUrdf(model, urdf, pin.GeometryType.VISUAL, package_dirs=[package_dir])
    meshes = []
    for g in visual.geometryObjects:
        joint = model.names[g.parentJoint]
        if g.parentJoint != 0 and joint not in kept_joints:
            continue  # on a removed subtree (talos_legs' torso)
        mesh = _reduced_mesh(g)
        if mesh is None:
            continue
        rgba = np.clip(np.asarray(g.meshColor, dtype=float), 0, 1)
        color = ROBOT_COLOR if np.allclose(rgba[:3], rgba[0]) and rgba[0] > 0.6 else \
            int(rgba[0] * 255) << 16 | int(rgba[1] * 255) << 8 | int(rgba[2] * 255)
        meshes.append((g.name, joint, g.placement.homogeneous, np.asarray(mesh[0], dtype=np.float32),
                       np.asarray(mesh[1], dtype=np.uint32), color))
    try:
        os.makedirs(_cache_dir(), exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=_cache_dir(), suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            np.savez(f, names=np.array([m[0] for m in meshes]), joints=np.array([m[1] for m in meshes]),
                     placements=np.array([m[2] for m in meshes]).reshape(-1, 4, 4),
                     n_vertices=np.array([len(m[3]) for m in meshes]), n_faces=np.array([len(m[4]) for m in meshes]),
                     vertices=np.vstack([m[3] for m in meshes]).reshape(-1, 3),
                     faces=np.vstack([m[4] for m in meshes]).reshape(-1, 3), colors=np.array([m[5] for m in meshes]))
        os.replace(tmp, cached)
    except (OSError, ValueError):
        pass  # no cache: slower next time, same result
    return meshes


class RobotGeometry:
    """The visual meshes of a locomo robot and their placements for a locomo configuration q."""

    def __init__(self, robot_name):
        import pinocchio as pin

        from locomo import robots

        spec = robots.info(robot_name)
        self.robot = robots.load(robot_name)
        root = robots.robots_dir()
        urdf = os.path.join(root, spec.urdf)
        # package://example-robot-data/robots/... resolves against the folder above robots/
        package_dir = os.path.dirname(os.path.dirname(root))
        self.model = pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer()) if spec.floating_base \
            else pin.buildModelFromUrdf(urdf)
        self.data = self.model.createData()
        srdf = os.path.join(root, spec.srdf)
        q_full = pin.neutral(self.model)
        if os.path.isfile(srdf):
            pin.loadReferenceConfigurations(self.model, srdf, False)
            if spec.reference in self.model.referenceConfigurations:
                q_full = self.model.referenceConfigurations[spec.reference].copy()
        self.q_full = q_full
        # locomo's q (its own, maybe reduced, model) → the full model's q, joint by joint
        self.q_map = []
        start = 0
        for name in self.robot.joint_names:
            if not self.model.existJointName(name):
                raise ResultsError(f"robot '{robot_name}': joint '{name}' is not in {spec.urdf}")
            jid = self.model.getJointId(name)
            nq = self.model.joints[jid].nq
            self.q_map.append((start, self.model.joints[jid].idx_q, nq))
            start += nq
        if start != self.robot.nq:
            raise ResultsError(f"robot '{robot_name}': joints give nq {start}, the robot has {self.robot.nq}")
        self.meshes = _robot_meshes(robot_name, self.model, set(self.robot.joint_names), urdf, package_dir)
        self._joint_ids = [self.model.getJointId(m[1]) if m[1] != "universe" else 0 for m in self.meshes]

    def full_q(self, q):
        out = self.q_full.copy()
        for start, idx, nq in self.q_map:
            out[idx: idx + nq] = q[start: start + nq]
        return out

    def placements(self, q):
        """World placements (4×4) of the meshes at locomo configuration q."""
        import pinocchio as pin

        pin.forwardKinematics(self.model, self.data, self.full_q(q))
        return [self.data.oMi[j].homogeneous @ m[2] for j, m in zip(self._joint_ids, self.meshes)]

    def frame_positions(self, q, frames):
        import pinocchio as pin

        pin.forwardKinematics(self.model, self.data, self.full_q(q))
        pin.updateFramePlacements(self.model, self.data)
        return np.array([self.data.oMf[self.model.getFrameId(f)].translation for f in frames]).reshape(-1, 3)


# --------------------------------------------------------------------------- scene
def _quaternion(R):
    """three.js order (x, y, z, w)."""
    import pinocchio as pin

    return list(map(float, pin.Quaternion(np.asarray(R, dtype=float)).coeffs()))


def _rotation_z_to(d):
    """A rotation taking +z onto the unit vector d."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, d))
    axis = np.cross(z, d)
    s = np.linalg.norm(axis)
    if s < 1e-9:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * K @ K  # Rodrigues


def _import_meshcat():
    """meshcat, without the deprecation warning its (unused here) ZeroMQ server module raises on import."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.animation  # noqa: F401
        import meshcat.commands  # noqa: F401
        import meshcat.geometry  # noqa: F401
    return meshcat


class _Scene:
    def __init__(self):
        _import_meshcat()
        import meshcat.animation as animation

        self.commands = []
        self.animation = animation.Animation(default_framerate=1)  # key times in seconds

    def path(self, *names):
        from meshcat.path import Path

        return Path(("meshcat",) + tuple(names))

    def add(self, command):
        import umsgpack

        self.commands.append(base64.b64encode(umsgpack.packb(command.lower())).decode("ascii"))

    def mesh(self, path, vertices, faces, color, opacity=1.0):
        import meshcat.commands as mc
        import meshcat.geometry as mg

        # flat shading: decimated meshes have no trustworthy vertex normals
        material = mg.MeshPhongMaterial(color=color, opacity=opacity, transparent=opacity < 1, flatShading=True,
                                        shininess=10)
        self.add(mc.SetObject(mg.TriangularMeshGeometry(vertices, faces), material, self.path(*path)))

    def transform(self, path, M):
        import meshcat.commands as mc

        self.add(mc.SetTransform(np.asarray(M, dtype=float), self.path(*path)))

    def line(self, path, points, color):
        import meshcat.commands as mc
        import meshcat.geometry as mg

        pts = np.asarray(points, dtype=np.float32).T
        self.add(mc.SetObject(mg.Line(mg.PointsGeometry(pts), mg.LineBasicMaterial(color=color, linewidth=2)),
                              path=self.path(*path)))

    def property(self, path, key, value):
        import meshcat.commands as mc

        self.add(mc.SetProperty(key, value, self.path(*path)))

    def key(self, path, t, position=None, quaternion=None, scale=None, visible=None):
        clip = self.animation.clips.setdefault(self.path(*path), None)
        if clip is None:
            import meshcat.animation as animation

            clip = self.animation.clips[self.path(*path)] = animation.AnimationClip(fps=1)
        t = float(t)
        if position is not None:
            clip.set_property(t, "position", "vector3", list(map(float, position)))
        if quaternion is not None:
            clip.set_property(t, "quaternion", "quaternion", quaternion)
        if scale is not None:
            clip.set_property(t, "scale", "vector3", list(map(float, scale)))
        if visible is not None:
            clip.set_property(t, "visible", "boolean", bool(visible))


def _frames(level):
    """Indices of the states to animate: strictly increasing times (the state before an impulse is
    dropped: positions don't jump at an impulse, only velocities)."""
    keep = np.flatnonzero(np.append(np.diff(level.time) > 0, True))
    if len(keep) > MAX_FRAMES:  # long simulations: evenly spaced key frames, the last one kept
        keep = keep[np.unique(np.linspace(0, len(keep) - 1, MAX_FRAMES).round().astype(int))]
    return keep


def _node_of_state(level, i):
    """The node (between states i and i+1) whose contacts are shown at state i."""
    return min(i, len(level.time) - 2)


_GEOMETRIES = {}  # robot name → RobotGeometry, for the process


def _draw_level(scene, level, prefix, offset):
    t0 = float(level.time[0])
    frames = _frames(level)
    times = level.time[frames] - t0
    shift = np.asarray(offset, dtype=float)
    robot = None
    com = level.com
    contact_pos = level.contact_positions
    if level.kind == "whole_body":
        robot = _GEOMETRIES.get(level.robot)
        if robot is None:
            robot = _GEOMETRIES[level.robot] = RobotGeometry(level.robot)
        nq = robot.robot.nq
        for name, _, _, v, f, color in robot.meshes:
            scene.mesh((prefix, "robot", name), v, f, color)
        for k, t in zip(frames, times):
            for (name, *_), M in zip(robot.meshes, robot.placements(level.xs[k, :nq])):
                scene.key((prefix, "robot", name), t, M[:3, 3] + shift, _quaternion(M[:3, :3]))
        if level.contact_frames:
            contact_pos = np.array([robot.frame_positions(level.xs[k, :nq], level.contact_frames)
                                    for k in range(len(level.time) - 1)]).reshape(-1, len(level.contact_frames), 3)
        if com is None:
            import locomo

            ev = locomo.ResidualEvaluator(locomo.ResidualCoMPosition(locomo.StateMultibody(robot.robot), np.zeros(3), 0))
            com = np.array([ev.calc(x).r.copy() for x in level.xs])
    height = float(np.clip(np.mean(com[:, 2]) if com is not None else 0.5, 0.15, 2.0))
    if com is not None:
        scene.line((prefix, "com_trace"), com + shift, COM_COLOR)
        v, f = sphere_mesh(0.08 if level.kind == "centroidal" else 0.025)
        scene.mesh((prefix, "com"), v, f, COM_COLOR if level.kind == "centroidal" else 0xd02020)
        for k, t in zip(frames, times):
            scene.key((prefix, "com"), t, position=com[k] + shift)
    if len(level.footstep_targets):
        r = 0.035 * height / 0.45  # ANYmal-sized discs for a 0.45 m CoM height
        v, f = frustum_mesh(r, r, -0.002, 0.002)
        for j, p in enumerate(level.footstep_targets):
            scene.mesh((prefix, "footstep_targets", str(j)), v, f, TARGET_COLOR)
            M = np.eye(4)
            M[:3, 3] = p + shift
            scene.transform((prefix, "footstep_targets", str(j)), M)
    if level.contact_force is not None and contact_pos is not None and len(level.contact_frames):
        force = level.contact_force
        norms = np.linalg.norm(np.nan_to_num(force), axis=2)
        f_max = float(norms.max()) if norms.size and norms.max() > 0 else 1.0
        length = 0.8 * height            # the largest force's arrow, m
        cone_height = 0.4 * height
        mu = level.friction_coefficient
        shaft = frustum_mesh(0.018 * height / 0.5, 0.018 * height / 0.5, 0.0, 1.0, 12)
        head = frustum_mesh(0.04 * height / 0.5, 0.0, 0.0, 0.09 * height / 0.5, 12)
        for j, frame in enumerate(level.contact_frames):
            scene.mesh((prefix, "forces", frame, "shaft"), *shaft, FORCE_COLOR)
            scene.mesh((prefix, "forces", frame, "head"), *head, FORCE_COLOR)
            if mu is not None:  # friction cone ‖f_t‖ ≤ μ f_n about the surface normal (z)
                scene.mesh((prefix, "cones", frame), *frustum_mesh(0.0, mu * cone_height, 0.0, cone_height),
                           CONE_COLOR, opacity=0.25)
            for k, t in zip(frames, times):
                node = _node_of_state(level, k)
                fk = force[node, j] if node >= 0 else np.full(3, np.nan)
                on = bool(level.contact_active[node, j]) if level.contact_active is not None else np.all(np.isfinite(fk))
                p = contact_pos[node, j] + shift
                n = float(np.linalg.norm(fk)) if np.all(np.isfinite(fk)) else 0.0
                show = on and n > 1e-6 * f_max
                R = _rotation_z_to(fk / n) if show else np.eye(3)
                L = max(length * n / f_max, 1e-4)
                q = _quaternion(R)
                scene.key((prefix, "forces", frame, "shaft"), t, p, q, [1.0, 1.0, L], show)
                scene.key((prefix, "forces", frame, "head"), t, p + R[:, 2] * L, q, None, show)
                if mu is not None:
                    scene.key((prefix, "cones", frame), t, p, [0.0, 0.0, 0.0, 1.0], None, on)
    points = [com] if com is not None else []
    if contact_pos is not None:
        points.append(contact_pos.reshape(-1, 3))
    if robot is not None:
        points.append(level.xs[:, :3])
    pts = np.vstack([p for p in points if len(p)]) + shift if points else shift[None]
    return pts[np.all(np.isfinite(pts), axis=1)], height


def build_scene(motion):
    """The meshcat commands (base64 msgpack, in order) and camera of a motion's animation."""
    scene = _Scene()
    bounds = []
    heights = []
    offset = np.zeros(3)
    for n, level in enumerate(motion.levels):
        prefix = level.label.replace(" ", "_")
        pts, height = _draw_level(scene, level, prefix, offset)
        bounds.append(pts)
        heights.append(height)
        if len(pts):
            offset = offset - [0.0, (pts[:, 1].max() - pts[:, 1].min()) + LEVEL_GAP + 0.5, 0.0]
    pts = np.vstack(bounds)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    for j, b in enumerate(motion.terrain_boxes):
        scene.mesh(("terrain", str(j)), *box_mesh(b[3:] / 2), TERRAIN_COLOR)
        M = np.eye(4)
        M[:3, 3] = b[:3]
        scene.transform(("terrain", str(j)), M)
        lo, hi = np.minimum(lo, b[:3] - b[3:] / 2), np.maximum(hi, b[:3] + b[3:] / 2)
    margin = 0.5 + 0.5 * max(heights)
    size = np.array([hi[0] - lo[0] + 2 * margin, hi[1] - lo[1] + 2 * margin, 0.02])
    ground = np.eye(4)
    ground[:3, 3] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -0.01]
    scene.mesh(("ground",), *box_mesh(size / 2), GROUND_COLOR)
    scene.transform(("ground",), ground)
    if scene.animation.clips:
        import meshcat.commands as mc

        # repeat for ever (msgpack carries inf; three.js LoopRepeat)
        scene.add(mc.SetAnimation(scene.animation, play=True, repetitions=float("inf")))
    center = (lo + hi) / 2
    center[2] = 0.5 * max(heights)
    # from the front (the robots walk along +x; the levels stand side by side along -y), far enough for the whole scene (both levels of an ADMM / simulated result)
    distance = 0.9 * max(float(np.linalg.norm(hi - lo)), 3 * max(heights))
    direction = np.array([1.0, -0.45 if len(motion.levels) == 1 else 0.0, 0.55])
    eye = center + direction / np.linalg.norm(direction) * distance
    return scene.commands, {"target": center.tolist(), "position": eye.tolist()}


TEMPLATE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; overflow: hidden; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#locomo-title {{ position: absolute; left: 8px; top: 6px; font: 13px sans-serif; color: #123;
                 background: rgba(255,255,255,0.6); padding: 2px 6px; border-radius: 3px; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="locomo-title">{title}</div>
<script>{viewer_js}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
function locomoCommand(b64) {{
  var s = atob(b64), a = new Uint8Array(s.length);
  for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
  viewer.handle_command_bytearray(a);
}}
var LOCOMO_COMMANDS = {commands};
LOCOMO_COMMANDS.forEach(locomoCommand);
LOCOMO_COMMANDS = null;
viewer.set_property(["Grid"], "visible", false);
viewer.set_property(["Axes"], "visible", false);
(function () {{
  // the camera lives in meshcat's y-up frame: world (x, y, z) -> (x, z, -y)
  var cam = {camera};
  var p = cam.position, t = cam.target;
  viewer.camera.position.set(p[0], p[2], -p[1]);
  viewer.controls.target.set(t[0], t[2], -t[1]);
  viewer.controls.update();
  viewer.set_dirty();
}})();
window.locomoDuration = {duration};
window.locomoReady = true;
</script>
</body>
</html>
"""


def viewer_js():
    meshcat = _import_meshcat()

    path = os.path.join(os.path.dirname(meshcat.__file__), "viewer", "dist", "main.min.js")
    with open(path, encoding="utf-8") as f:
        return f.read().replace("</script", "<\\/script")


def html_document(motion):
    commands, camera = build_scene(motion)
    title = f"locomo: {motion.name} ({motion.kind.replace('_', '-')}"
    title += ", " + " | ".join(lv.label for lv in motion.levels) + ")" if len(motion.levels) > 1 else ")"
    duration = max(lv.duration for lv in motion.levels)
    return TEMPLATE.format(title=html.escape(title), viewer_js=viewer_js(), commands=json.dumps(commands),
                           camera=json.dumps(camera), duration=json.dumps(duration))


def write_html(motion, path):
    """Writes the animation to `path` (atomically) and returns the path."""
    document = html_document(motion)
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise ResultsError(f"'{directory}' is not a folder (for the HTML file '{path}')")
    return atomic_write(path, lambda f: f.write(document), error=ResultsError, what="HTML view")
