"""The ``altitude`` planner (3D only): streams that would cross pass above and below each other.

Its plan is the altitude guess of :mod:`planner.trajectory.altitude` itself: every robot on its
straight synchronised line, the robots of a conflict lifted or lowered by ``1.25 H`` over the
fractions where it would be within 2R of the other, and ramped in and out of it. The waypoints
are timed with one step as short as the limits allow (docs/model.md section 6: the speed on
every segment and the discrete acceleration at every waypoint, rest before and after, scale
with 1/dt and 1/dt^2), then each segment is shortened as far as its own limits allow
(:func:`planner.trajectory.retime.retime`, which keeps every pair's closest approach). Cheap and
near the rest-to-rest bound where the conflict graph is two-coloured (two crossing columns);
where it is not (an antipodal swap) the certificate refuses it and ``auto`` goes on. A robot whose
line passes a prism with a top is lifted over it
(:func:`planner.trajectory.altitude.obstacle_lifts`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from planner.problem import Plan, PlanResult, Problem, Status
from planner.trajectory._common import failed, finished, out_of_time, precheck
from planner.trajectory.altitude import altitude_guess
from planner.trajectory.guesses import straight_guess
from planner.trajectory.options import PlanOptions
from planner.trajectory.registry import register
from planner.trajectory.retime import retime

METHOD = "altitude"
#: Waypoints of the plan, less one: few, so the flown curve (corners blended) keeps within the
#: 31 pieces a Crazyflie holds (48 gave 79 pieces on two crossing columns of ten, and longer
#: curves: 10.11 s there against 9.89 s with 16, 7.02 s against 6.87 s past a pillar).
STEPS = 16
#: The uniform step keeps this share of the limits (retime's own slack is smaller).
LIMIT_MARGIN = 1.0 - 1e-4


def _why_not(problem: Problem) -> str | None:
    if problem.dim == 3:
        return None
    return "altitude plans [x, y, z] points: a planar request has no altitude to use"


def uniform_times(positions: np.ndarray, max_speed: float, max_accel: float) -> np.ndarray:
    """Times (K+1,) of the shortest uniform step that keeps ``positions`` (K+1, N, D) within
    the limits: segment speeds, inner accelerations and the rest-padded ones at both ends."""
    v, a = max_speed * LIMIT_MARGIN, max_accel * LIMIT_MARGIN
    dp = np.linalg.norm(np.diff(positions, axis=0), axis=2)
    d2p = np.linalg.norm(positions[2:] - 2.0 * positions[1:-1] + positions[:-2], axis=2)
    ends = max(float(dp[0].max()), float(dp[-1].max()))
    dt = max(
        float(dp.max()) / v,
        math.sqrt(float(d2p.max(initial=0.0)) / a),
        math.sqrt(2.0 * ends / a),
        1e-9,
    )
    return dt * np.arange(positions.shape[0])


@register(
    METHOD,
    cost_rank=25,
    description="3D: crossing streams pass above and below each other on their straight lines",
    why_not=_why_not,
)
def plan_altitude(problem: Problem, options: PlanOptions) -> PlanResult:
    started = time.perf_counter()
    if options.remaining() <= 0:
        return out_of_time(options, METHOD, started, "lifting the crossing streams")
    infeasible = precheck(problem, METHOD, started)
    if infeasible is not None:
        return infeasible
    x = altitude_guess(problem, STEPS, options.deadline)
    if np.array_equal(x, straight_guess(problem, STEPS)):
        return failed(
            Status.NOT_CERTIFIED,
            METHOD,
            "no two straight lines come within 2R of each other and none passes a prism with a "
            "top: there is nothing to pass above or below (straight plans these lines)",
            started,
        )
    lim = problem.robot
    plan = Plan(uniform_times(x, lim.max_speed, lim.max_accel), x)
    plan = retime(plan, lim, deadline=options.deadline)
    return finished(plan, METHOD, started, 1)


__all__ = ["METHOD", "plan_altitude", "uniform_times"]
