"""Trajectory planners behind one interface; see :mod:`planner.trajectory.base`."""

from __future__ import annotations

import importlib

from planner.trajectory.base import (
    PLANNERS,
    PlanOptions,
    available_methods,
    plan_trajectory,
    register,
)

#: Planner modules, imported on first use so that importing ``planner`` stays cheap.
PLANNER_MODULES = (
    "planner.trajectory.identity",
    "planner.trajectory.pattern",
    "planner.trajectory.straight",
    "planner.trajectory.timing",
    "planner.trajectory.lanes",
    "planner.trajectory.scp",
    "planner.trajectory.nlp",
)


def load_planners() -> None:
    for name in PLANNER_MODULES:
        importlib.import_module(name)


__all__ = [
    "PLANNERS",
    "PlanOptions",
    "available_methods",
    "load_planners",
    "plan_trajectory",
    "register",
]
