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
    # optional: extra entries of the JSON summary (e.g. limit ratios, measures of the solution), from the solver
    summary: Optional[Callable[["locomo.Solver"], Dict[str, object]]] = None
    constrained: bool = False  # built with hard constraints (solve it with SolverCSQP)


@dataclass
class ScenarioEntry:
    name: str
    description: str
    build: Callable[..., Scenario]
    constrained: bool = False  # build(constrained=True) gives the hard-constrained variant


REGISTRY: Dict[str, ScenarioEntry] = {}


def scenario(name, description, constrained=False):
    def register(fn):
        REGISTRY[name] = ScenarioEntry(name, description, fn, constrained)
        return fn

    return register


def names():
    return sorted(REGISTRY)


def build(name, constrained=False, **options):
    if name not in REGISTRY:
        close = locomo.closest_names(name, names(), 3)
        raise ValueError(f"unknown scenario '{name}'; closest: {', '.join(close)} (see `locomo list`)")
    if constrained:
        if not REGISTRY[name].constrained:
            with_constraints = [n for n in names() if REGISTRY[n].constrained]
            raise ValueError(f"scenario '{name}' has no constrained variant (those with one: "
                             f"{', '.join(with_constraints)})")
        options["constrained"] = True
    return REGISTRY[name].build(**options)


from . import centroidal, legged, maneuvers, toys  # noqa: E402,F401  (registers the scenarios)
