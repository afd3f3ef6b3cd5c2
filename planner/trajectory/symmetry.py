"""Rotational symmetry of a problem: a turn about a centre that maps every start to a start and
the goal of each robot to the goal of the robot it lands on.

If turning by ``2 pi / m`` about ``c`` sends robot i's start and goal to robot ``perm[i]``'s, a
plan whose robot ``perm[i]`` follows robot i's path turned by ``2 pi / m`` is again a plan of the
same problem, and every pair of such a plan is a turned copy of a pair with a robot of any fixed
set of representatives (one per orbit). So a planner may choose the paths of the representatives
only and turn them into the rest: the search space shrinks by the factor m
(:mod:`planner.trajectory._symqp`). Only free symmetries count (every orbit has m robots, nobody
sits on the centre), and only problems without obstacles (a wall is not turned with the robots).
In 3D the turn is about the vertical through the centre (z kept), so only the horizontal means of
starts and goals must agree, and a robot on that vertical is on the centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from planner._types import FloatArray
from planner.problem import Problem

#: How far (relative to R) a turned start or goal may miss its image: round-off only.
MATCH_TOL = 1e-6
#: Smallest order worth exploiting.
MIN_ORDER = 2


@dataclass(frozen=True)
class Symmetry:
    """Robot i's start and goal turned by ``2 pi / order`` about ``centre`` are robot
    ``perm[i]``'s; ``reps`` holds one robot per orbit, and robot q's path is rep ``rep_of[q]``'s
    turned by ``turns[q] * 2 pi / order``."""

    centre: FloatArray
    order: int
    perm: NDArray[np.intp]
    reps: NDArray[np.intp]
    rep_of: NDArray[np.intp]
    turns: NDArray[np.intp]

    @property
    def angles(self) -> FloatArray:
        """Angle (rad) by which each robot's path is its representative's, shape (N,)."""
        return np.asarray(self.turns * (2.0 * math.pi / self.order), dtype=float)

    def subgroup(self, factor: int) -> Symmetry:
        """The symmetry of order ``order / factor`` (turns by ``factor`` steps): ``factor``
        times as many representatives, so more freedom for the planner."""
        if factor < 1 or self.order % factor:
            raise ValueError(f"{factor} does not divide the order {self.order}")
        perm = np.arange(self.perm.size)
        for _ in range(factor):
            perm = self.perm[perm]
        return _with_orbits(self.centre, self.order // factor, perm)


def rotate(points: FloatArray, angles: FloatArray | float) -> FloatArray:
    """``points`` (..., 2) turned counter-clockwise by ``angles`` (broadcast over ``...``);
    points (..., 3) turned about the vertical, z kept."""
    c, s = np.cos(angles), np.sin(angles)
    x, y = points[..., 0], points[..., 1]
    turned = np.stack([c * x - s * y, s * x + c * y], axis=-1)
    if points.shape[-1] == 2:
        return turned
    z = np.broadcast_to(points[..., 2:], turned.shape[:-1] + (points.shape[-1] - 2,))
    return np.concatenate([turned, z], axis=-1)


def _image(
    tree: cKDTree, points: FloatArray, centre: FloatArray, order: int, tol: float
) -> NDArray[np.intp]:
    """Index of the point (of ``tree``, built on ``points``) each point lands on when turned by
    ``2 pi / order`` about ``centre``, or -1 where it lands on none."""
    turned = centre + rotate(points - centre, 2.0 * math.pi / order)
    dist, idx = tree.query(turned, distance_upper_bound=tol)
    return np.where(np.isfinite(dist), idx, -1).astype(np.intp)


def _with_orbits(centre: FloatArray, order: int, perm: NDArray[np.intp]) -> Symmetry:
    """The :class:`Symmetry` of ``perm``: representatives in index order, and each robot's
    representative and number of turns from it."""
    n = perm.size
    rep_of = np.full(n, -1, dtype=np.intp)
    turns = np.zeros(n, dtype=np.intp)
    reps = []
    for i in range(n):
        if rep_of[i] >= 0:
            continue
        reps.append(i)
        q = i
        for t in range(order):
            rep_of[q], turns[q] = len(reps) - 1, t
            q = int(perm[q])
    return Symmetry(centre, order, perm, np.array(reps, dtype=np.intp), rep_of, turns)


def rotational_symmetry(problem: Problem) -> Symmetry | None:
    """The problem's free rotational symmetry of the largest order (at least ``MIN_ORDER``),
    or None if it has none or has obstacles. Orders are tried among the divisors of N, largest
    first, so the first that holds is the full symmetry group (a cyclic group)."""
    n = problem.n
    if problem.obstacles or n < MIN_ORDER:
        return None
    s, g = problem.starts, problem.goals
    centre = s.mean(axis=0)
    if np.linalg.norm((g.mean(axis=0) - centre)[:2]) > MATCH_TOL * problem.robot.radius:
        return None
    tol = MATCH_TOL * max(problem.robot.radius, float(np.abs(s - centre).max()))
    if float(np.linalg.norm((s - centre)[:, :2], axis=1).min()) <= tol:
        return None  # a robot on the centre (in 3D the vertical through it): not free
    tree = cKDTree(s)
    for order in (m for m in range(n, MIN_ORDER - 1, -1) if n % m == 0):
        perm = _image(tree, s, centre, order, tol)
        if np.any(perm < 0) or np.unique(perm).size != n:
            continue
        turned_goals = centre + rotate(g - centre, 2.0 * math.pi / order)
        if np.linalg.norm(turned_goals - g[perm], axis=1).max() > tol:
            continue
        return _with_orbits(centre, order, perm)
    return None
