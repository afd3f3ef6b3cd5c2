"""Rest-to-rest trapezoidal time scaling, the timing law of straight synchronised lines."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray
from planner.bounds import rest_to_rest_time


def trapezoid_progress(
    t: NDArray[Any], length: NDArray[Any], v_max: float, a_max: float
) -> NDArray[Any]:
    """Arc length at times ``t`` (..., N) of the fastest rest-to-rest profile over ``length`` (N,).

    Before t = 0 the robot rests at 0, after its profile ends it rests at ``length``.
    """
    L = np.asarray(length, dtype=float)
    long = L >= v_max**2 / a_max
    t_acc = np.where(long, v_max / a_max, np.sqrt(np.maximum(L, 0.0) / a_max))
    total = np.where(long, L / v_max + v_max / a_max, 2.0 * t_acc)
    v_peak = a_max * t_acc
    tc = np.clip(t, 0.0, total)
    s = np.where(
        tc < t_acc,
        0.5 * a_max * tc**2,
        np.where(
            tc > total - t_acc,
            L - 0.5 * a_max * (total - tc) ** 2,
            0.5 * a_max * t_acc**2 + v_peak * (tc - t_acc),
        ),
    )
    return np.clip(s, 0.0, L)


def trapezoid_samples(
    length: float, v_max: float, a_max: float, count: int
) -> tuple[FloatArray, FloatArray]:
    """Times (count,) and arc lengths (count,) of the fastest rest-to-rest profile over ``length``.

    Samples are uniform in time, which keeps the discrete acceleration (docs/model.md section 6)
    at or below ``a_max`` for the sampled piecewise-linear path.
    """
    if length <= 0:
        return np.linspace(0.0, 1e-3, count), np.zeros(count)
    total = float(rest_to_rest_time(length, v_max, a_max))
    t = np.linspace(0.0, total, count)
    return t, trapezoid_progress(t, np.asarray(length), v_max, a_max)
