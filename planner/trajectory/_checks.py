"""Quick infeasibility pre-checks shared by the trajectory planners.

Two sound tests, both cheap: a start or goal closer than ``R`` to an obstacle, and a goal that no
path of a single disc of radius ``R`` can reach because the obstacles (grown by ``R``) wall it off
from its start (for example a corridor narrower than ``2R``). The second test works on a grid of
"possibly free" cells, so it only ever reports instances that are truly infeasible; it may miss
some. Robot-robot blocking is not considered here.
"""

from __future__ import annotations

import logging
import math
import weakref
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from planner.geometry import points_polygon_distance
from planner.problem import Problem, obstacle_distances
from planner.roundoff import clearance_floor, coordinate_scale

log = logging.getLogger(__name__)

#: Largest grid (cells per side) used by the reachability test.
MAX_CELLS_PER_SIDE = 400


def _near_box(points: NDArray[Any], vertices: NDArray[Any], margin: float) -> NDArray[Any]:
    """Mask of the points within ``margin`` of the polygon's bounding box."""
    lo = vertices.min(axis=0) - margin
    hi = vertices.max(axis=0) + margin
    return np.all((points >= lo) & (points <= hi), axis=1)


def endpoint_obstacle_reason(problem: Problem) -> str | None:
    """A user-facing reason if some start or goal is within ``R`` of an obstacle, else None."""
    r = problem.robot.radius
    for o_idx, obstacle in enumerate(problem.obstacles):
        for label, pts in (("start", problem.starts), ("goal", problem.goals)):
            near = np.flatnonzero(_near_box(pts[:, :2], obstacle.vertices, r))
            d = np.full(pts.shape[0], np.inf)
            d[near] = obstacle_distances(pts[near], obstacle, problem.robot)
            floor = clearance_floor(r, coordinate_scale(pts, obstacle.vertices, radius=r))
            bad = np.flatnonzero(d < floor)
            if bad.size:
                i = int(bad[0])
                return (
                    f"the {label} of robot {i} is {d[i]:.4g} m from obstacles[{o_idx}] "
                    f"(< R = {r:.4g} m); move that {label} or the obstacle"
                )
    return None


def unreachable_goal_reason(problem: Problem) -> str | None:
    """A user-facing reason if a goal is walled off from its start by obstacles grown by R.

    Sound: a cell is kept whenever some point in it might be free, so a reported disconnection
    is a real one.
    """
    # In 3D only infinitely tall prisms wall anything off (a robot may fly over the others):
    # the test runs on the plan's horizontal projection with those alone.
    walls = tuple(o for o in problem.obstacles if o.tall)
    if not walls:
        return None
    r = problem.robot.radius
    starts, goals = problem.starts[:, :2], problem.goals[:, :2]
    pts = np.vstack([starts, goals] + [o.vertices for o in walls])
    lo = pts.min(axis=0) - 4.0 * r
    hi = pts.max(axis=0) + 4.0 * r
    h = max(r / 4.0, float((hi - lo).max()) / MAX_CELLS_PER_SIDE)
    lo = lo - 2 * h
    hi = hi + 2 * h
    nx = int(math.ceil((hi[0] - lo[0]) / h))
    ny = int(math.ceil((hi[1] - lo[1]) / h))
    xs = lo[0] + (np.arange(nx) + 0.5) * h
    ys = lo[1] + (np.arange(ny) + 0.5) * h
    centres = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
    # A cell may contain a free point only if its centre is farther than R - h/sqrt(2) from
    # every obstacle (the centre is within h/sqrt(2) of every point of the cell).
    # Only centres near an obstacle's bounding box can be that close, so only those are measured.
    threshold = r - h / math.sqrt(2.0) - 1e-12
    dist = np.full(centres.shape[0], np.inf)
    for obstacle in walls:
        near = np.flatnonzero(_near_box(centres, obstacle.vertices, max(threshold, 0.0) + h))
        if near.size:
            d = points_polygon_distance(centres[near], obstacle.vertices)
            dist[near] = np.minimum(dist[near], d)
    maybe_free = (dist > threshold).reshape(nx, ny)
    labels, _ = ndimage.label(maybe_free, structure=np.ones((3, 3), dtype=int))

    def cell_label(p: NDArray[Any]) -> NDArray[Any]:
        ij = np.floor((p - lo) / h).astype(int)
        ij[:, 0] = np.clip(ij[:, 0], 0, nx - 1)
        ij[:, 1] = np.clip(ij[:, 1], 0, ny - 1)
        return np.asarray(labels[ij[:, 0], ij[:, 1]])

    ls, lg = cell_label(starts), cell_label(goals)
    bad = np.flatnonzero((ls != lg) & (ls > 0) & (lg > 0))
    if bad.size:
        i = int(bad[0])
        return (
            f"robot {i} cannot reach its goal: the obstacles leave no passage at least "
            f"2R = {2 * r:.4g} m wide between its start and its goal; "
            "widen the gap or move the goal"
        )
    return None


#: The last problem checked and its answer: ``auto`` and ``refine`` run several planners on one
#: problem, and each planner starts with these checks; the grid test is the costly part.
_last: tuple[weakref.ref[Problem], str | None] | None = None


def infeasibility_reason(problem: Problem) -> str | None:
    """Run every pre-check; the first reason found, or None if none applies. Remembers the
    answer for the last problem (by identity: Problem is immutable)."""
    global _last
    if _last is not None and _last[0]() is problem:
        return _last[1]
    reason = endpoint_obstacle_reason(problem) or unreachable_goal_reason(problem)
    _last = (weakref.ref(problem), reason)
    return reason
