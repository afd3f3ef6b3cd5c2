"""Lower bounds for measuring plans (MODEL.md section 6)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def rest_to_rest_time(length: NDArray[np.float64] | float, v_max: float, a_max: float) -> NDArray[np.float64]:
    """Shortest rest-to-rest time over ``length`` (m) with speed and acceleration limits."""
    L = np.asarray(length, dtype=float)
    full = L / v_max + v_max / a_max
    short = 2.0 * np.sqrt(np.maximum(L, 0.0) / a_max)
    return np.where(L >= v_max**2 / a_max, full, short)


def makespan_lower_bound(starts: NDArray[np.float64], goals: NDArray[np.float64], v_max: float, a_max: float) -> float:
    """``max_i`` rest-to-rest time of robot i along its straight line to its goal (s)."""
    L = np.linalg.norm(goals - starts, axis=1)
    return float(rest_to_rest_time(L, v_max, a_max).max())


def path_length_lower_bound(starts: NDArray[np.float64], goals: NDArray[np.float64]) -> float:
    """Sum of straight-line distances (m)."""
    return float(np.linalg.norm(goals - starts, axis=1).sum())
