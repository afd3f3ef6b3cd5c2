"""Timing on fixed straight lines: robots keep their straight start-goal lines and wait instead of
colliding.

A priority scheme with exact timing. Every robot follows the fastest rest-to-rest profile along its
line, started after a delay that is a whole number of grid steps ``dt``. Robots are planned one at a
time in priority order; each takes the smallest delay for which its sampled trajectory keeps at
least 2R (closest approach under linear motion between grid points, so in continuous time) from
every robot already planned, including robots still waiting at their starts or resting at their
goals. A robot whose start lies in the path of an earlier robot is moved ahead of it and the pass
restarts. Profiles are sampled on a uniform grid, so the sampled speed and the discrete
acceleration (docs/model.md section 6) never exceed the limits of the continuous profile.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.bounds import makespan_lower_bound, rest_to_rest_time
from planner.problem import Plan, PlanResult, Problem, Status
from planner.trajectory._common import (
    failed,
    finished,
    grid_pair_distance,
    line_conflicts,
    out_of_time,
    precheck,
)
from planner.trajectory.options import PlanOptions
from planner.trajectory.profile import trapezoid_progress
from planner.trajectory.registry import register

log = logging.getLogger(__name__)

METHOD = "timing"
#: Grid steps per lower-bound makespan.
STEPS = 30
#: The plan may last at most this many lower-bound makespans (plus one per 10 robots).
HORIZON_FACTOR = 3.0
#: Limits are scaled down by this factor so round-off never crosses the certificate's limits.
LIMIT_MARGIN = 1.0 - 1e-4
#: Separation margin (relative to 2R) demanded by the planner's own checks.
SEP_MARGIN = 1.0 + 1e-6
DELAY_CHUNK = 16


def _positions(
    problem: Problem,
    idx: NDArray[Any],
    delays: NDArray[Any],
    t: NDArray[Any],
    v: float,
    a: float,
) -> NDArray[Any]:
    """Positions (K+1, M, D) of robots ``idx`` started after ``delays`` (M,) s, on grid ``t``."""
    s0, g = problem.starts[idx], problem.goals[idx]
    length = np.linalg.norm(g - s0, axis=1)
    s = trapezoid_progress(t[:, None] - delays[None, :], length, v, a)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(length[:, None] > 0, (g - s0) / length[:, None], 0.0)
    return s0[None] + s[:, :, None] * u[None]


def swapping_pair(problem: Problem) -> tuple[int, int] | None:
    """Two robots x, y with goal x within R/2 of start y and goal y within R/2 of start x, or None.

    On straight lines such a pair always collides, whatever the timing: along the direction
    from start x to start y their order must flip, and when it does both are within R/2 of the
    line through the starts, so at most R apart.
    """
    from scipy.spatial import cKDTree

    half = 0.5 * problem.robot.radius
    starts, goals = problem.robot.metric(problem.starts), problem.robot.metric(problem.goals)
    dist, idx = cKDTree(starts).query(goals, distance_upper_bound=half)
    for x in np.flatnonzero(np.isfinite(dist)):
        y = int(idx[x])
        if y != x and np.linalg.norm(goals[y] - starts[x]) < half:
            return int(x), y
    return None


@register(METHOD, cost_rank=40, description="straight lines, robots wait in priority order")
def plan_timing(problem: Problem, options: PlanOptions) -> PlanResult:
    """Plan by delaying robots along their straight lines; see the module docstring."""
    started = time.perf_counter()
    pre = precheck(problem, METHOD, started)
    if pre is not None:
        return pre
    if options.remaining() <= 0:
        return out_of_time(options, METHOD, started, "checking the straight lines")
    swap = swapping_pair(problem)
    if swap is not None:
        x, y = swap
        return failed(
            Status.NOT_CERTIFIED,
            METHOD,
            f"robots {x} and {y} swap places on one straight line: waiting on it cannot "
            "help; use a planner that leaves the straight lines (scp, nlp)",
            started,
        )
    n = problem.n
    r = problem.robot.radius
    v = problem.robot.max_speed * LIMIT_MARGIN
    a = problem.robot.max_accel * LIMIT_MARGIN
    lengths = np.linalg.norm(problem.goals - problem.starts, axis=1)
    durations = rest_to_rest_time(lengths, v, a)
    t_lb = max(makespan_lower_bound(problem.starts, problem.goals, v, a), 1e-6)
    dt = t_lb / STEPS
    k_cap = int(math.ceil((HORIZON_FACTOR + n / 10.0) * t_lb / dt))
    t = dt * np.arange(k_cap + 1)
    if t[-1] < durations.max():
        return failed(Status.INFEASIBLE, METHOD, "internal horizon shorter than a profile", started)

    pairs = line_conflicts(problem, 2.0 * r * SEP_MARGIN)
    neighbours: list[set[int]] = [set() for _ in range(n)]
    for i, j in pairs:
        neighbours[int(i)].add(int(j))
        neighbours[int(j)].add(int(i))
    if not pairs.size:
        delays = np.zeros(n)
        return _emit(problem, delays, t, v, a, durations, started, 0)

    # Robots whose goal lies on other lines go late, whose start lies on other lines go early.
    sep = 2.0 * r * SEP_MARGIN
    on_start = np.zeros(n)
    on_goal = np.zeros(n)
    from planner.geometry import point_segment_distance

    # Separation is judged in the ellipsoid metric (3D); the profiles run on the true lines.
    metric = problem.robot.metric
    starts, goals = metric(problem.starts), metric(problem.goals)
    for i, j in pairs:
        for x, y in ((i, j), (j, i)):
            seg_a, seg_b = starts[y], goals[y]
            if point_segment_distance(starts[x], seg_a, seg_b) < sep:
                on_start[x] += 1
            if point_segment_distance(goals[x], seg_a, seg_b) < sep:
                on_goal[x] += 1
    order = list(np.lexsort((-lengths, on_goal - on_start)))

    restarts = 0
    max_restarts = 3 * n
    iterations = 0
    while True:
        delays = np.full(n, np.nan)
        planned: list[int] = []
        traj = np.zeros((t.size, n, problem.dim))  # planned robots, in the metric
        restart = False
        for j in order:
            if options.remaining() <= 0:
                return out_of_time(options, METHOD, started, "choosing waiting times")
            iterations += 1
            others = np.array([i for i in planned if i in neighbours[j]], dtype=int)
            max_delay = int(math.floor((t[-1] - durations[j]) / dt))
            chosen = -1
            if others.size == 0:
                chosen = 0
            else:
                fixed = traj[:, others, :]
                for lo in range(0, max_delay + 1, DELAY_CHUNK):
                    cand = np.arange(lo, min(lo + DELAY_CHUNK, max_delay + 1))
                    pj = metric(
                        _positions(problem, np.full(cand.size, j), cand * dt, t, v, a)
                    )  # (K+1, C, D)
                    # Every candidate against every planned neighbour: (K+1, C*M, D).
                    pa = np.repeat(pj, others.size, axis=1)
                    pb = np.tile(fixed, (1, cand.size, 1))
                    dmin = grid_pair_distance(pa, pb).reshape(cand.size, others.size).min(axis=1)
                    ok = np.flatnonzero(dmin >= sep)
                    if ok.size:
                        chosen = int(cand[ok[0]])
                        break
            if chosen < 0:
                # Which planned neighbours pass through j's start while j waits there?
                rest = np.repeat(starts[j][None, None, :], t.size, axis=0)
                blockers = [i for i in others if grid_pair_distance(rest, traj[:, [i], :])[0] < sep]
                if not blockers or restarts >= max_restarts:
                    return failed(
                        Status.NOT_CERTIFIED,
                        METHOD,
                        f"robot {j} finds no waiting time on its straight line that avoids every "
                        "other robot (its goal or start lies on other robots' lines); "
                        "use a planner that leaves the straight lines (scp, nlp)",
                        started,
                        iterations,
                    )
                first = min(order.index(i) for i in blockers)
                order.remove(j)
                order.insert(first, j)
                restarts += 1
                restart = True
                break
            delays[j] = chosen * dt
            traj[:, j, :] = metric(
                _positions(problem, np.array([j]), delays[[j]], t, v, a)[:, 0, :]
            )
            planned.append(j)
        if not restart:
            break
    return _emit(problem, delays, t, v, a, durations, started, iterations)


def _emit(
    problem: Problem,
    delays: NDArray[Any],
    t: NDArray[Any],
    v: float,
    a: float,
    durations: NDArray[Any],
    started: float,
    iterations: int,
) -> PlanResult:
    end = float(np.max(delays + durations))
    k_end = max(2, int(math.ceil(end / (t[1] - t[0]) - 1e-9)))
    times = t[: k_end + 1]
    pos = _positions(problem, np.arange(problem.n), delays, times, v, a)
    pos[0] = problem.starts
    pos[-1] = problem.goals
    log.debug("timing: makespan %.3f s, largest delay %.3f s", times[-1], delays.max())
    return finished(
        Plan(times=times.copy(), positions=pos),
        METHOD,
        started,
        iterations,
        delays=delays.tolist(),
    )
