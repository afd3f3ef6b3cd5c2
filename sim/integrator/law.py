"""The closed loop every robot runs in the integrator (docs/model.md section 7.1): the reference a
waypoint plan defines (:func:`plan_reference`) and the position term of the tracking law
(:func:`position_correction`).

Each robot obeys ``x'' = sat(a_ff + c(r - x) + kd (v_ff - v))``. Written as a cascade, ``kp (r -
x) = kd (kp / kd) (r - x)`` is a velocity correction; once the position error is so large that the
command saturates (beyond ``a / (kp / kd)^2``), that correction is capped at the speed from which
``a`` can still brake over the error, ``sqrt(2 a |r - x|)`` (continuous and smooth at the
switch). Below the switch this is exactly the PD law; above it, a plain saturated PD loop would
overshoot by metres and ring for minutes when ``a`` is small, which says more about the
controller than about the plan.
"""

from __future__ import annotations

import numpy as np

from planner._types import FloatArray
from planner.problem import Plan


def plan_reference(plan: Plan, t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """A plan's own motion (linear between waypoints, at rest before and after it): positions
    (M, N, 2) m and segment velocities (M, N, 2) m/s at times ``t`` (M,) s."""
    times = plan.times
    pos = plan.positions
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    t0 = times[seg]
    dur = times[seg + 1] - t0
    vel = (pos[seg + 1] - pos[seg]) / dur[:, None, None]
    tau = np.clip(t - t0, 0.0, dur)
    ref = pos[seg] + tau[:, None, None] * vel
    after = t >= times[-1]
    ref[after] = pos[-1]
    vel[after] = 0.0
    before = t <= times[0]
    ref[before] = pos[0]
    vel[before] = 0.0
    return ref, vel


def position_correction(error: FloatArray, kp: float, kd: float, a_lim: float) -> FloatArray:
    """The position term of the command, (N, 2) m/s^2, for position errors ``error`` (N, 2) m.

    ``kp * error`` while ``|error| <= a_lim / g^2`` with ``g = kp / kd``; beyond that ``kd`` times
    the braking-limited velocity correction ``sqrt(2 a_lim (|error| - a_lim / (2 g^2)))`` along
    the error, which meets ``g |error|`` with the same value and slope at the switch.
    """
    if kd <= 0.0 or a_lim <= 0.0:
        return kp * error
    gain = kp / kd
    switch = a_lim / gain**2
    norm = np.linalg.norm(error, axis=1)
    far = norm > switch
    out = kp * error
    if far.any():
        speed = np.sqrt(2.0 * a_lim * (norm[far] - 0.5 * switch))
        out[far] = (kd * speed / norm[far])[:, None] * error[far]
    return out


__all__ = ["plan_reference", "position_correction"]
