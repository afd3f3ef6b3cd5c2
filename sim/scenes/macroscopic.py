"""Method 1 as a scene (paper, section IV and Figure 3), driven by the product's own method.

The product plans every leg and certifies it; the slots run the plans and the robots follow:

1. ``polygon_to_line``: :func:`planner.transformation.plan_transformation` with a
   :class:`~planner.targets.MacroscopicTarget` (shaping radii ``(s_x, 0)``, ``s_x`` "auto"
   by default, rotation and corrective rotation "auto"), so :func:`planner.macroscopic.
   macroscopic_transform` chooses the offset, the inflation of ``s_x`` and the corrective rotation,
   and the ``formation`` planner times the pattern's own path;
2. ``translate``: the line passes a tunnel (the product's elementary translation, planned around
   the walls);
3. ``line_to_polygon``: method 1's path played backwards (corrective rotation undone, inflation
   of ``s_y``, rotation back), timed by the ``formation`` planner.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from planner.formation import Formation
from planner.pattern_path import MacroscopicPath
from planner.problem import Problem
from planner.targets import MacroscopicTarget
from planner.trajectory import PlanOptions, plan_trajectory
from planner.transformation import (
    TransformationRequest,
    TransformationResult,
)
from planner.validation import closest_pair
from sim.scenes.scripted import (
    PLAN_TIME_LIMIT_S,
    Leg,
    certified_leg,
    run_legs,
    transformation_leg,
    translation_leg,
)
from sim.scenes.swarm import Progress, SceneResult, SwarmParams
from sim.scenes.walls import tunnel_walls

#: The registry planner that follows method 1's own path.
PATTERN_PLANNER = "formation"


def macroscopic_request(
    n: int, p: SwarmParams, s_x: float | Literal["auto"] = "auto"
) -> TransformationRequest:
    """Method 1 from a regular n-gon of the formation radius at the origin onto a line along x:
    shaping radii ``(s_x, 0)``, rotation and corrective rotation chosen by the product."""
    formation = Formation(n, p.formation_radius)
    return TransformationRequest(
        start=formation.positions(),
        target=MacroscopicTarget(shaping_radii=(s_x, 0.0)),
        robot=p.slot_limits(),
        start_formation=formation,
        time_limit_s=PLAN_TIME_LIMIT_S,
    )


def macroscopic_to_line(
    n: int, p: SwarmParams, s_x: float | Literal["auto"] = "auto"
) -> tuple[Leg, TransformationResult]:
    """The product's method-1 plan from the n-gon to the line, as the leg ``polygon_to_line``
    (details: rotation, corrective rotation, the line's ``s_x``, gap and half-length)."""
    leg, result = transformation_leg("polygon_to_line", macroscopic_request(n, p, s_x))
    path = result.goals.pattern_path
    if path is None:  # the keep assignment always carries the pattern's path
        raise RuntimeError("the product's method-1 goals came without the pattern's path")
    line = path.goals
    s_x_line = path.keyframes[-1].s_x
    leg.details.update(
        {
            "s_x_line": s_x_line,
            "inflated": s_x_line > p.formation_radius * (1.0 + 1e-12),
            "line_min_gap": closest_pair(line)[0],
            "line_half_length": float(np.abs(line[:, 0] - path.centroid[0]).max()),
        }
    )
    return leg, result


def reversed_path(path: MacroscopicPath, shift: tuple[float, float]) -> MacroscopicPath:
    """``path`` played backwards around its centroid moved by ``shift`` (m)."""
    centroid = (path.centroid[0] + shift[0], path.centroid[1] + shift[1])
    return MacroscopicPath(path.n, path.theta, centroid, tuple(reversed(path.keyframes)))


def run_macroscopic(
    n: int = 6,
    *,
    params: SwarmParams | None = None,
    max_steps: int | None = None,
    progress: Progress | None = None,
) -> SceneResult:
    """Method 1 (Figure 3): polygon to line, pass a tunnel as a line, line back to the polygon."""
    p = params or SwarmParams(radius=0.05)
    to_line, result = macroscopic_to_line(n, p)
    path = result.goals.pattern_path
    assert path is not None  # macroscopic_to_line checked it
    line = to_line.plan.positions[-1]
    half = float(to_line.details["line_half_length"])
    shift = np.array([2.0 * half + 4.0, 0.0])
    walls = tunnel_walls(half + 0.5, half + 3.5, 3 * p.radius + 0.05)
    through = translation_leg("translate", line, shift, walls, p)
    back_path = reversed_path(path, (float(shift[0]), float(shift[1])))
    problem = Problem.build(
        through.plan.positions[-1], back_path.goals, p.slot_limits(), (), back_path
    )
    outcome = plan_trajectory(problem, PATTERN_PLANNER, PlanOptions(time_limit_s=PLAN_TIME_LIMIT_S))
    back = certified_leg("line_to_polygon", outcome)
    extra: dict[str, Any] = {"method": "macroscopic", **to_line.details}
    return run_legs(
        "macroscopic",
        [to_line, through, back],
        walls,
        p,
        max_steps=max_steps,
        extra=extra,
        progress=progress,
    )
