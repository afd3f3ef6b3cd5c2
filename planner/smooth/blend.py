"""A faster smooth plan that does not stop at the waypoints: parabolic blends (C1, degree 2).

The linear plan moves robot i at constant velocity ``v_k`` on segment k (rest before and after).
Around every waypoint k, at time ``t_k``, the corner is replaced on ``[t_k - h_k, t_k + h_k]`` by
constant acceleration ``(v_k - v_{k-1}) / (2 h_k)``: the velocity passes linearly from one segment's
to the next, so the curve leaves the first line and joins the second exactly at the blend's ends
(the blend is symmetric), and between blends robots move on the plan's own segments. All robots
share the breakpoints because the plan's times are shared. With ``h_k = f min(dt_{k-1}, dt_k) / 2``
inside and ``f dt / 4`` at the two ends, the blend's acceleration is at most the linear
certificate's discrete acceleration divided by f (equal for uniform steps and f = 1), and the
speed is a convex combination of two segment speeds, so within ``max_speed``. When a blend's
acceleration exceeds ``max_accel`` the whole plan is slowed uniformly by
``lambda = sqrt(worst / max_accel)`` (velocities / lambda, accelerations / lambda**2).

What blends do not keep: robots cut corners by up to ``|v_k - v_{k-1}| h_k / 4``, so pairs and
obstacles may come closer than in the linear plan. Nothing here is safe by argument:
:func:`planner.smooth.smooth_plan` accepts a blended trajectory only if
:func:`planner.smooth.certify_trajectory` passes it; :func:`certified_blend` shrinks ``f`` at the
waypoints whose blends come too close (smaller cuts, a slower plan) before giving up, and the
caller falls back to the stopping baseline.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from planner._types import FloatArray, IndexArray
from planner.certificate import Certificate, segment_velocities
from planner.problem import Plan, Problem
from planner.smooth.certify import (
    certify_trajectory,
    metric_trajectory,
    piece_clearances,
    piece_separations,
)
from planner.smooth.trajectory import Trajectory, merge_pieces

log = logging.getLogger(__name__)

#: A linear stretch shorter than this fraction of its segment is dropped (blends that touch).
GAP_TOL = 1e-12
#: Smallest blend (fraction of the largest that fits) certified_blend tries before giving up.
MIN_FRACTION = 1.0 / 64.0
#: Rounds of certified_blend's search, and when it stops bisecting a waypoint's fraction.
ROUNDS = 10
#: Relative margin a blend keeps beyond 2R and R, so that waypoints sampled densely from the curve
#: still certify as a linear plan (a chord of a piece with |a| <= a_max strays at most
#: a_max dt**2 / 8 from it: 25 um for dt = 10 ms and a_max = 2 m/s^2).
MARGIN = 1e-3
BISECT_TOL = 0.05


def blend_plan(problem: Problem, plan: Plan, fraction: float | FloatArray = 1.0) -> Trajectory:
    """Parabolic blends of half-width ``fraction`` (a number, or one per waypoint (K+1,)) of the
    largest that fits (see the module docstring), slowed uniformly if a blend would exceed
    ``max_accel``. Degree 2, C1; starts at ``plan.times[0]`` at rest at the starts and ends at
    rest at the goals, ``h_0 + h_K`` (times the slow-down) later than the plan."""
    return _blends(problem, plan, fraction)[0]


def _blends(
    problem: Problem, plan: Plan, fraction: float | FloatArray
) -> tuple[Trajectory, IndexArray]:
    """The blended trajectory and the index (K+1,) of each waypoint's blend piece."""
    dt = np.diff(plan.times)
    v = segment_velocities(plan)  # (K, N, D)
    k_seg = dt.shape[0]
    f = np.broadcast_to(np.asarray(fraction, dtype=float), (k_seg + 1,))
    zero = np.zeros_like(v[:1])
    vpad = np.concatenate([zero, v, zero])  # corner k: from vpad[k] to vpad[k+1]
    room = np.empty(k_seg + 1)
    room[0], room[-1] = dt[0] / 4.0, dt[-1] / 4.0
    if k_seg > 1:
        room[1:-1] = np.minimum(dt[:-1], dt[1:]) / 2.0
    half = f * room
    jump = np.linalg.norm(np.diff(vpad, axis=0), axis=2).max(axis=1)  # (K+1,)
    worst = float((jump / (2.0 * half)).max())
    scale = max(1.0, math.sqrt(worst / problem.robot.max_accel))
    dt, v, vpad, half = dt * scale, v / scale, vpad / scale, half * scale
    p = plan.positions
    # Corner k's blend, then (where time is left) segment k's straight piece, all at once.
    blend = np.stack(
        [
            p - vpad[:-1] * half[:, None, None],
            vpad[:-1],
            np.diff(vpad, axis=0) / (4.0 * half)[:, None, None],
        ],
        axis=3,
    )  # (K+1, N, D, 3)
    gap = dt - half[:-1] - half[1:]
    straight = gap > GAP_TOL * dt  # (K,)
    line = np.stack([p[:-1] + v * half[:-1, None, None], v, np.zeros_like(v)], axis=3)
    # Piece order: blend 0, [line 0], blend 1, [line 1], ..., blend K.
    slot = np.zeros(2 * k_seg + 1, dtype=bool)
    slot[0::2] = True
    slot[1::2] = straight
    durations = np.empty(2 * k_seg + 1)
    durations[0::2] = 2.0 * half
    durations[1::2] = gap
    coeffs = np.empty((2 * k_seg + 1, *blend.shape[1:]))
    coeffs[0::2] = blend
    coeffs[1::2] = line
    position = np.cumsum(slot) - 1  # each slot's piece index once the empty lines are dropped
    corner = position[0::2].astype(np.intp)
    traj = Trajectory(durations[slot], coeffs[slot], float(plan.times[0]))
    return traj, corner


def certified_blend(
    problem: Problem, plan: Plan, deadline: float | None = None
) -> tuple[Trajectory, Certificate] | None:
    """Blends that pass :func:`planner.smooth.certify_trajectory`, with their certificate, or
    None.

    Only blend pieces can come closer than the linear plan (between blends robots are on the
    plan's own segments), and a blend's shape depends on its own fraction only (the uniform
    slow-down does not move it), so each waypoint's fraction is searched on its own, all at
    once: full blends first; where one comes closer than 2R to another robot or R to an
    obstacle (plus ``MARGIN``), halve it until it passes (down to ``MIN_FRACTION``), then
    bisect between the largest passing and the smallest failing fraction for the rounds left
    (``ROUNDS`` in all).
    The slow-down follows the sharpest blend left."""
    r = problem.robot.radius
    size = plan.times.shape[0]
    good = np.zeros(size)  # largest fraction known to pass (0: not yet)
    bad = np.full(size, np.inf)  # smallest fraction known to fail
    f = np.ones(size)
    for _ in range(ROUNDS):
        traj, corner = _blends(problem, plan, f)
        built = f
        sep = piece_separations(metric_trajectory(problem, traj), 2.0 * r, deadline)[corner]
        clear = piece_clearances(problem, traj, deadline)[corner]
        fails = (sep < 2.0 * r * (1.0 + MARGIN)) | (clear < r * (1.0 + MARGIN))
        good = np.where(fails, good, np.maximum(good, f))
        bad = np.where(fails, np.minimum(bad, f), bad)
        if (good == 0).any() and (bad[good == 0] < MIN_FRACTION).any():
            return None
        settled = ~np.isfinite(bad) | (bad - good <= BISECT_TOL)
        if settled.all():
            break
        f = np.where(good == 0, 0.5 * np.minimum(bad, 1.0), 0.5 * (good + np.minimum(bad, 1.0)))
        f = np.where(settled, good, f)
    if (good == 0).any():
        return None
    if not np.array_equal(good, built):  # else the last round's blends are these
        traj = _blends(problem, plan, good)[0]
    # Straight stretches between blends are one polynomial: merged losslessly, then certified.
    traj = merge_pieces(traj)
    cert = certify_trajectory(problem, traj, deadline)
    if not cert.ok:
        log.debug("blends rejected: %s", "; ".join(cert.violations))
    return (traj, cert) if cert.ok else None
