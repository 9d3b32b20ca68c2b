"""A results file as motions to draw: the schema of docs/viewer.md, checked and normalized.

Every kind of result becomes a :class:`Motion` with one or two :class:`Level` s. A level has states on
a time axis (`time`, seconds, non-decreasing; an impulse node takes no time), and per node (between two
states) the contacts: which feet touch (`contact_active`), their world-aligned forces (NaN when not in
contact) and, for centroidal levels, where they are (`contact_positions`).
"""
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from locomo import results
from locomo.results import ResultsError

KINDS = ("whole_body", "centroidal", "admm", "simulated")
HISTORY = ("cost", "stop", "gaps", "step")


@dataclass
class Level:
    """One motion to draw: a whole-body robot (xs = [q, v]) or a centroidal one (a CoM and forces)."""

    label: str
    kind: str                         # "whole_body" or "centroidal"
    time: np.ndarray                  # (N,) time of each state
    xs: np.ndarray                    # (N, nx)
    robot: Optional[str] = None       # a locomo.robots name (whole body)
    com: Optional[np.ndarray] = None  # (N, 3)
    contact_frames: List[str] = field(default_factory=list)
    contact_active: Optional[np.ndarray] = None     # (N-1, nf) bool
    contact_force: Optional[np.ndarray] = None      # (N-1, nf, 3) N, world-aligned, NaN if inactive
    contact_torque: Optional[np.ndarray] = None     # (N-1, nf, 3) N m (surface contacts) or None
    contact_positions: Optional[np.ndarray] = None  # (N-1, nf, 3) m (centroidal; whole body: from q)
    footstep_targets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    footstep_frames: List[str] = field(default_factory=list)
    us: Optional[List[np.ndarray]] = None           # per node controls (joint torques for whole body)
    torque_limit: Optional[np.ndarray] = None       # (nu,) N m
    friction_coefficient: Optional[float] = None
    linear_momentum: Optional[np.ndarray] = None    # (N, 3) kg m/s
    angular_momentum: Optional[np.ndarray] = None   # (N, 3) kg m²/s, about the CoM
    impulse_nodes: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))

    @property
    def duration(self):
        return float(self.time[-1] - self.time[0]) if len(self.time) else 0.0


@dataclass
class Motion:
    name: str
    kind: str
    levels: List[Level]
    history: Dict[str, np.ndarray] = field(default_factory=dict)  # solver per iteration (+ admm_*)
    terrain_boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))  # center (3), size (3)
    summary: dict = field(default_factory=dict)


def _fail(path, message):
    raise ResultsError(f"'{path}': {message}")


def _str(value):
    if value is None:
        return None
    a = np.asarray(value)
    if a.dtype.kind not in "US" or a.ndim != 0:
        return None
    return str(a)


def _array(path, arrays, key, shape, prefix=""):
    """arrays[prefix + key] as a float array of `shape` (None = any size), or None when absent."""
    name = prefix + key
    if name not in arrays:
        return None
    value = arrays[name]
    try:
        if isinstance(value, list):  # ragged per node: only the controls may be
            if shape is not None:
                _fail(path, f"'{name}' has entries of different sizes")
            return [np.asarray(v, dtype=float) for v in value]
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(path, f"'{name}' is not numeric")
    if shape is not None:
        if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
            want = "(" + ", ".join("·" if s is None else str(s) for s in shape) + ")"
            _fail(path, f"'{name}' has shape {a.shape}, expected {want}")
    return a


def _names(path, arrays, key, count=None):
    if key not in arrays:
        return None
    a = np.asarray(arrays[key])
    if a.dtype.kind not in "US" or a.ndim != 1:
        _fail(path, f"'{key}' must be a 1-D array of names")
    if count is not None and len(a) != count:
        _fail(path, f"'{key}' has {len(a)} names, expected {count}")
    return [str(s) for s in a]


def _time_axis(path, arrays, summary, prefix, n_states):
    """Times of the states: `time` (N,), else the cumulated `node_dt` (N-1,), else `dt` × index."""
    time = _array(path, arrays, "time", (n_states,), prefix)
    if time is not None:
        if not np.all(np.isfinite(time)) or np.any(np.diff(time) < 0):
            _fail(path, f"'{prefix}time' must be finite and non-decreasing")
        return time
    node_dt = _array(path, arrays, "node_dt", (n_states - 1,), prefix)
    if node_dt is not None:
        if not np.all(np.isfinite(node_dt)) or np.any(node_dt < 0):
            _fail(path, f"'{prefix}node_dt' must be finite and ≥ 0")
        return np.concatenate([[0.0], np.cumsum(node_dt)])
    dt = arrays.get(prefix + "dt", summary.get(prefix + "dt") if prefix else summary.get("dt"))
    try:
        dt = float(np.asarray(dt, dtype=float)) if dt is not None else None
    except (TypeError, ValueError):
        dt = None
    if dt is None or not (np.isfinite(dt) and dt > 0):
        _fail(path, f"no time axis: give '{prefix}time', '{prefix}node_dt' or a positive '{prefix}dt'")
    return dt * np.arange(n_states)


def _robot_name(path, arrays, summary):
    name = _str(arrays.get("robot")) or summary.get("robot")
    if name is None and summary.get("scenario"):  # files written before the robot was stored
        from locomo.scenarios import legged
        entry = legged.SCENARIOS.get(summary["scenario"])
        name = entry[0] if entry else None
    if name is None:
        return None
    from locomo import robots
    if name not in robots.names():
        _fail(path, f"unknown robot '{name}' (known: {', '.join(robots.names())})")
    return name


def _level(path, arrays, summary, kind, prefix, label):
    xs = arrays.get(prefix + "xs")
    if xs is None:
        _fail(path, f"no '{prefix}xs' (states) for the {label} level")
    xs = _array(path, arrays, "xs", (None, None), prefix)
    n = xs.shape[0]
    if n < 1 or not np.all(np.isfinite(xs)):
        _fail(path, f"'{prefix}xs' must have at least one state, all finite")
    level = Level(label=label, kind=kind, time=_time_axis(path, arrays, summary, prefix, n), xs=xs)
    if kind == "whole_body":
        level.robot = _robot_name(path, arrays, summary)
        if level.robot is None:
            _fail(path, "a whole-body result needs 'robot' (a locomo.robots name)")
        from locomo import robots
        nq_nv = robots.load(level.robot)
        if xs.shape[1] != nq_nv.nq + nq_nv.nv:
            _fail(path, f"'xs' has {xs.shape[1]} columns, robot '{level.robot}' needs nq + nv = "
                        f"{nq_nv.nq + nq_nv.nv}")
    com = _array(path, arrays, "com", (n, 3), prefix)
    if com is None and kind == "centroidal":
        if xs.shape[1] < 3:
            _fail(path, f"a centroidal result needs '{prefix}com' (N, 3) or xs = [c, ċ, L]")
        com = xs[:, :3]
    level.com = com
    if kind == "centroidal" and level.angular_momentum is None and xs.shape[1] == 9:
        level.angular_momentum = xs[:, 6:9]
    frames = _names(path, arrays, prefix + "contact_frame_names")
    if frames is None and prefix:
        frames = _names(path, arrays, "contact_frame_names")
    level.contact_frames = frames or []
    nf = len(level.contact_frames)
    force = _array(path, arrays, "contact_force_world", (n - 1, nf, 3), prefix)
    if force is not None and nf == 0:
        _fail(path, f"'{prefix}contact_force_world' needs '{prefix}contact_frame_names'")
    level.contact_force = force
    level.contact_torque = _array(path, arrays, "contact_torque_world", (n - 1, nf, 3), prefix)
    active = _array(path, arrays, "contact_active", (n - 1, nf), prefix)
    if active is None and force is not None:
        active = np.isfinite(force).all(axis=2)
    level.contact_active = None if active is None else active.astype(bool)
    level.contact_positions = _array(path, arrays, "contact_positions", (n - 1, nf, 3), prefix)
    if kind == "centroidal" and force is not None and level.contact_positions is None:
        _fail(path, f"a centroidal result with forces needs '{prefix}contact_positions' (N-1, nf, 3)")
    targets = _array(path, arrays, "footstep_targets", (None, 3), prefix)
    if targets is not None:
        level.footstep_targets = targets
        level.footstep_frames = _names(path, arrays, prefix + "footstep_frames", len(targets)) or []
    us = _array(path, arrays, "us", None, prefix)
    if us is not None:
        level.us = list(us) if isinstance(us, list) else [np.atleast_1d(u) for u in us]
    if kind == "whole_body":
        level.torque_limit = _array(path, arrays, "torque_limit", (None,), prefix)
    mu = _array(path, arrays, "friction_coefficient", (), prefix)
    if mu is None and prefix:
        mu = _array(path, arrays, "friction_coefficient", ())
    if mu is not None:
        if not (np.isfinite(mu) and mu > 0):
            _fail(path, f"'{prefix}friction_coefficient' must be > 0, got {float(mu)}")
        level.friction_coefficient = float(mu)
    for key in ("linear_momentum", "angular_momentum"):
        value = _array(path, arrays, key, (n, 3), prefix)
        if value is not None:
            setattr(level, key, value)
    node_dt = np.diff(level.time)
    level.impulse_nodes = np.flatnonzero(node_dt == 0) if n > 1 else np.zeros(0, dtype=int)
    return level


def _simulated_aliases(arrays, summary):
    """locomo.sim's names (t, xs_sim, xs_plan, us_sim; friction_mu in the summary) → the schema's."""
    arrays = dict(arrays)
    if "xs_sim" in arrays:
        arrays["xs"] = arrays["xs_sim"]
    if "t" in arrays and "time" not in arrays:
        arrays["time"] = arrays["t"]
    if "us_sim" in arrays:
        arrays["us"] = arrays["us_sim"]
    if "xs_plan" in arrays:
        arrays["plan_xs"] = arrays["xs_plan"]
        if arrays.get("time") is not None:
            arrays.setdefault("plan_time", arrays["time"])
    if "friction_coefficient" not in arrays and summary.get("friction_mu") is not None:
        arrays["friction_coefficient"] = np.array(float(summary["friction_mu"]))
    # a simulation that diverged ends on non-finite states: show it up to the last finite one
    try:
        xs = np.asarray(arrays["xs"], dtype=float)
    except (TypeError, ValueError):
        return arrays
    finite = np.all(np.isfinite(xs), axis=1) if xs.ndim == 2 else np.ones(0, bool)
    if xs.ndim == 2 and len(xs) > 1 and finite[0] and not finite.all():
        n = int(np.argmin(finite))
        for key in ("xs", "time", "plan_xs", "plan_time"):
            if key in arrays and np.ndim(arrays[key]) >= 1 and len(arrays[key]) == len(xs):
                arrays[key] = np.asarray(arrays[key])[:n]
        if "us" in arrays and len(arrays["us"]) >= n:
            arrays["us"] = arrays["us"][: n - 1]
    return arrays


def load_motion(path) -> Motion:
    """Reads and checks a results file → :class:`Motion` (ResultsError for bad or foreign files)."""
    arrays, summary = results.load(path)
    simulated = "xs_sim" in arrays or "xs_plan" in arrays  # locomo.sim writes no kind
    kind = _str(arrays.get("kind")) or summary.get("kind") or ("simulated" if simulated else "whole_body")
    if kind == "simulated":
        arrays = _simulated_aliases(arrays, summary)
    if kind not in KINDS:
        _fail(path, f"kind '{kind}' is not one of {', '.join(KINDS)}")
    name = summary.get("scenario") or summary.get("name") or str(path).rsplit("/", 1)[-1].rsplit(".", 1)[0]
    if kind == "centroidal":
        levels = [_level(path, arrays, summary, "centroidal", "", "centroidal")]
    elif kind == "admm":
        levels = [_level(path, arrays, summary, "whole_body", "", "whole body"),
                  _level(path, arrays, summary, "centroidal", "centroidal_", "centroidal")]
    elif kind == "simulated":
        levels = [_level(path, arrays, summary, "whole_body", "", "simulated")]
        if "plan_xs" in arrays:
            levels.append(_level(path, arrays, summary, "whole_body", "plan_", "plan"))
    else:
        levels = [_level(path, arrays, summary, "whole_body", "", "whole body")]
    history = {}
    for key in HISTORY:
        value = _array(path, arrays, "history_" + key, (None,))
        if value is not None:
            history[key] = value
    for key in sorted(arrays):
        if key.startswith("admm_") and not key.endswith("__lengths"):
            history[key] = _array(path, arrays, key, (None,))
    boxes = _array(path, arrays, "terrain_boxes", (None, 6))
    if boxes is not None and (not np.all(np.isfinite(boxes)) or np.any(boxes[:, 3:] <= 0)):
        _fail(path, "'terrain_boxes' rows are (center x, y, z, size x, y, z), finite, sizes > 0")
    return Motion(name=name, kind=kind, levels=levels, history=history,
                  terrain_boxes=np.zeros((0, 6)) if boxes is None else boxes, summary=summary)
