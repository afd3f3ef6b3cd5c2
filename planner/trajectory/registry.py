"""The planners' registry: a planner is a function ``(Problem, PlanOptions) -> PlanResult`` in
its own module, added with :func:`register` under a name, a cost rank (``auto`` tries lower ranks
first) and, if it only suits some problems (the identity, method 1's own path), a ``why_not`` that
says why it does not apply to a problem. :data:`PLANNER_MODULES` lists the modules; they are
imported on first use (:func:`load_planners`) so that importing ``planner`` stays cheap.

Adding a planner: one module with a ``@register`` function, and its name in
:data:`PLANNER_MODULES`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

from planner.problem import PlanResult, Problem
from planner.trajectory.options import PlanOptions

PlannerFn = Callable[[Problem, PlanOptions], PlanResult]
#: None if the planner applies to the problem, else why not, in words a user can act on.
WhyNotFn = Callable[[Problem], str | None]


def applies_always(problem: Problem) -> str | None:
    return None


@dataclass(frozen=True)
class PlannerEntry:
    name: str
    fn: PlannerFn
    cost_rank: int  # auto tries lower ranks first
    description: str
    why_not: WhyNotFn = applies_always


PLANNERS: dict[str, PlannerEntry] = {}


def register(
    name: str, cost_rank: int, description: str, why_not: WhyNotFn = applies_always
) -> Callable[[PlannerFn], PlannerFn]:
    """Decorator adding a planner to the registry under ``name``; ``auto`` skips it where
    ``why_not(problem)`` gives a reason, and naming it there raises InvalidInputError."""

    def wrap(fn: PlannerFn) -> PlannerFn:
        PLANNERS[name] = PlannerEntry(name, fn, cost_rank, description, why_not)
        return fn

    return wrap


def available_methods() -> list[str]:
    """Every planner name, in the order ``auto`` tries them (skipping those whose ``why_not``
    objects to the problem)."""
    return [e.name for e in sorted(PLANNERS.values(), key=lambda e: e.cost_rank)]


#: Planner modules, imported on first use so that importing ``planner`` stays cheap.
PLANNER_MODULES = (
    "planner.trajectory.identity",
    "planner.trajectory.pattern",
    "planner.trajectory.straight",
    "planner.trajectory.overpass",
    "planner.trajectory.timing",
    "planner.trajectory.lanes",
    "planner.trajectory.scp",
    "planner.trajectory.nlp",
)


def load_planners() -> None:
    """Import every module of :data:`PLANNER_MODULES`, so each has registered its planners."""
    for name in PLANNER_MODULES:
        importlib.import_module(name)


__all__ = [
    "PLANNERS",
    "PLANNER_MODULES",
    "PlannerEntry",
    "PlannerFn",
    "WhyNotFn",
    "available_methods",
    "load_planners",
    "register",
]
