"""A roundabout: the first guess of symmetric SCP (:mod:`planner.trajectory.scp`) for robots that
swap through the centre of a rotationally symmetric problem.

Every representative robot runs counter-clockwise round the centre on its own lane, a circle of
radius ``rho``: the tangent from its start to the lane, an arc of it, and the tangent to its goal
(the straight line where that line keeps ``rho`` from the centre). With rotational symmetry of
order m the m copies of one path are equally spaced on a circle of radius ``|p(t)|`` at every
instant, so they keep ``2R`` apart when ``|p(t)| >= R / sin(pi / m)``. A single lane for all N
robots costs about 1.31 times the straight distance; splitting the robots into L interleaved
lanes (a symmetry of order N / L, see :meth:`Symmetry.subgroup`) lets each lane go L times closer
to the centre, with neighbouring lanes ``2R`` apart in radius where they run side by side. SCP then
tightens the guess into a plan the certificate accepts.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.bounds import rest_to_rest_time
from planner.problem import Problem
from planner.trajectory.profile import trapezoid_progress
from planner.trajectory.symmetry import Symmetry

#: Points per path before it is resampled in time.
PATH_POINTS = 400
#: Lanes keep this factor more than the bare radius and radial gap they need.
LANE_MARGIN = 1.05


def lane_radii(problem: Problem, sym: Symmetry) -> NDArray[Any]:
    """Radius (m) of each representative's lane: innermost the smallest radius at which the
    ``sym.order`` copies of one robot keep 2R, then one lane 2R further out per representative
    (in index order, so neighbours on the circle run on neighbouring lanes)."""
    r = problem.robot.radius
    inner = LANE_MARGIN * r / math.sin(math.pi / sym.order)
    return inner + LANE_MARGIN * 2.0 * r * np.arange(sym.reps.size)


def lane_path(start: NDArray[Any], goal: NDArray[Any], rho: float) -> NDArray[Any]:
    """Points (PATH_POINTS, 2) along the counter-clockwise tangent-arc-tangent path from
    ``start`` to ``goal`` (centred coordinates) round the circle of radius ``rho``; the straight
    line if it keeps ``rho`` from the centre or an end lies inside the circle."""
    rs, rg = float(np.linalg.norm(start)), float(np.linalg.norm(goal))
    line = np.linspace(start, goal, PATH_POINTS)
    if rho >= min(rs, rg):
        return line
    phi_s = math.atan2(start[1], start[0])
    dphi = (math.atan2(goal[1], goal[0]) - phi_s) % (2.0 * math.pi)
    a1 = phi_s + math.acos(rho / rs)
    a2 = phi_s + dphi - math.acos(rho / rg)
    if a2 <= a1:
        return line
    p1 = rho * np.array([math.cos(a1), math.sin(a1)])
    p2 = rho * np.array([math.cos(a2), math.sin(a2)])
    pieces = [
        float(np.linalg.norm(p1 - start)),
        rho * (a2 - a1),
        float(np.linalg.norm(goal - p2)),
    ]
    counts = np.maximum(2, np.round(PATH_POINTS * np.array(pieces) / sum(pieces))).astype(int)
    arc = np.linspace(a1, a2, counts[1])
    return np.concatenate(
        [
            np.linspace(start, p1, counts[0])[:-1],
            rho * np.stack([np.cos(arc), np.sin(arc)], axis=1),
            np.linspace(p2, goal, counts[2])[1:],
        ]
    )


def _at_lengths(path: NDArray[Any], s: NDArray[Any]) -> NDArray[Any]:
    """Points of the polyline ``path`` at arc lengths ``s``."""
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    return np.stack([np.interp(s, cum, path[:, d]) for d in range(path.shape[1])], axis=1)


def _paths(problem: Problem, sym: Symmetry) -> list[NDArray[Any]]:
    """Each representative's lane path, in centred coordinates; in 3D the lane is horizontal and
    z moves linearly along it (copies at one instant share their z, so the lanes' horizontal
    spacing keeps them apart)."""
    reps = sym.reps
    starts = problem.starts[reps] - sym.centre
    goals = problem.goals[reps] - sym.centre
    radii = lane_radii(problem, sym)
    if problem.dim == 2:
        return [lane_path(s, g, rho) for s, g, rho in zip(starts, goals, radii, strict=True)]
    paths = []
    for s, g, rho in zip(starts, goals, radii, strict=True):
        flat = lane_path(s[:2], g[:2], rho)
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(flat, axis=0), axis=1))])
        along = cum / max(float(cum[-1]), 1e-12)
        paths.append(np.column_stack([flat, s[2] + along * (g[2] - s[2])]))
    return paths


def _length(path: NDArray[Any]) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def path_lengths(problem: Problem, sym: Symmetry) -> NDArray[Any]:
    """Length (m) of each representative's lane path, shape (M,)."""
    return np.array([_length(p) for p in _paths(problem, sym)])


def roundabout_guess(problem: Problem, sym: Symmetry, k_steps: int, horizon: float) -> NDArray[Any]:
    """The representatives' centred waypoints (K+1, M, D) at K+1 uniform times over
    ``horizon`` (s): each on its lane, all at the same fraction of their paths, under the
    trapezoid of the longest path slowed to last ``horizon``."""
    paths = _paths(problem, sym)
    lengths = np.array([_length(p) for p in paths])
    longest = max(float(lengths.max()), 1e-12)
    v, a = problem.robot.max_speed, problem.robot.max_accel
    t = np.linspace(0.0, horizon, k_steps + 1)
    # The longest path's fastest trapezoid, stretched in time to fill the horizon.
    fastest = float(rest_to_rest_time(longest, v, a))
    frac = trapezoid_progress(t * min(1.0, fastest / horizon), np.array(longest), v, a) / longest
    y = np.stack([_at_lengths(p, frac * ln) for p, ln in zip(paths, lengths, strict=True)], axis=1)
    y[0] = problem.starts[sym.reps] - sym.centre
    y[-1] = problem.goals[sym.reps] - sym.centre
    return y
