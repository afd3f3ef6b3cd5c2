"""An initial guess in 3D that uses altitude: streams that would cross pass above and below each
other (:func:`altitude_guess`), or the common horizontal turn of
:func:`planner.trajectory.scp.vortex_guess` where that collides less (:func:`spatial_guess`).

Every robot follows its straight synchronised line (:func:`planner.trajectory.scp.straight_guess`,
all robots at the same fraction ``f`` of their lines at every time) plus a vertical offset
``sign_i * BUMP * H * b_i(f)``. Two robots conflict when their synchronised lines come within 2R
(in the ellipsoid metric): their offset ``d0 + f dv`` is linear in ``f``, so the fractions where
it is within 2R are one interval, the roots of a quadratic. The conflict graph is coloured in two
by breadth-first search, so two robots that conflict get opposite signs (an odd cycle keeps one
conflict; the optimiser resolves it), and a robot that conflicts with nobody stays on its line.

``b_i`` is 1 over the hull of robot i's conflict intervals and ramps (a half cosine) from 0 and
back to 0 over a rest-to-rest climb's share of the plan before and after it, so two robots in
conflict are ``2 BUMP H`` apart vertically whenever they are within 2R horizontally: clear of each
other's ellipsoid (``2H``). Two robots with one sign move up and down together, so their offset
is that of their lines. Where the climb does not fit before a conflict (one near a start) the ramp
is steeper.

A robot whose line passes within R (horizontally) of a prism with a top (``z_max``) is lifted
over it: over the fractions where its line is that close, its height is at least
``z_max + LIFT H``, ramped in and out like a bump (:func:`obstacle_lifts`); the lift adds to its
bump. A prism without a top is not flown over (the planners that go around it do that).
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.bounds import makespan_lower_bound, path_length_lower_bound, rest_to_rest_time
from planner.errors import TimeLimitError
from planner.geometry import points_polygon_distance
from planner.problem import Problem
from planner.trajectory._scpqp import close_pairs
from planner.trajectory.guesses import straight_guess, vortex_guess

#: Height of the bumps, in vertical semi-axes H: opposite bumps pass 2.5 H apart.
BUMP = 1.25
#: How far inside the workspace's floor and ceiling the bumps stay, in H, where it allows.
INSET = 0.1
#: A pair conflicts where its synchronised lines come within this many times 2R.
REACH = 1.05
#: Pairs examined per block (memory: a few arrays of this length).
BLOCK = 200_000
#: A lift over a prism clears its top by this many H (1 is touching).
LIFT = 1.1
#: Fractions at which a line's horizontal distance from a prism is sampled.
SAMPLES = 400


def conflict_windows(problem: Problem) -> tuple[NDArray[Any], NDArray[Any]]:
    """Pairs (M, 2), i < j, whose synchronised straight lines come within ``REACH`` 2R in the
    ellipsoid metric, and for each the interval of fractions (M, 2) where they do."""
    metric = problem.robot.metric
    s, g = metric(problem.starts), metric(problem.goals)
    reach = 2.0 * problem.robot.radius * REACH
    i, j = np.triu_indices(problem.n, 1)
    pairs, windows = [], []
    for lo in range(0, i.size, BLOCK):
        ii, jj = i[lo : lo + BLOCK], j[lo : lo + BLOCK]
        d0, dv = s[ii] - s[jj], (g[ii] - s[ii]) - (g[jj] - s[jj])
        # |d0 + f dv|^2 < reach^2  <=>  A f^2 + 2 B f + C < 0.
        a, b, c = (dv * dv).sum(1), (d0 * dv).sum(1), (d0 * d0).sum(1) - reach * reach
        disc = b * b - a * c
        with np.errstate(divide="ignore", invalid="ignore"):
            root = np.sqrt(np.maximum(disc, 0.0))
            f1 = np.where(a > 0, (-b - root) / a, 0.0)
            f2 = np.where(a > 0, (-b + root) / a, 1.0)
        meets = np.where(a > 0, (disc > 0) & (f2 > 0) & (f1 < 1), c < 0)
        pairs.append(np.stack([ii[meets], jj[meets]], axis=1))
        windows.append(np.clip(np.stack([f1[meets], f2[meets]], axis=1), 0.0, 1.0))
    return np.concatenate(pairs), np.concatenate(windows)


def conflict_signs(problem: Problem, pairs: NDArray[Any] | None = None) -> NDArray[Any]:
    """+1, -1 (the two colours of the conflict graph) or 0 (no conflict) per robot, (N,)."""
    n = problem.n
    if pairs is None:
        pairs = conflict_windows(problem)[0]
    neighbours: list[list[int]] = [[] for _ in range(n)]
    for i, j in pairs.tolist():
        neighbours[i].append(j)
        neighbours[j].append(i)
    signs = np.zeros(n)
    for root in range(n):
        if signs[root] != 0 or not neighbours[root]:
            continue
        signs[root] = 1.0
        queue = deque([root])
        while queue:
            i = queue.popleft()
            for j in neighbours[i]:
                if signs[j] == 0:
                    signs[j] = -signs[i]
                    queue.append(j)
    return signs


def _ramped(
    problem: Problem, along: NDArray[Any], lo: NDArray[Any], hi: NDArray[Any], rise: NDArray[Any]
) -> NDArray[Any]:
    """(K+1, N) profiles at the fractions ``along``: 1 over ``[lo_i, hi_i]`` and half-cosine
    ramps around it as long as a rest-to-rest climb of ``rise_i`` m takes at half the
    acceleration limit (shorter where the line's ends come first); 0 where ``lo_i`` is inf."""
    lim = problem.robot
    total = makespan_lower_bound(problem.starts, problem.goals, lim.max_speed, lim.max_accel)
    climb = rest_to_rest_time(np.abs(rise), lim.max_speed, 0.5 * lim.max_accel)
    ramp = np.minimum(0.5, climb / max(total, 1e-12))
    b = np.zeros((along.size, problem.n))
    for i in np.flatnonzero(np.isfinite(lo)):
        up = max(lo[i] - ramp[i], 0.0)
        down = min(hi[i] + ramp[i], 1.0)
        rising = np.clip((along - up) / max(lo[i] - up, 1e-9), 0.0, 1.0)
        falling = np.clip((down - along) / max(down - hi[i], 1e-9), 0.0, 1.0)
        b[:, i] = 0.5 - 0.5 * np.cos(math.pi * np.minimum(rising, falling))
    return b


def bump_profiles(problem: Problem, along: NDArray[Any]) -> NDArray[Any]:
    """``b_i(f)`` (K+1, N) at the fractions ``along`` (K+1,): 1 over robot i's conflicts, half
    cosine ramps of a rest-to-rest climb of ``BUMP H`` (at half the acceleration limit) around
    them, 0 for a robot without conflicts."""
    pairs, windows = conflict_windows(problem)
    n = problem.n
    lo, hi = np.full(n, np.inf), np.full(n, -np.inf)
    for col in (0, 1):
        np.minimum.at(lo, pairs[:, col], windows[:, 0])
        np.maximum.at(hi, pairs[:, col], windows[:, 1])
    return _ramped(problem, along, lo, hi, np.full(n, BUMP * problem.robot.vertical))


def obstacle_lifts(
    problem: Problem, along: NDArray[Any], deadline: float | None = None
) -> NDArray[Any]:
    """Vertical offsets (K+1, N) at the fractions ``along`` that lift every robot whose straight
    line passes within R (times 1.05) horizontally of a prism with a top to ``LIFT H`` above
    that top, over the fractions where it does (sampled at :data:`SAMPLES` fractions, widened
    by one sample), ramped in and out; 0 for the others. Only lines whose bounding box comes
    that close to the prism's are sampled; past ``deadline`` (``time.monotonic()``),
    TimeLimitError."""
    n = problem.n
    lift = np.zeros((along.size, n))
    tops = [o for o in problem.obstacles if math.isfinite(o.z_max)]
    if not tops or problem.dim != 3:
        return lift
    f = np.linspace(0.0, 1.0, SAMPLES + 1)
    line = problem.starts[None] + f[:, None, None] * (problem.goals - problem.starts)[None]
    low_corner = np.minimum(problem.starts, problem.goals)[:, :2]
    high_corner = np.maximum(problem.starts, problem.goals)[:, :2]
    reach = REACH * problem.robot.radius
    step = 1.0 / SAMPLES
    for obstacle in tops:
        if deadline is not None and time.monotonic() > deadline:
            raise TimeLimitError("lifting robots over the prisms")
        box_lo, box_hi = obstacle.vertices.min(axis=0), obstacle.vertices.max(axis=0)
        gap = np.maximum(np.maximum(box_lo - high_corner, low_corner - box_hi), 0.0)
        candidates = np.flatnonzero(np.linalg.norm(gap, axis=1) < reach)
        near = np.zeros((f.size, n), dtype=bool)
        if candidates.size:
            points = line[:, candidates, :2].reshape(-1, 2)
            dist = points_polygon_distance(points, obstacle.vertices)
            near[:, candidates] = dist.reshape(f.size, candidates.size) < reach
        hit = near.any(axis=0)
        if not hit.any():
            continue
        lo = np.where(hit, np.where(near, f[:, None], np.inf).min(axis=0) - step, np.inf)
        hi = np.where(hit, np.where(near, f[:, None], -np.inf).max(axis=0) + step, -np.inf)
        top = obstacle.z_max + LIFT * problem.robot.vertical
        low = np.where(near, line[..., 2], np.inf).min(axis=0)  # the line's lowest there
        rise = np.where(hit, np.maximum(top - low, 0.0), 0.0)
        lift = np.maximum(lift, _ramped(problem, along, lo, hi, rise) * rise[None])
    return lift


def altitude_guess(problem: Problem, k_steps: int, deadline: float | None = None) -> NDArray[Any]:
    """Waypoints (K+1, N, 3) at K+1 uniform times: straight synchronised lines with vertical
    bumps of height ``BUMP * H`` (H the robots' vertical semi-axis) signed by
    :func:`conflict_signs` and shaped by :func:`bump_profiles`, all shifted alike to stay in
    the workspace when there is one. Past ``deadline``, TimeLimitError."""
    x = straight_guess(problem, k_steps)
    delta = problem.goals - problem.starts
    lengths = np.linalg.norm(delta, axis=1)
    longest = max(float(lengths.max()), 1e-12)
    # The fraction flown at each waypoint (every robot's is the same: synchronised lines).
    along = np.clip(np.linalg.norm(x - problem.starts[None], axis=2).max(axis=1) / longest, 0, 1)
    x = x.copy()
    amplitude = BUMP * problem.robot.vertical * conflict_signs(problem)
    if problem.workspace is not None:
        # One common shift of every amplitude keeps the bumps' tops (and so, the lines' ends
        # being inside, every height) in the box of centres where the box allows it.
        mid = np.maximum(problem.starts[:, 2], problem.goals[:, 2]) + np.maximum(amplitude, 0)
        low_mid = np.minimum(problem.starts[:, 2], problem.goals[:, 2]) + np.minimum(amplitude, 0)
        inset = INSET * problem.robot.vertical  # strictly inside: IPOPT starts off the bounds
        low = float((problem.workspace.lo[2] + inset - low_mid).max())
        high = float((problem.workspace.hi[2] - inset - mid).min())
        amplitude = amplitude + min(max(0.0, low), high) if low <= high else amplitude
    lifts = obstacle_lifts(problem, along, deadline)
    x[:, :, 2] += bump_profiles(problem, along) * amplitude[None, :] + lifts
    x[0], x[-1] = problem.starts, problem.goals
    return x


def spatial_guess(problem: Problem, k_steps: int) -> tuple[str, NDArray[Any]]:
    """``("altitude", altitude_guess)`` or ``("vortex", vortex_guess)``, whichever scores lower
    on the score SCP's planar choice uses: pair-segments closer than 2R (here in the ellipsoid
    metric) plus N times the relative extra path length."""
    lb = max(path_length_lower_bound(problem.starts, problem.goals), 1e-12)
    best: tuple[float, str, NDArray[Any]] | None = None
    for name, fn in (("altitude", altitude_guess), ("vortex", vortex_guess)):
        x = fn(problem, k_steps)
        collisions = close_pairs(problem.robot.metric(x), 2.0 * problem.robot.radius)[0].size
        length = float(np.linalg.norm(np.diff(x, axis=0), axis=2).sum())
        score = collisions + problem.n * (length / lb - 1.0)
        if best is None or score < best[0]:
            best = (score, name, x)
    assert best is not None
    return best[1], best[2]


__all__ = [
    "altitude_guess",
    "bump_profiles",
    "conflict_signs",
    "conflict_windows",
    "obstacle_lifts",
    "spatial_guess",
]
