"""Method 2, the Möbius transformation (docs/model.md section 4) as a target: the start mapped by
a Möbius map in the frame of :func:`planner.mobius.mobius_goals`, with a warning when the line it
gives is much longer than the robots need."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from planner._types import FloatArray
from planner.mobius import MapName, MobiusMap, mobius_goals
from planner.targets.registry import TargetInput, TargetPoints, target_kind


@dataclass(frozen=True)
class MobiusTarget:
    """Method 2 (docs/model.md section 4)."""

    map: MapName = "circle_to_line"
    variant: Literal["exact", "paper"] = "exact"
    magnification: float | Literal["auto"] = "auto"
    coefficients: MobiusMap | None = None
    line_offset: float = 1.0
    margin: float = 0.25
    line_angle: float | None = None  # rad; circle_to_line's line direction (None: horizontal)


#: A line of goals longer than this many times the evenly spaced line with its smallest gap is
#: worth a warning (the exact circle-to-line map spreads the line as n squared).
SPREAD_WARNING_RATIO = 4.0


def spread_warnings(goals: FloatArray) -> tuple[str, ...]:
    """A warning when collinear ``goals`` (N, 2) span much more than the same number of robots
    evenly spaced at their smallest gap would."""
    n = goals.shape[0]
    if n < 3:
        return ()
    centre = goals.mean(axis=0)
    _, _, vt = np.linalg.svd(goals - centre)
    along = (goals - centre) @ vt[0]
    order = np.sort(along)
    gaps = np.diff(order)
    span = float(order[-1] - order[0])
    even = float(gaps.min()) * (n - 1)
    if even <= 0 or span <= SPREAD_WARNING_RATIO * even:
        return ()
    return (
        f"the Möbius line is {span:.4g} m long, {span / even:.3g} times an evenly spaced line "
        f"of {n} robots with the same smallest gap ({even:.4g} m), so the plan takes long; "
        "a macroscopic target, explicit points or a smaller magnification give a shorter line",
    )


@target_kind(MobiusTarget, "mobius")
def mobius_target(target: MobiusTarget, given: TargetInput) -> TargetPoints:
    m = mobius_goals(
        given.start,
        target.map,
        robot_radius=given.robot_radius,
        variant=target.variant,
        magnification=target.magnification,
        margin=target.margin,
        custom=target.coefficients,
        line_offset=target.line_offset,
        line_angle=target.line_angle,
    )
    details = {
        "magnification": m.magnification,
        "pole_rotation_deg": math.degrees(m.pre_rotation),
        "local_scale": m.frame.scale,
    }
    return TargetPoints(m.goals, details, mobius=m, warnings=spread_warnings(m.goals))


__all__ = ["SPREAD_WARNING_RATIO", "MobiusTarget", "mobius_target", "spread_warnings"]
