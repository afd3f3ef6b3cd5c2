"""Method 2 as a scene (paper, section V and Figure 4), driven by the product's own method.

The product plans every leg and certifies it; the slots run the plans and the robots follow:

1. ``circle_to_line``: :func:`planner.transformation.plan_transformation` with a
   :class:`~planner.targets.MobiusTarget` (``w = i(1-z)/(1+z)``, exact, magnification
   "auto"), so :func:`planner.mobius.mobius_goals` places the pole mid-gap, lays the line along x
   and magnifies it, and the registry's cheapest certified planner times the motion (robots wait
   or take lanes where the straight lines would collide);
2. ``translate``: the line passes a tunnel (the product's elementary translation, planned around
   the walls);
3. ``line_to_circle``: the exact inverse ``z = (i-w)/(i+w)``
   (:meth:`planner.mobius.MobiusResult.invert`) gives every robot its place on the polygon again,
   and the product plans the way back to those goals (keep assignment).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.formation import Formation
from planner.targets import MobiusTarget, PointsTarget
from planner.transformation import (
    TransformationRequest,
    TransformationResult,
)
from planner.validation import closest_pair
from sim.scenes.scripted import (
    PLAN_TIME_LIMIT_S,
    Leg,
    run_legs,
    transformation_leg,
    translation_leg,
)
from sim.scenes.swarm import Progress, SceneResult, SwarmParams
from sim.scenes.walls import tunnel_walls


def mobius_request(n: int, p: SwarmParams) -> TransformationRequest:
    """Method 2, circle to line (exact, magnification "auto"), from a regular n-gon of the
    formation radius at the origin."""
    formation = Formation(n, p.formation_radius)
    return TransformationRequest(
        start=formation.positions(),
        target=MobiusTarget(map="circle_to_line", variant="exact", magnification="auto"),
        robot=p.slot_limits(),
        start_formation=formation,
        time_limit_s=PLAN_TIME_LIMIT_S,
    )


def mobius_to_line(n: int, p: SwarmParams) -> tuple[Leg, TransformationResult]:
    """The product's method-2 plan from the n-gon to the line, as the leg ``circle_to_line``
    (details: magnification, pole rotation, the line's half-length and smallest gap)."""
    leg, result = transformation_leg("circle_to_line", mobius_request(n, p))
    line = result.goals.goals
    centre = line.mean(axis=0)
    leg.details.update(
        {
            "line_half_length": float(np.linalg.norm(line - centre, axis=1).max()),
            "line_min_gap": closest_pair(line)[0],
        }
    )
    return leg, result


def run_mobius(
    n: int = 17,
    *,
    params: SwarmParams | None = None,
    max_steps: int | None = None,
    progress: Progress | None = None,
) -> SceneResult:
    """Method 2 (Figure 4): circle to line, pass a tunnel as a line, line to circle (exact)."""
    p = params or SwarmParams(radius=0.05)
    request = mobius_request(n, p)
    to_line, result = mobius_to_line(n, p)
    mapped = result.goals.mobius
    if mapped is None:
        raise RuntimeError("method 2's goals came without their map")
    line = to_line.plan.positions[-1]
    half = float(to_line.details["line_half_length"])
    shift = np.array([2.0 * half + 4.0, 0.0])
    walls = tunnel_walls(half + 0.5, half + 3.5, 3 * p.radius + 0.05)
    through = translation_leg("translate", line, shift, walls, p)
    back_goals = mapped.invert(line) + shift  # translation commutes with the inverse
    back, _ = transformation_leg(
        "line_to_circle",
        TransformationRequest(
            start=through.plan.positions[-1],
            target=PointsTarget(back_goals),
            robot=p.slot_limits(),
            assignment="keep",
            time_limit_s=PLAN_TIME_LIMIT_S,
        ),
    )
    extra: dict[str, Any] = {
        "method": "mobius",
        **to_line.details,
        "inverse_restores_polygon_error": float(np.abs(back_goals - (request.start + shift)).max()),
    }
    return run_legs(
        "mobius",
        [to_line, through, back],
        walls,
        p,
        max_steps=max_steps,
        extra=extra,
        progress=progress,
    )
