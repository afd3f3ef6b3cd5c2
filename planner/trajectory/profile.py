"""Rest-to-rest trapezoidal time scaling, the timing law of straight synchronised lines."""

from __future__ import annotations

import numpy as np

from planner._types import FloatArray


def trapezoid_samples(
    length: float, v_max: float, a_max: float, count: int
) -> tuple[FloatArray, FloatArray]:
    """Times (count,) and arc lengths (count,) of the fastest rest-to-rest profile over ``length``.

    Samples are uniform in time, which keeps the discrete acceleration (MODEL.md section 6) at or
    below ``a_max`` for the sampled piecewise-linear path.
    """
    if length <= 0:
        return np.linspace(0.0, 1e-3, count), np.zeros(count)
    if length >= v_max**2 / a_max:
        t_acc = v_max / a_max
        total = length / v_max + t_acc
        v_peak = v_max
    else:
        t_acc = np.sqrt(length / a_max)
        total = 2 * t_acc
        v_peak = a_max * t_acc
    t = np.linspace(0.0, total, count)
    s = np.where(
        t < t_acc,
        0.5 * a_max * t**2,
        np.where(
            t > total - t_acc,
            length - 0.5 * a_max * (total - t) ** 2,
            0.5 * a_max * t_acc**2 + v_peak * (t - t_acc),
        ),
    )
    return t, np.clip(s, 0.0, length)
