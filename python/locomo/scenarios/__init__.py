"""Scenarios: named problems that `locomo solve <name>` builds and solves.

Each scenario is a function returning a `Scenario` (problem + warm start + default solver settings).
Register new ones with `@scenario("name", "description")`.
"""
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional

import numpy as np

import locomo


@dataclass
class Scenario:
    name: str
    problem: "locomo.ShootingProblem"
    init_xs: List[np.ndarray] = field(default_factory=list)
    init_us: List[np.ndarray] = field(default_factory=list)
    max_iter: int = 100
    dt: Optional[float] = None
    # optional: extra arrays saved with the result (e.g. contact forces per node), from the solver
    extras: Optional[Callable[["locomo.Solver"], Dict[str, np.ndarray]]] = None
    # optional: extra entries of the JSON summary (e.g. measures of the solution), from the solver
    summary: Optional[Callable[["locomo.Solver"], Dict[str, object]]] = None


@dataclass
class ScenarioEntry:
    name: str
    description: str
    build: Callable[..., Scenario]


REGISTRY: Dict[str, ScenarioEntry] = {}


def scenario(name, description):
    def register(fn):
        REGISTRY[name] = ScenarioEntry(name, description, fn)
        return fn

    return register


def names():
    return sorted(REGISTRY)


def build(name, **options):
    if name not in REGISTRY:
        close = locomo.closest_names(name, names(), 3)
        raise ValueError(f"unknown scenario '{name}'; closest: {', '.join(close)} (see `locomo list`)")
    return REGISTRY[name].build(**options)


from . import centroidal, legged, maneuvers, toys  # noqa: E402,F401  (registers the scenarios)
