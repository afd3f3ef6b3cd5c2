"""Lower bounds for measuring plans (docs/model.md section 6)."""

from __future__ import annotations

import numpy as np

from planner._types import FloatArray


def rest_to_rest_time(length: FloatArray | float, v_max: float, a_max: float) -> FloatArray:
    """Shortest rest-to-rest time over ``length`` (m) with speed and acceleration limits."""
    L = np.asarray(length, dtype=float)
    full = L / v_max + v_max / a_max
    short = 2.0 * np.sqrt(np.maximum(L, 0.0) / a_max)
    return np.where(L >= v_max**2 / a_max, full, short)


def makespan_lower_bound(
    starts: FloatArray, goals: FloatArray, v_max: float, a_max: float
) -> float:
    """``max_i`` rest-to-rest time of robot i along its straight line to its goal (s)."""
    L = np.linalg.norm(goals - starts, axis=1)
    return float(rest_to_rest_time(L, v_max, a_max).max())


def path_length_lower_bound(starts: FloatArray, goals: FloatArray) -> float:
    """Sum of straight-line distances (m)."""
    return float(np.linalg.norm(goals - starts, axis=1).sum())
