"""Learned kinematic-feasibility measures (thesis ch. 2): GMMs of the CoM position in each
end-effector's frame, learned from collision-free configurations sampled within the joint limits.

>>> from locomo import feasibility
>>> m = feasibility.load("talos", "left_sole_link")      # shipped with the package
>>> m.log_density([0.0, 0.0, 0.9]), m.gradient([0.0, 0.0, 0.9])
>>> result = feasibility.learn("anymal", samples=20000, seed=0, out="models/")   # or `locomo feasibility learn`

Heavy dependencies (pinocchio's geometry, scikit-learn, matplotlib) load only when used.
"""
from __future__ import annotations

import functools
import json
import os
import re
import time
from dataclasses import dataclass
from importlib import resources

from .model import FORMAT, FeasibilityModel, FeasibilityModelError, feasibility_cost

__all__ = ["FeasibilityModel", "FeasibilityModelError", "feasibility_cost", "load", "available", "learn",
           "LearnResult", "model_filename", "phase_cost"]

DEFAULT_SAMPLES = 20000
MAX_SAMPLES = 1_000_000   # the KDE's cost grows with samples × Monte-Carlo draws


def model_filename(robot: str, frame: str) -> str:
    return f"{robot}__{frame}.json"


def _shipped():
    return resources.files(__name__).joinpath("models")


def available() -> dict:
    """robot → frames with a shipped model."""
    out = {}
    for entry in _shipped().iterdir():
        m = re.fullmatch(r"(.+?)__(.+)\.json", entry.name)
        if m:
            out.setdefault(m.group(1), []).append(m.group(2))
    return {r: sorted(f) for r, f in sorted(out.items())}


def load(robot: str, frame: str, directory=None) -> FeasibilityModel:
    """The model of `frame` of `robot`: shipped with the package (see :func:`available`), or from a
    folder written by :func:`learn` / `locomo feasibility learn --out DIR`. ValueError naming what is
    known. Models are immutable and cached."""
    return _load(str(robot), str(frame), None if directory is None else os.path.abspath(os.fspath(directory)))


@functools.lru_cache(maxsize=64)
def _load(robot, frame, directory):
    if directory is not None:
        model = FeasibilityModel.load_file(os.path.join(directory, model_filename(robot, frame)))
        if (model.robot, model.frame) != (robot, frame):
            raise FeasibilityModelError(f"'{model_filename(robot, frame)}' in '{directory}' is the model of "
                                        f"{model.robot!r}/{model.frame!r}")
        return model
    models = available()
    if robot not in models:
        raise ValueError(f"no feasibility model for robot {robot!r} (shipped: {', '.join(models) or 'none'}); "
                         f"learn one with `locomo feasibility learn {robot}`")
    if frame not in models[robot]:
        raise ValueError(f"no feasibility model for frame {frame!r} of {robot!r} "
                         f"(shipped: {', '.join(models[robot])})")
    entry = _shipped().joinpath(model_filename(robot, frame))
    try:
        d = json.loads(entry.read_text())
    except ValueError as e:
        raise FeasibilityModelError(f"shipped model {entry.name} is not valid JSON: {e}") from e
    return FeasibilityModel.from_dict(d, entry.name)


def phase_cost(robot: str, phase, c, directory=None):
    """The feasibility cost −Σᵢ log pᵢ(Rᵢᵀ (c − pᵢ)) of the CoM c over the contacts of a
    locomo.contacts.Phase (every contact frame needs a model), with its gradient and PSD Hessian
    approximation (see :func:`feasibility_cost`). A flight phase costs 0."""
    contacts = getattr(phase, "contacts", None)
    if contacts is None:
        raise TypeError(f"phase must be a locomo.contacts.Phase, got {type(phase).__name__}")
    models = [load(robot, contact.frame, directory) for contact in contacts]
    return feasibility_cost(models, c, [contact.placement for contact in contacts])


@dataclass
class LearnResult:
    models: dict          # frame → chosen FeasibilityModel
    candidates: dict      # frame → [GMM with 1 … K_max components]
    samples: object       # sampling.Samples
    kdes: dict            # frame → scipy gaussian_kde
    files: list           # written model and plot files


def learn(robot: str, samples: int = DEFAULT_SAMPLES, seed: int = 0, frames=None, k_max: int | None = None,
          mc_samples: int | None = None, out=None, plots: bool = True, progress: bool = False) -> LearnResult:
    """Samples `samples` collision-free configurations of `robot`, fits a KDE and GMMs of 1…k_max
    components to the CoM in each frame, keeps the size chosen by KL(KDE‖GMM) (see fit.py), and, with
    `out`, writes DIR/<robot>__<frame>.json and the plots (DIR/<robot>__*.png)."""
    from . import fit, sampling

    if isinstance(samples, bool) or not isinstance(samples, int) or not 0 < samples <= MAX_SAMPLES:
        raise ValueError(f"samples must be an integer in [1, {MAX_SAMPLES}], got {samples!r}")
    k_max = fit.DEFAULT_K_MAX if k_max is None else k_max
    mc_samples = fit.DEFAULT_MC_SAMPLES if mc_samples is None else mc_samples
    if isinstance(k_max, bool) or not isinstance(k_max, int) or not 1 <= k_max <= 100:
        raise ValueError(f"k_max must be an integer in [1, 100], got {k_max!r}")
    if k_max > samples:
        raise ValueError(f"k_max ({k_max}) must not exceed samples ({samples})")
    if isinstance(mc_samples, bool) or not isinstance(mc_samples, int) or not 2 <= mc_samples <= MAX_SAMPLES:
        raise ValueError(f"mc_samples must be an integer in [2, {MAX_SAMPLES}], got {mc_samples!r}")
    if out is not None:
        out = os.fspath(out)
        if os.path.exists(out) and not os.path.isdir(out):
            raise ValueError(f"out '{out}' exists and is not a folder")
    sampler = sampling.KinematicSampler(robot, frames)
    drawn = sampler.sample(samples, seed, progress=progress)
    versions = _versions()
    models, candidates, kdes, files = {}, {}, {}, []
    for frame in sampler.frames:
        extra = {"robot_model": "fixed base, every joint uniform within its URDF limits",
                 "draws": drawn.draws, "rejected_self_collision": drawn.rejected,
                 "rejection_rate": drawn.rejection_rate, "collision_pairs": drawn.collision_pairs,
                 "collision_pairs_before_srdf": drawn.info["all_pairs"],
                 "sampling_time_s": drawn.seconds, "versions": versions,
                 "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        model, _, cands, kde = fit.fit_mixtures(drawn.com[frame], robot, frame, k_max, seed, mc_samples,
                                                progress, extra)
        models[frame], candidates[frame], kdes[frame] = model, cands, kde
    result = LearnResult(models, candidates, drawn, kdes, files)
    if out is not None:
        try:
            os.makedirs(out, exist_ok=True)
        except OSError as e:
            raise ValueError(f"out '{out}' can't be used as a folder: {e.strerror or e}") from e
        for frame, model in models.items():
            files.append(model.save(os.path.join(out, model_filename(robot, frame))))
        if plots:
            from . import plots as plotting

            files += plotting.write_all(result, out)
    return result


def _versions():
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("pin", "coal", "scikit-learn", "scipy", "numpy"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            pass
    return out
