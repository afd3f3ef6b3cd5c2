"""Small pieces shared by the planners: result builders, the infeasibility pre-check, the
one-segment plan of a swarm that (hardly) moves, straight-line pair pruning and exact pair checks
on a common time grid."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.geometry import closest_approach, point_segment_distance, segments_intersect
from planner.problem import Plan, PlanResult, Problem, SolverInfo, Status
from planner.trajectory._checks import infeasibility_reason
from planner.trajectory.options import PlanOptions


def failed(
    status: Status,
    method: str,
    reason: str,
    started: float,
    iterations: int = 0,
    solver_status: str | None = None,
) -> PlanResult:
    """A plan-less result with ``status`` and a user-facing ``reason``."""
    info = SolverInfo(method, iterations, time.perf_counter() - started, solver_status)
    return PlanResult(status, None, info, reason=reason)


def precheck(problem: Problem, method: str, started: float) -> PlanResult | None:
    """INFEASIBLE result if a pre-check proves the instance infeasible, else None."""
    reason = infeasibility_reason(problem)
    if reason is None:
        return None
    return failed(Status.INFEASIBLE, method, reason, started)


def out_of_time(options: PlanOptions, method: str, started: float, what: str) -> PlanResult:
    return failed(
        Status.TIME_LIMIT,
        method,
        f"time limit of {options.time_limit_s:g} s ran out while {what}; "
        "raise planner.time_limit_s or try another method",
        started,
    )


def single_segment(problem: Problem) -> Plan:
    """Starts to goals in one straight segment, no shorter than 1 ms and slow enough that speed
    and acceleration (rest before and after) stay within the limits; times (2,), positions
    (2, N, 2). Safe only when the robots hardly move (the identity); the certificate decides."""
    longest = float(np.linalg.norm(problem.goals - problem.starts, axis=1).max())
    lim = problem.robot
    # One segment of length d over T: speed d / T, acceleration 2 d / T**2 at both ends.
    duration = max(
        1e-3, 1.01 * longest / lim.max_speed, 1.01 * np.sqrt(2.0 * longest / lim.max_accel)
    )
    return Plan(np.array([0.0, duration]), np.stack([problem.starts, problem.goals]))


def finished(
    plan: Plan, method: str, started: float, iterations: int, **extra: object
) -> PlanResult:
    info = SolverInfo(method, iterations, time.perf_counter() - started)
    return PlanResult(Status.OK, plan, info, extra=dict(extra))


def segment_segment_distance(
    a: NDArray[Any], b: NDArray[Any], c: NDArray[Any], d: NDArray[Any]
) -> NDArray[Any]:
    """Distance between segments a-b and c-d, row-wise ((M, D) each, D = 2 or 3). Returns (M,).

    The squared distance between ``a + s (b - a)`` and ``c + t (d - c)`` is convex in (s, t),
    so its minimum on the unit square is on an edge (an endpoint's distance to the other
    segment) or at the lines' closest points when both parameters are inside; in the plane
    those lines meet there, which is the crossing test."""
    dist = np.minimum.reduce(
        [
            point_segment_distance(a, c, d),
            point_segment_distance(b, c, d),
            point_segment_distance(c, a, b),
            point_segment_distance(d, a, b),
        ]
    )
    if a.shape[-1] == 2:
        return np.where(segments_intersect(a, b, c, d), 0.0, dist)
    u, w, r = b - a, d - c, a - c
    uu, ww, uw = (u * u).sum(-1), (w * w).sum(-1), (u * w).sum(-1)
    ur, wr = (u * r).sum(-1), (w * r).sum(-1)
    det = uu * ww - uw * uw
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (uw * wr - ww * ur) / det
        t = (uu * wr - uw * ur) / det
    inside = (det > 1e-12 * np.maximum(uu * ww, 1e-300)) & (s > 0) & (s < 1) & (t > 0) & (t < 1)
    gap = r + np.where(inside, s, 0.0)[..., None] * u - np.where(inside, t, 0.0)[..., None] * w
    return np.where(inside, np.minimum(dist, np.linalg.norm(gap, axis=-1)), dist)


def line_conflicts(problem: Problem, reach: float) -> NDArray[Any]:
    """Pairs (M, 2), i < j, whose straight start-goal lines come within ``reach`` (m), in 3D
    in the ellipsoid metric."""
    n = problem.n
    i, j = np.triu_indices(n, 1)
    out = []
    block = 200_000
    s, g = problem.robot.metric(problem.starts), problem.robot.metric(problem.goals)
    for lo in range(0, i.size, block):
        ii, jj = i[lo : lo + block], j[lo : lo + block]
        d = segment_segment_distance(s[ii], g[ii], s[jj], g[jj])
        keep = d < reach
        out.append(np.stack([ii[keep], jj[keep]], axis=1))
    return np.concatenate(out, axis=0) if out else np.zeros((0, 2), dtype=int)


def grid_pair_distance(pa: NDArray[Any], pb: NDArray[Any]) -> NDArray[Any]:
    """Continuous-time closest approach of trajectories sampled on one grid.

    ``pa``, ``pb``: (K+1, M, D) positions, linear between rows (in 3D in the ellipsoid
    metric). Returns (M,) minima over time.
    """
    dim = pa.shape[-1]
    d0 = (pa[:-1] - pb[:-1]).reshape(-1, dim)
    dv = ((pa[1:] - pb[1:]) - (pa[:-1] - pb[:-1])).reshape(-1, dim)
    k, m = pa.shape[0] - 1, pa.shape[1]
    return closest_approach(d0, dv).reshape(k, m).min(axis=0)
