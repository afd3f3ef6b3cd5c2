"""The certificate: an independent, continuous-time check of a plan against its problem.

A plan is accepted only if, on every segment (linear motion), every pair keeps at least 2R, every
robot keeps at least R from every obstacle (any simple polygon, measured exactly: never the
convex pieces the planners use), speeds and accelerations (docs/model.md section 6, with rest
before the first and after the last segment) stay within the limits, and the plan starts at the
starts and ends at the goals. On each segment only the pairs whose swept boxes overlap get the
exact closest-approach test (:func:`~planner.geometry.swept_box_pairs`), so the pair search costs
what the pairs that can meet cost, not what the longest move does. A distance may fall short of
2R or R only by the round-off of the coordinates involved (:mod:`planner.roundoff`), never more.

In 3D (positions with three columns, z up) robots are ellipsoids: separations are measured on
the positions in the ellipsoid metric (``RobotLimits.metric``: z times R / H, docs/model.md
section 6.1), where they are Euclidean and linear motion stays linear, so every test above is
the same; speeds and accelerations are measured on the true positions. Obstacles in 3D are vertical
prisms: a robot clears one horizontally by R or vertically by H (:mod:`planner.prism`, exact per
segment). With a workspace (:mod:`planner.workspace`) every waypoint
must lie in its box of centres, so every segment does.

Given a deadline, :func:`certify` watches it between segments and obstacle chunks and raises
:class:`~planner.errors.TimeLimitError` once it has passed: a check that did not finish never
says ``ok``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray
from planner.errors import TimeLimitError
from planner.geometry import (
    closest_approach,
    pair_indices,
    segment_polygon_distance,
    swept_box_pairs,
)
from planner.prism import band, segments_clearance
from planner.problem import Plan, Problem
from planner.roundoff import clearance_floor, coordinate_scale, separation_floor
from planner.validation import smallest_distance

#: Relative slack on the speed and acceleration limits, to absorb floating-point round-off only.
#: Distances get none of it: a separation or clearance may fall short of 2R or R only by the
#: round-off of the coordinates involved (:mod:`planner.roundoff`).
REL_TOL = 1e-6
POS_TOL = 1e-6
#: Segment-edge pairs measured at once in the obstacle check (bounds temporary memory).
CHUNK_PAIRS = 1_000_000
#: Segment-pairs up to which the pair search is one dense vectorised pass (small swarms).
DENSE_PAIR_SEGMENTS = 200_000
#: Waypoint rows measured between two looks at the deadline.
ROWS_PER_CHECK = 16
#: Most consecutive segments whose swept boxes are searched as one window.
WINDOW_SEGMENTS = 32


@dataclass(frozen=True)
class Certificate:
    """Outcome of :func:`certify`; ``ok`` is True only if ``violations`` is empty."""

    ok: bool
    min_separation: float
    min_clearance: float
    max_speed: float
    max_accel: float
    start_error: float
    goal_error: float
    violations: tuple[str, ...]
    worst_pair: tuple[int, int, int] | None = None  # (segment, i, j) of the closest approach

    @classmethod
    def refused(cls, reason: str) -> Certificate:
        """The certificate of a plan that does not fit its problem (robots, axes): nothing is
        measured, ``reason`` is the one violation."""
        return cls(False, 0.0, 0.0, 0.0, 0.0, np.inf, np.inf, (reason,))

    def to_dict(self) -> dict[str, object]:
        return {
            "ok": self.ok,
            "min_separation": self.min_separation,
            "min_clearance": self.min_clearance,
            "max_speed": self.max_speed,
            "max_accel": self.max_accel,
            "start_error": self.start_error,
            "goal_error": self.goal_error,
            "violations": list(self.violations),
        }


def check_deadline(deadline: float | None, what: str) -> None:
    """Raise TimeLimitError if ``deadline`` (a ``time.monotonic()`` instant) has passed."""
    if deadline is not None and time.monotonic() > deadline:
        raise TimeLimitError(f"the time limit ran out while certifying the plan ({what})")


def segment_velocities(plan: Plan) -> FloatArray:
    """Velocity of each robot on each segment, shape (K, N, D)."""
    dt = np.diff(plan.times)
    return np.diff(plan.positions, axis=0) / dt[:, None, None]


def accelerations(plan: Plan) -> FloatArray:
    """Acceleration magnitudes at every waypoint, (K+1, N), rest before and after the plan."""
    dt = np.diff(plan.times)
    v = segment_velocities(plan)
    zero = np.zeros_like(v[:1])
    vpad = np.concatenate([zero, v, zero], axis=0)  # (K+2, N, D)
    dpad = np.concatenate([[0.0], dt, [0.0]])
    mean_dt = 0.5 * (dpad[:-1] + dpad[1:])  # (K+1,)
    return np.linalg.norm(np.diff(vpad, axis=0), axis=2) / mean_dt[:, None]


def _block_min(
    block: FloatArray, i: NDArray[np.intp], j: NDArray[np.intp]
) -> tuple[float, tuple[int, int, int]]:
    """Smallest distance of pairs (i, j) over the segments of ``block`` (w+1, N, D) waypoints,
    and where: (distance, (segment in the block, i, j))."""
    dim = block.shape[2]
    rel = block[:, i] - block[:, j]  # (w+1, M, D): each pair's offset at each waypoint
    d = closest_approach(rel[:-1].reshape(-1, dim), np.diff(rel, axis=0).reshape(-1, dim))
    m = int(np.argmin(d))
    return float(d[m]), (m // len(i), int(i[m % len(i)]), int(j[m % len(i)]))


def _all_pairs_min(
    pos: FloatArray, deadline: float | None
) -> tuple[float, tuple[int, int, int] | None]:
    """Exact smallest pair distance over every segment and every pair, vectorised in chunks of
    about :data:`DENSE_PAIR_SEGMENTS` segment-pairs; returns (distance, (segment, i, j))."""
    n = pos.shape[1]
    i, j = pair_indices(n)
    step = max(1, DENSE_PAIR_SEGMENTS // len(i))
    best = np.inf
    where: tuple[int, int, int] | None = None
    for k0 in range(0, pos.shape[0] - 1, step):
        check_deadline(deadline, "separation")
        d, at = _block_min(pos[k0 : k0 + step + 1], i, j)
        if d < best:
            best, where = d, (k0 + at[0], at[1], at[2])
    return best, where


def _windows(pos: FloatArray, reach: float) -> list[tuple[int, int]]:
    """Runs of consecutive segments (first waypoint, last waypoint) searched together: up to
    :data:`WINDOW_SEGMENTS` while no robot moves more than ``reach`` in all, so a window's
    boxes stay about as tight as one segment's (densely sampled plans have many short segments;
    a long segment is a window of its own)."""
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=2).max(axis=1)  # (K,)
    if not np.isfinite(reach):  # every pair is a candidate: one segment at a time
        return [(k, k + 1) for k in range(len(steps))]
    out: list[tuple[int, int]] = []
    k0, moved = 0, 0.0
    for k, step in enumerate(steps.tolist()):
        if k > k0 and (moved + step > reach or k - k0 >= WINDOW_SEGMENTS):
            out.append((k0, k))
            k0, moved = k, 0.0
        moved += step
    out.append((k0, len(steps)))
    return out


def pair_min_distances(
    plan: Plan, reach: float, deadline: float | None = None
) -> tuple[float, tuple[int, int, int] | None]:
    """Smallest continuous-time pair distance over the plan, considering only pairs that can
    come within ``reach`` on a segment; returns (distance, (segment, i, j)) or (inf, None).
    Raises TimeLimitError past ``deadline`` (``time.monotonic()``). Distances are Euclidean on
    ``plan.positions``: a 3D plan comes here in the ellipsoid metric (``RobotLimits.metric``).

    When every pair on every segment costs no more than :data:`DENSE_PAIR_SEGMENTS` in all, the
    exact minimum over all of them is computed at once (then pairs beyond ``reach`` are counted
    too, which only makes the answer the true smallest distance); otherwise a swept-box search
    per window of short segments (:func:`_windows`) keeps the work to the pairs that can meet."""
    pos = plan.positions
    n = pos.shape[1]
    best = np.inf
    where: tuple[int, int, int] | None = None
    if n < 2:
        return best, where
    if (pos.shape[0] - 1) * n * (n - 1) // 2 <= DENSE_PAIR_SEGMENTS:
        return _all_pairs_min(pos, deadline)
    for k0, k1 in _windows(pos, reach):
        check_deadline(deadline, "separation")
        block = pos[k0 : k1 + 1]
        # Only robots whose boxes over the window (grown by reach / 2) overlap can come within
        # reach on one of its segments.
        pairs = swept_box_pairs(block.min(axis=0), block.max(axis=0), reach)
        if len(pairs) == 0:
            continue
        d, at = _block_min(block, pairs[:, 0], pairs[:, 1])
        if d < best:
            best, where = d, (k0 + at[0], at[1], at[2])
    return best, where


def obstacle_clearance(plan: Plan, problem: Problem, deadline: float | None = None) -> float:
    """Smallest distance from any robot centre to any obstacle over the plan (inf if none).
    Raises TimeLimitError past ``deadline`` (``time.monotonic()``)."""
    if not problem.obstacles:
        return float("inf")
    dim = problem.dim
    a = plan.positions[:-1].reshape(-1, dim)
    b = plan.positions[1:].reshape(-1, dim)
    best = np.inf
    for o in problem.obstacles:
        z_range = band(o.z_min, o.z_max, problem.robot.vertical)
        # Bounded memory: segment-edge pairs in chunks of about CHUNK_PAIRS.
        step = max(1, CHUNK_PAIRS // len(o.vertices))
        for k in range(0, len(a), step):
            check_deadline(deadline, "obstacle clearance")
            if dim == 2:
                d = segment_polygon_distance(a[k : k + step], b[k : k + step], o.vertices)
            else:  # a prism: the horizontal distance while in its band (planner.prism)
                d = segments_clearance(a[k : k + step], b[k : k + step], o.vertices, z_range)
            best = min(best, float(d.min()))
    return best


def certify(problem: Problem, plan: Plan, deadline: float | None = None) -> Certificate:
    """Check ``plan`` against ``problem`` in continuous time; see the module docstring.

    Raises TimeLimitError once ``deadline`` (a ``time.monotonic()`` instant) has passed.
    """
    check_deadline(deadline, "starting")
    r = problem.robot.radius
    violations: list[str] = []
    if plan.positions.shape[1:] != problem.starts.shape:
        return Certificate.refused(
            f"plan has {plan.positions.shape[1]} robots, problem has {problem.n}"
        )
    start_err = float(np.linalg.norm(plan.positions[0] - problem.starts, axis=1).max())
    goal_err = float(np.linalg.norm(plan.positions[-1] - problem.goals, axis=1).max())
    if start_err > POS_TOL:
        violations.append(f"first waypoint is {start_err:.3g} m from the starts")
    if goal_err > POS_TOL:
        violations.append(f"last waypoint is {goal_err:.3g} m from the goals")
    # Separation in the ellipsoid metric (the plan itself in the plane).
    apart = plan if problem.dim == 2 else Plan(plan.times, problem.robot.metric(plan.positions))
    sep, worst = pair_min_distances(apart, 2.0 * r, deadline)
    if not np.isfinite(sep) and problem.n > 1:
        # Nobody came near 2R: measure the true smallest separation for the report. It is no
        # larger than the closest pair at any waypoint, so that distance bounds the search.
        reach = np.inf
        for k in range(0, len(apart.positions), ROWS_PER_CHECK):
            check_deadline(deadline, "separation")
            reach = min(reach, smallest_distance(apart.positions[k : k + ROWS_PER_CHECK]))
        sep, worst = pair_min_distances(apart, reach * (1.0 + 1e-9), deadline)
    scale = coordinate_scale(apart.positions, radius=r)
    if sep < separation_floor(r, scale):
        k, i, j = worst if worst else (-1, -1, -1)
        violations.append(
            f"robots {i} and {j} come {sep:.10g} m apart (< 2R = {2 * r:.10g} m) on segment {k}"
        )
    clearance = obstacle_clearance(plan, problem, deadline)
    vertices = [o.vertices for o in problem.obstacles]
    if clearance < clearance_floor(r, coordinate_scale(plan.positions, *vertices, radius=r)):
        violations.append(f"a robot comes {clearance:.4g} m from an obstacle (< R = {r:.4g} m)")
    if problem.workspace is not None:
        # A box is convex: a segment stays in it when both its ends do.
        inside = problem.workspace.margin(plan.positions)
        if inside < problem.workspace.floor(plan.positions):
            violations.append(f"a robot leaves the workspace by {-inside:.4g} m")
    speeds = np.linalg.norm(segment_velocities(plan), axis=2)
    vmax = float(speeds.max()) if speeds.size else 0.0
    if vmax > problem.robot.max_speed * (1.0 + REL_TOL):
        violations.append(f"speed {vmax:.4g} m/s exceeds max_speed {problem.robot.max_speed:.4g}")
    acc = accelerations(plan)
    amax = float(acc.max()) if acc.size else 0.0
    if amax > problem.robot.max_accel * (1.0 + REL_TOL):
        violations.append(
            f"acceleration {amax:.4g} m/s^2 exceeds max_accel {problem.robot.max_accel:.4g}"
        )
    return Certificate(
        ok=not violations,
        min_separation=sep,
        min_clearance=clearance,
        max_speed=vmax,
        max_accel=amax,
        start_error=start_err,
        goal_error=goal_err,
        violations=tuple(violations),
        worst_pair=worst,
    )
