"""Retiming: the same waypoints, shorter segment durations.

Every robot keeps its waypoint sequence and all robots share the new times, so the joint motion
on each segment is the same straight interpolation as before: every pair's closest approach and
every obstacle clearance are exactly unchanged. Only the speeds and accelerations change, and
each segment is shortened (by bisection, in forward and backward sweeps) as far as the limits of
docs/model.md section 6 allow at its own and its neighbours' waypoints. Every step keeps the plan
within the limits, so stopping at a deadline leaves a valid (if less shortened) plan.
"""

from __future__ import annotations

import time

import numpy as np

from planner._types import FloatArray
from planner.problem import Plan, RobotLimits

#: Relative slack kept below each limit.
SLACK = 1e-6


def _within_limits(dp: FloatArray, dt: FloatArray, k: int, lim: RobotLimits) -> bool:
    """Speed on segment k and acceleration at its two waypoints, with rest padding."""
    steps = len(dt)
    v_max = lim.max_speed * (1.0 - SLACK)
    a_max = lim.max_accel * (1.0 - SLACK)
    if float(np.linalg.norm(dp[k], axis=1).max()) > v_max * dt[k]:
        return False
    for w in (k, k + 1):
        v_in = dp[w - 1] / dt[w - 1] if w >= 1 else 0.0
        v_out = dp[w] / dt[w] if w < steps else 0.0
        mean = 0.5 * ((dt[w - 1] if w >= 1 else 0.0) + (dt[w] if w < steps else 0.0))
        if float(np.linalg.norm(np.asarray(v_out - v_in), axis=-1).max()) > a_max * mean:
            return False
    return True


def retime(
    plan: Plan,
    limits: RobotLimits,
    sweeps: int = 20,
    bisections: int = 24,
    deadline: float | None = None,
) -> Plan:
    """``plan`` with each segment as short as the limits allow; waypoints (K+1, N, 2) unchanged.

    The input must already be within the limits (each step only shrinks a duration while every
    constraint it touches still holds), so the result is too. Past ``deadline`` (a
    ``time.monotonic()`` instant) it stops shortening and returns what it has.
    """
    dp = np.diff(plan.positions, axis=0)
    dt = np.diff(plan.times).astype(float)
    order = list(range(len(dt))) + list(range(len(dt) - 1, -1, -1))
    for _ in range(sweeps):
        changed = False
        for k in order:
            if deadline is not None and time.monotonic() > deadline:
                return _with_durations(plan, dt)
            current = dt[k]
            lo, hi = 0.0, current
            for _ in range(bisections):
                mid = 0.5 * (lo + hi)
                dt[k] = mid
                if _within_limits(dp, dt, k, limits):
                    hi = mid
                else:
                    lo = mid
            dt[k] = hi
            changed |= hi < current * (1.0 - 1e-6)
        if not changed:
            break
    return _with_durations(plan, dt)


def _with_durations(plan: Plan, dt: FloatArray) -> Plan:
    return Plan(plan.times[0] + np.concatenate([[0.0], np.cumsum(dt)]), plan.positions)
