"""Method 1, the macroscopic transformation (docs/model.md section 3) as a target: the pattern's
goals and the path through its primitives (:func:`planner.macroscopic.macroscopic_transform`),
which method 1's own planner follows. It needs a polygon start (its primitives n, r, e)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from planner.errors import InvalidInputError
from planner.macroscopic import Angle, macroscopic_transform
from planner.targets.registry import TargetInput, TargetPoints, target_kind


@dataclass(frozen=True)
class MacroscopicTarget:
    """Method 1: shaping radii (m; s_x may be ``"auto"``); ``rotation`` and
    ``corrective_rotation`` in rad, ``"auto"``, or None (none)."""

    shaping_radii: tuple[float | Literal["auto"], float]
    rotation: Angle = "auto"
    corrective_rotation: Angle | None = "auto"


@target_kind(MacroscopicTarget, "macroscopic")
def macroscopic_target(target: MacroscopicTarget, given: TargetInput) -> TargetPoints:
    if given.start_formation is None:
        raise InvalidInputError(
            "start", "the macroscopic method needs a polygon start (its primitives n, r, e)"
        )
    res = macroscopic_transform(
        given.start_formation,
        target.shaping_radii,
        robot_radius=given.robot_radius,
        rotation=target.rotation,
        corrective_rotation=target.corrective_rotation,
        deadline=given.deadline,
    )
    details = {
        "rotation_deg": math.degrees(res.rotation),
        "corrective_rotation_deg": math.degrees(res.corrective_rotation),
        "deflation_min_separation": res.min_separation,
    }
    return TargetPoints(res.goals, details, path=res.path, warnings=res.warnings)


__all__ = ["MacroscopicTarget", "macroscopic_target"]
