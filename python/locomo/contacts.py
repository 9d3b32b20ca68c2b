"""Contact sequences: phases with durations and active contacts (thesis ch. 2 and 4: the contact plan
is an input shared by the centroidal and the whole-body problems, on one time grid).

>>> seq = ContactSequence([
...     Phase(0.4, [Contact("LF_FOOT", p_lf), Contact("RF_FOOT", p_rf)]),
...     Phase(0.3, [Contact("LF_FOOT", p_lf)]),
... ], robot=locomo.robots.load("anymal"))
>>> seq.save("plan.json"); seq = ContactSequence.load("plan.json", robot=robot)
>>> grid = seq.knots(0.01)          # grid.times, grid.phase (phase index of each knot)

A contact is a frame, its SE(3) placement in the world (4×4 or (R, p)), a kind — "3d" (point contact,
friction cone with μ) or "6d" (surface contact: a rectangular sole of half-sizes (hx, hy) in the
frame's x-y plane, wrench cone with μ). :func:`from_gait` reads the sequence from a whole-body gait
builder's nodes (locomo.gaits) and the states of a trajectory, so both levels share it.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from typing import Iterable, NamedTuple, Sequence

import numpy as np

__all__ = ["Contact", "Phase", "ContactSequence", "Knots", "ContactSequenceError", "from_gait"]

FORMAT = "locomo.contact_sequence/1"
KINDS = ("3d", "6d")
_ROTATION_TOL = 1e-6   # ‖RᵀR − I‖∞ and |det R − 1| allowed in a placement
_GRID_TOL = 1e-9       # relative: a duration must be a whole number of time steps up to this


class ContactSequenceError(ValueError):
    """A contact sequence (or its file) that is not valid; the message names the field."""


def _placement(value, where):
    """4×4 homogeneous matrix from a 4×4 array or an (R, p) pair; checked finite and rigid."""
    try:
        if isinstance(value, (tuple, list)) and len(value) == 2 and np.shape(value[0]) == (3, 3):
            R = np.asarray(value[0], dtype=float)
            p = np.asarray(value[1], dtype=float).reshape(-1)
            if p.shape != (3,):
                raise ContactSequenceError(f"{where}: the translation p must have 3 entries, got {p.size}")
            M = np.eye(4)
            M[:3, :3], M[:3, 3] = R, p
        else:
            M = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        if isinstance(e, ContactSequenceError):
            raise
        raise ContactSequenceError(f"{where}: a placement is a 4×4 matrix or (R, p), got {value!r}") from None
    if M.shape != (4, 4):
        raise ContactSequenceError(f"{where}: a placement is a 4×4 matrix or (R, p), got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ContactSequenceError(f"{where}: the placement is not finite")
    if np.max(np.abs(M[3] - [0, 0, 0, 1])) > 0:
        raise ContactSequenceError(f"{where}: the placement's last row must be [0, 0, 0, 1], got {M[3].tolist()}")
    R = M[:3, :3]
    if np.max(np.abs(R.T @ R - np.eye(3))) > _ROTATION_TOL or abs(np.linalg.det(R) - 1) > _ROTATION_TOL:
        raise ContactSequenceError(f"{where}: the placement's rotation is not a rotation matrix (RᵀR ≠ I or det ≠ 1)")
    M.setflags(write=False)
    return M


@dataclass(frozen=True, eq=False)
class Contact:
    """An active contact: `frame` at `placement` (world, 4×4 or (R, p)), kind "3d" or "6d", friction
    coefficient `mu` > 0, and for "6d" the sole's `half_size` (hx, hy) > 0 in the frame's x-y plane."""

    frame: str
    placement: object = None
    kind: str = "3d"
    mu: float = 0.7
    half_size: object = None

    def __post_init__(self):
        where = f"contact {self.frame!r}"
        if not isinstance(self.frame, str) or not self.frame:
            raise ContactSequenceError(f"contact frame must be a non-empty string, got {self.frame!r}")
        placement = np.eye(4) if self.placement is None else self.placement
        object.__setattr__(self, "placement", _placement(placement, f"{where} placement"))
        if self.kind not in KINDS:
            raise ContactSequenceError(f"{where} kind must be one of {KINDS}, got {self.kind!r}")
        try:
            if isinstance(self.mu, bool):
                raise TypeError
            mu = float(self.mu)
        except (TypeError, ValueError):
            raise ContactSequenceError(f"{where} mu must be a number, got {self.mu!r}") from None
        if not (math.isfinite(mu) and mu > 0):
            raise ContactSequenceError(f"{where} mu must be > 0 and finite, got {self.mu!r}")
        object.__setattr__(self, "mu", mu)
        if self.kind == "6d":
            if self.half_size is None:
                raise ContactSequenceError(f"{where} half_size (hx, hy) is required for a 6d contact")
            try:
                hs = np.asarray(self.half_size, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise ContactSequenceError(f"{where} half_size must be two numbers, got {self.half_size!r}") from None
            if hs.shape != (2,) or not np.all(np.isfinite(hs)) or not np.all(hs > 0):
                raise ContactSequenceError(f"{where} half_size must be two finite numbers > 0, got {self.half_size!r}")
            object.__setattr__(self, "half_size", (float(hs[0]), float(hs[1])))
        elif self.half_size is not None:
            raise ContactSequenceError(f"{where} half_size applies to 6d contacts only (kind is 3d)")

    @property
    def rotation(self) -> np.ndarray:
        return self.placement[:3, :3]

    @property
    def position(self) -> np.ndarray:
        return self.placement[:3, 3]

    def to_dict(self) -> dict:
        d = {"frame": self.frame, "kind": self.kind, "mu": self.mu,
             "rotation": self.rotation.tolist(), "position": self.position.tolist()}
        if self.half_size is not None:
            d["half_size"] = list(self.half_size)
        return d

    @classmethod
    def from_dict(cls, d, where="contact"):
        if not isinstance(d, dict):
            raise ContactSequenceError(f"{where} must be an object, got {type(d).__name__}")
        unknown = set(d) - {"frame", "kind", "mu", "rotation", "position", "half_size"}
        if unknown:
            raise ContactSequenceError(f"{where}: unknown field(s) {sorted(unknown)}")
        for key in ("frame", "position"):
            if key not in d:
                raise ContactSequenceError(f"{where}: missing field '{key}'")
        rotation = d.get("rotation", np.eye(3).tolist())
        if np.shape(rotation) != (3, 3):
            raise ContactSequenceError(f"{where} rotation must be 3×3, got {rotation!r}")
        return cls(d["frame"], (rotation, d["position"]), d.get("kind", "3d"), d.get("mu", 0.7),
                   d.get("half_size"))

    def __eq__(self, other):
        return (isinstance(other, Contact) and self.frame == other.frame and self.kind == other.kind
                and self.mu == other.mu and self.half_size == other.half_size
                and np.array_equal(self.placement, other.placement))

    def __repr__(self):
        extra = f", half_size={self.half_size}" if self.half_size else ""
        return f"Contact({self.frame!r}, p={np.round(self.position, 4).tolist()}, kind={self.kind!r}, mu={self.mu}{extra})"


@dataclass(frozen=True)
class Phase:
    """`duration` seconds (> 0) with the `contacts` active (none: a flight phase)."""

    duration: float
    contacts: tuple = ()

    def __post_init__(self):
        try:
            if isinstance(self.duration, bool):
                raise TypeError
            duration = float(self.duration)
        except (TypeError, ValueError):
            raise ContactSequenceError(f"phase duration must be a number, got {self.duration!r}") from None
        if not (math.isfinite(duration) and duration > 0):
            raise ContactSequenceError(f"phase duration must be > 0 and finite, got {self.duration!r}")
        object.__setattr__(self, "duration", duration)
        if isinstance(self.contacts, (Contact, str, dict)):
            raise ContactSequenceError("phase contacts must be a list of Contact")
        contacts = tuple(self.contacts)
        seen = set()
        for c in contacts:
            if not isinstance(c, Contact):
                raise ContactSequenceError(f"phase contacts must be Contact objects, got {type(c).__name__}")
            if c.frame in seen:
                raise ContactSequenceError(f"phase contacts: frame {c.frame!r} appears twice")
            seen.add(c.frame)
        object.__setattr__(self, "contacts", contacts)

    @property
    def frames(self) -> list:
        return [c.frame for c in self.contacts]

    def contact(self, frame) -> Contact:
        for c in self.contacts:
            if c.frame == frame:
                return c
        raise KeyError(f"frame {frame!r} is not in contact in this phase (active: {self.frames})")


class Knots(NamedTuple):
    """The time grid of a sequence: knot k starts at times[k], lies in phase phase[k] and lasts dt."""

    times: np.ndarray
    phase: np.ndarray
    dt: float


class ContactSequence:
    """Phases in time order. `robot` (a locomo.Robot, or any object with has_frame(name), or a list of
    frame names) checks that every contact frame exists."""

    def __init__(self, phases: Iterable[Phase], robot=None):
        if isinstance(phases, Phase):
            raise ContactSequenceError("phases must be a list of Phase")
        self.phases = tuple(phases)
        if not self.phases:
            raise ContactSequenceError("phases: a contact sequence needs at least one phase")
        for i, ph in enumerate(self.phases):
            if not isinstance(ph, Phase):
                raise ContactSequenceError(f"phases[{i}] must be a Phase, got {type(ph).__name__}")
        if robot is not None:
            self.check_frames(robot)

    # ------------------------------------------------------------------ queries
    def __len__(self):
        return len(self.phases)

    def __getitem__(self, i) -> Phase:
        return self.phases[i]

    def __iter__(self):
        return iter(self.phases)

    def __eq__(self, other):
        return isinstance(other, ContactSequence) and self.phases == other.phases

    def __repr__(self):
        return f"ContactSequence({len(self)} phases, {self.duration:.4g} s, frames {self.frames})"

    @property
    def duration(self) -> float:
        return float(sum(ph.duration for ph in self.phases))

    @property
    def start_times(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum([ph.duration for ph in self.phases])[:-1]])

    @property
    def frames(self) -> list:
        """Every frame in contact at some time, in order of first appearance."""
        out = []
        for ph in self.phases:
            out += [f for f in ph.frames if f not in out]
        return out

    def phase_at(self, t: float) -> int:
        """Index of the phase active at time t (a boundary belongs to the phase that starts there)."""
        if not (math.isfinite(t) and 0 <= t <= self.duration):
            raise ValueError(f"t must be in [0, {self.duration}], got {t}")
        return int(min(np.searchsorted(self.start_times, t, side="right") - 1, len(self) - 1))

    def check_frames(self, robot):
        if isinstance(robot, (list, tuple, set)):
            names = set(robot)
            has = names.__contains__
        elif hasattr(robot, "has_frame"):
            has = robot.has_frame
        else:
            raise TypeError(f"robot must be a locomo.Robot or a list of frame names, got {type(robot).__name__}")
        for i, ph in enumerate(self.phases):
            for c in ph.contacts:
                if not has(c.frame):
                    name = getattr(robot, "name", "")
                    raise ContactSequenceError(f"phases[{i}]: unknown frame {c.frame!r}"
                                               + (f" for robot {name!r}" if name else ""))

    def knots(self, dt: float) -> Knots:
        """The time grid with step dt shared by the centroidal and the whole-body problems: every phase
        lasts a whole number of steps (else ContactSequenceError naming the phase)."""
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise ValueError(f"dt must be a number, got {dt!r}") from None
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0 and finite, got {dt}")
        counts = []
        for i, ph in enumerate(self.phases):
            n = round(ph.duration / dt)
            if n < 1 or abs(n * dt - ph.duration) > _GRID_TOL * max(ph.duration, 1.0) + 1e-12:
                raise ContactSequenceError(f"phases[{i}] duration {ph.duration} is not a whole number of "
                                           f"time steps dt = {dt}")
            counts.append(n)
        phase = np.repeat(np.arange(len(self.phases)), counts)
        starts = np.repeat(self.start_times, counts)
        offsets = np.concatenate([np.arange(n) for n in counts]) * dt
        return Knots(starts + offsets, phase, dt)

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict:
        return {"format": FORMAT,
                "phases": [{"duration": ph.duration, "contacts": [c.to_dict() for c in ph.contacts]}
                           for ph in self.phases]}

    @classmethod
    def from_dict(cls, d, robot=None) -> "ContactSequence":
        if not isinstance(d, dict):
            raise ContactSequenceError(f"a contact sequence is a JSON object, got {type(d).__name__}")
        if d.get("format") != FORMAT:
            raise ContactSequenceError(f"format must be {FORMAT!r}, got {d.get('format')!r}")
        phases_in = d.get("phases")
        if not isinstance(phases_in, list):
            raise ContactSequenceError("phases must be a list")
        phases = []
        for i, p in enumerate(phases_in):
            if not isinstance(p, dict) or "duration" not in p:
                raise ContactSequenceError(f"phases[{i}] must be an object with a duration")
            contacts = p.get("contacts", [])
            if not isinstance(contacts, list):
                raise ContactSequenceError(f"phases[{i}].contacts must be a list")
            try:
                phases.append(Phase(p["duration"], [Contact.from_dict(c, f"phases[{i}].contacts[{j}]")
                                                     for j, c in enumerate(contacts)]))
            except ContactSequenceError as e:
                msg = str(e)
                raise ContactSequenceError(msg if msg.startswith("phases[") else f"phases[{i}]: {msg}") from None
        return cls(phases, robot)

    def save(self, path):
        """Writes the sequence as JSON atomically (temporary file in the same folder, then rename)."""
        from ._files import atomic_write_json

        return atomic_write_json(path, self.to_dict(), ContactSequenceError, "contact sequence")

    @classmethod
    def load(cls, path, robot=None) -> "ContactSequence":
        path = os.fspath(path)
        try:
            with open(path) as f:
                d = json.load(f)
        except OSError as e:
            raise ContactSequenceError(f"can't read contact sequence '{path}': {e.strerror or e}") from e
        except ValueError as e:
            raise ContactSequenceError(f"'{path}' is not valid JSON: {e}") from e
        try:
            return cls.from_dict(d, robot)
        except ContactSequenceError as e:
            raise ContactSequenceError(f"'{path}': {e}") from None


# ---------------------------------------------------------------------- from the whole-body gaits
def _frame_placement(state, frame, x):
    import pinocchio
    import locomo

    p = locomo.ResidualEvaluator(locomo.ResidualFrameTranslation(state, frame, np.zeros(3), 0)).calc(x).r
    # ResidualFrameRotation is log3(R_refᵀ R); with R_ref = I it is log3(R).
    w = locomo.ResidualEvaluator(locomo.ResidualFrameRotation(state, frame, np.eye(3), 0)).calc(x).r
    M = np.eye(4)
    M[:3, :3] = pinocchio.exp3(np.asarray(w, dtype=float))
    M[:3, 3] = p
    return M


def from_gait(builder, nodes: Sequence, xs: Sequence) -> ContactSequence:
    """The contact sequence of a gait built by locomo.gaits (`builder.walking(...)`, `trotting`, …).

    nodes: the builder's node list (its last node is the terminal node and takes no time); xs: one
    state per node (len(nodes) states, e.g. a solver's xs), from which each contact's placement is read
    at the knot where the contact begins (a contact that stays active keeps its placement across
    phases). Consecutive support nodes with the same active contacts form one phase of
    Σ dt; a touchdown (impulse) node takes no time and starts the next phase. The sequence's knots(dt)
    are then the problem's running support nodes, one to one.
    """
    from locomo import gaits

    if not isinstance(builder, gaits.GaitBuilder):
        raise TypeError(f"builder must be a locomo.gaits builder (QuadrupedGait, BipedGait), "
                        f"got {type(builder).__name__}")
    nodes = list(nodes)
    if len(nodes) < 2:
        raise ValueError(f"nodes must hold at least 2 nodes (running + terminal), got {len(nodes)}")
    xs = [np.asarray(x, dtype=float) for x in xs]
    if len(xs) != len(nodes):
        raise ValueError(f"xs must hold one state per node ({len(nodes)}), got {len(xs)}")
    nx = builder.state.nx
    for i, x in enumerate(xs):
        if x.shape != (nx,) or not np.all(np.isfinite(x)):
            raise ValueError(f"xs[{i}] must be a finite state of size {nx}")
    kind = "6d" if hasattr(builder, "foot_half_size") else "3d"
    half = tuple(float(h) for h in builder.foot_half_size) if kind == "6d" else None
    suffix = "_contact"

    phases = []
    current = None         # (frames tuple, duration)
    placements = {}        # frame → placement while it stays in contact
    for i, node in enumerate(nodes[:-1]):
        if hasattr(node, "impulses"):        # touchdown: no duration
            continue
        if not hasattr(node, "differential") or not hasattr(node.differential, "contacts"):
            raise ValueError(f"nodes[{i}] is not a gait support node ({type(node).__name__})")
        frames = tuple(n[: -len(suffix)] if n.endswith(suffix) else n
                       for n in node.differential.contacts.active_names)
        if current is not None and frames == current[0]:
            current[1].append(float(node.dt))
            continue
        if current is not None:
            phases.append(current)
        placements = {f: placements[f] if f in placements else _frame_placement(builder.state, f, xs[i])
                      for f in frames}
        current = [frames, [float(node.dt)], dict(placements)]
    phases.append(current)
    # n·dt (exact for the usual steps) rather than a running sum, so that knots(dt) finds n again
    duration = [len(d) * d[0] if len(set(d)) == 1 else math.fsum(d) for _, d, _ in phases]
    return ContactSequence([Phase(t, [Contact(f, pl[f], kind, builder.mu, half) for f in frames])
                            for (frames, _, pl), t in zip(phases, duration)], builder.robot)
