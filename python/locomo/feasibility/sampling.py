"""Kinematic samples for the feasibility model (thesis ch. 2): configurations drawn uniformly within the
joint limits, self-colliding ones rejected (Pinocchio geometry from the URDF's collision meshes + coal,
minus the SRDF's disabled pairs), and the CoM expressed in each end-effector's frame.

The base is fixed: the CoM relative to an end-effector does not depend on where the base is.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import numpy as np

# End-effectors learned by default: the feet (robots.feet) plus, for Talos, the grippers (hand contacts
# on a handrail, thesis ch. 2 and 5).
EXTRA_END_EFFECTORS = {"talos": ("gripper_left_base_link", "gripper_right_base_link")}
MAX_DRAWS_PER_SAMPLE = 200   # give up (instead of looping for ever) when fewer than 0.5 % are free


def default_frames(robot: str) -> list:
    from locomo import robots

    return list(robots.info(robot).feet) + list(EXTRA_END_EFFECTORS.get(robot, ()))


@dataclass
class Samples:
    """CoM positions (n×3) in each end-effector frame, with how they were drawn."""

    robot: str
    com: dict                     # frame → (n, 3) array
    configurations: np.ndarray    # (n, nq) of the fixed-base model
    draws: int                    # configurations drawn (accepted + rejected)
    rejected: int                 # rejected for self-collision
    seconds: float
    collision_pairs: int
    seed: int
    info: dict = field(default_factory=dict)

    @property
    def rejection_rate(self) -> float:
        return self.rejected / self.draws if self.draws else 0.0


class KinematicSampler:
    """The fixed-base kinematic and collision model of a known robot (locomo.robots names)."""

    def __init__(self, robot: str, frames=None):
        import pinocchio as pin
        from locomo import robots

        spec = robots.info(robot)  # ValueError for unknown robots
        if spec.removed_subtrees:
            raise ValueError(f"robot {robot!r} is a reduced model (removed {list(spec.removed_subtrees)}); "
                             f"learn the full robot instead")
        root = robots.robots_dir()
        urdf, srdf = os.path.join(root, spec.urdf), os.path.join(root, spec.srdf)
        # URDFs name meshes package://example-robot-data/robots/…: the package folder is two levels up
        package_dir = os.path.dirname(os.path.dirname(root))
        self.robot = robot
        self.model = pin.buildModelFromUrdf(urdf)
        self.geometry = pin.buildGeomFromUrdf(self.model, urdf, pin.GeometryType.COLLISION,
                                              package_dirs=[package_dir])
        self.geometry.addAllCollisionPairs()
        self.all_pairs = len(self.geometry.collisionPairs)
        pin.removeCollisionPairs(self.model, self.geometry, srdf)
        self.data = self.model.createData()
        self.geometry_data = self.geometry.createData()
        self.frames = list(default_frames(robot) if frames is None else frames)
        if not self.frames:
            raise ValueError("frames must name at least one end-effector frame")
        self.frame_ids = []
        for f in self.frames:
            if not isinstance(f, str) or not self.model.existFrame(f):
                raise ValueError(f"unknown frame {f!r} for robot {robot!r}")
            self.frame_ids.append(self.model.getFrameId(f))
        if len(set(self.frames)) != len(self.frames):
            raise ValueError(f"frames must not repeat a frame, got {self.frames}")
        self._joint_slots = self._joint_sampling_slots()

    def _joint_sampling_slots(self):
        """(idx_q, kind, lower, upper) for each joint: 'bounded' (one coordinate, finite limits) or
        'continuous' (cos, sin of an angle uniform in [−π, π])."""
        slots = []
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        for j in range(1, self.model.njoints):
            jm = self.model.joints[j]
            iq = jm.idx_q
            if jm.nq == 1 and np.isfinite(lo[iq]) and np.isfinite(hi[iq]) and hi[iq] >= lo[iq]:
                slots.append((iq, "bounded", lo[iq], hi[iq]))
            elif jm.nq == 2 and jm.nv == 1:
                slots.append((iq, "continuous", -np.pi, np.pi))
            else:
                raise ValueError(f"joint {self.model.names[j]!r} ({jm.shortname()}) has no finite limits to "
                                 f"sample within")
        return slots

    def random_configurations(self, rng, n):
        q = np.empty((n, self.model.nq))
        for iq, kind, lo, hi in self._joint_slots:
            u = rng.uniform(lo, hi, n)
            if kind == "bounded":
                q[:, iq] = u
            else:
                q[:, iq], q[:, iq + 1] = np.cos(u), np.sin(u)
        return q

    def self_colliding(self, q) -> bool:
        import pinocchio as pin

        return bool(pin.computeCollisions(self.model, self.data, self.geometry, self.geometry_data, q, True))

    def always_colliding_pairs(self, rng, n) -> list:
        """(geometry, geometry) names of the pairs in collision in all of n random configurations."""
        import pinocchio as pin

        hits = np.zeros(len(self.geometry.collisionPairs), dtype=int)
        for q in self.random_configurations(rng, n):
            pin.computeCollisions(self.model, self.data, self.geometry, self.geometry_data, q, False)
            hits += [r.isCollision() for r in self.geometry_data.collisionResults]
        names = [o.name for o in self.geometry.geometryObjects]
        return [(names[p.first], names[p.second]) for p, h in zip(self.geometry.collisionPairs, hits) if h == n]

    def com_in_frames(self, q) -> np.ndarray:
        """(n_frames, 3): the CoM in each end-effector's frame, oMfᵢ⁻¹ · c."""
        import pinocchio as pin

        c = pin.centerOfMass(self.model, self.data, q, False)  # also runs the forward kinematics
        pin.updateFramePlacements(self.model, self.data)
        out = np.empty((len(self.frames), 3))
        for k, fid in enumerate(self.frame_ids):
            M = self.data.oMf[fid]
            out[k] = M.rotation.T @ (c - M.translation)
        return out

    def sample(self, n: int, seed: int = 0, progress: bool = False, batch: int = 256) -> Samples:
        """n collision-free configurations (uniform within the joint limits) and their CoM positions."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n <= 0:
            raise ValueError(f"samples must be an integer > 0, got {n!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer ≥ 0, got {seed!r}")
        from tqdm import tqdm

        rng = np.random.default_rng(seed)
        qs = np.empty((n, self.model.nq))
        com = np.empty((n, len(self.frames), 3))
        accepted = draws = 0
        t0 = time.perf_counter()
        with tqdm(total=n, desc=f"{self.robot}: collision-free samples", unit="q", disable=not progress,
                  leave=False) as bar:
            while accepted < n:
                if draws >= MAX_DRAWS_PER_SAMPLE * n:
                    always = self.always_colliding_pairs(np.random.default_rng(seed), 20)
                    hint = (f"; these pairs collide in every configuration tried, the SRDF should disable them: "
                            f"{', '.join(f'{a}/{b}' for a, b in always[:4])}" + (" …" if len(always) > 4 else "")
                            if always else "")
                    raise RuntimeError(f"only {accepted} of {draws} configurations of {self.robot!r} are free of "
                                       f"self-collision: check the SRDF's disabled pairs{hint}")
                for q in self.random_configurations(rng, batch):
                    draws += 1
                    if self.self_colliding(q):
                        continue
                    qs[accepted] = q
                    com[accepted] = self.com_in_frames(q)
                    accepted += 1
                    bar.update(1)
                    if accepted == n:
                        break
        seconds = time.perf_counter() - t0
        return Samples(self.robot, {f: com[:, k].copy() for k, f in enumerate(self.frames)}, qs, draws,
                       draws - n, seconds, len(self.geometry.collisionPairs), int(seed),
                       {"all_pairs": self.all_pairs})
