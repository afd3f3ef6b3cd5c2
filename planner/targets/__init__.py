"""Target kinds behind one registry (:mod:`planner.targets.registry`): each kind is a frozen
dataclass and the function that makes its target points, in its own module; ``resolve_goals``
looks a target's kind up by its type.

- :class:`PointsTarget` (points.py): explicit goals, ``min_sum`` assignment by default;
- :class:`ElementaryTarget` (elementary.py): rotation about the centroid or a robot, translation;
- :class:`MacroscopicTarget` (macroscopic.py): method 1, docs/model.md section 3;
- :class:`MobiusTarget` (mobius.py): method 2, docs/model.md section 4.
"""

from __future__ import annotations

from planner.targets.elementary import ElementaryTarget
from planner.targets.macroscopic import MacroscopicTarget
from planner.targets.mobius import MobiusTarget
from planner.targets.points import PointsTarget
from planner.targets.registry import TARGET_KINDS, TargetInput, TargetPoints, kind_of, target_kind

#: A target of any registered kind (importing this package registers them all; a new kind is
#: imported above and added here).
Target = PointsTarget | ElementaryTarget | MacroscopicTarget | MobiusTarget

__all__ = [
    "TARGET_KINDS",
    "ElementaryTarget",
    "MacroscopicTarget",
    "MobiusTarget",
    "PointsTarget",
    "Target",
    "TargetInput",
    "TargetPoints",
    "kind_of",
    "target_kind",
]
