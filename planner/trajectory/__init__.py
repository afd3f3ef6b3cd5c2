"""Trajectory planners behind one interface: :mod:`.options` (what a planner is given, the
verdict of the caller's check), :mod:`.registry` (``@register``, the planner modules) and
:mod:`.auto` (``plan_trajectory``: certify every plan, the ``auto`` loop)."""

from __future__ import annotations

from planner.trajectory.auto import plan_trajectory
from planner.trajectory.options import PlanOptions
from planner.trajectory.registry import PLANNERS, available_methods, load_planners, register

__all__ = [
    "PLANNERS",
    "PlanOptions",
    "available_methods",
    "load_planners",
    "plan_trajectory",
    "register",
]
