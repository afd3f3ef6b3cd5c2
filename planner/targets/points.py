"""Explicit goals (docs/model.md section 2): the target is a set of points, and the assignment
(``min_sum`` by default) decides which robot takes which. A polygon target is these points too,
made at the edge from its primitives."""

from __future__ import annotations

from dataclasses import dataclass

from planner._types import FloatArray
from planner.targets.registry import TargetInput, TargetPoints, target_kind
from planner.validation import as_points


@dataclass(frozen=True)
class PointsTarget:
    """Explicit goals (M, D) m, D = 2 or 3; the assignment decides who takes which."""

    points: FloatArray


@target_kind(PointsTarget, "points", assignment="min_sum")
def points_target(target: PointsTarget, given: TargetInput) -> TargetPoints:
    return TargetPoints(as_points(target.points, "target.points", dims=(2, 3)))


__all__ = ["PointsTarget", "points_target"]
