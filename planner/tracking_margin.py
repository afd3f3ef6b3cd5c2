"""How far the integrator's tracker strays from a linear plan, and the separation that needs
(docs/model.md section 7.4).

Every robot of the closed-loop check (docs/model.md section 7.1) obeys
``x'' = sat(a_ff + KP (r - x) + KD (v_ff - v))``: ``r`` the plan's piecewise-linear motion,
``v_ff`` its segment velocities interpolated between the segment midpoints (zero at the first and
last waypoint) and ``a_ff`` that interpolation's slope. While the command is below the limit (and
the position error inside the position term's linear part) the error ``e = x - r`` solves

    e'' + KD e' + KP e = a_ff + KD w,    w = v_ff - r',

from rest, with ``e'`` jumping by minus the plan's velocity jump at every waypoint. This module
computes that error exactly (the forcing is linear on every half-segment, so an augmented
matrix exponential carries ``(e, e', f, f')`` exactly) at the nodes of a fine grid, bounds it
between the nodes by the chord plus ``h^2 / 8`` times a bound on ``|e''|``, checks that the
command stays below the limit (then the law really is linear and the bound is the tracker's), and
from it bounds every pair's tracked distance from below (:func:`check_tracking`) and gives the
extra separation a pair needs on a segment (:func:`pair_margins`) for a planner to plan with.

The gains are the tracker's (:data:`KP`, :data:`KD`; the integrator takes its defaults from
here): critically damped, ``KD^2 = 4 KP``, for which the error is the convolution of ``w`` with
the positive kernel ``(1 + wt) exp(-wt)`` (``w0 = sqrt(KP)``) of integral ``2 / w0``, so
``|e| <= (2 / w0) sup|w|`` and ``|e'| <= 2 sup|w|``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray
from planner.geometry import closest_approach, segment_polygon_distance, swept_box_pairs
from planner.prism import band, segments_clearance
from planner.problem import Plan, Problem

#: The tracker's gains on position (1/s^2) and velocity (1/s) error: critically damped, 5 rad/s.
KP = 25.0
KD = 10.0
#: Grid step: the chord bound between nodes at most this fraction of R (per robot).
CHORD_TOL = 1e-3
#: Grid nodes times robots at most, and nodes at least (a coarser step only loosens the chord
#: bound).
MAX_NODE_ROBOTS = 1_000_000
MIN_NODES = 500
#: The settle window gridded after the plan, in ``1 / sqrt(KP)``; a closed-form bound after it.
SETTLE = 8.0


@dataclass(frozen=True)
class TrackedError:
    """The tracking error of every robot on a grid over the plan and a settle window after it.

    ``times`` (G+1,) s; ``segment`` (G,) the plan segment of each grid interval (K for the settle
    window, the robots' references at rest at the goals); ``reference`` and ``error`` (G+1, N, D)
    m, the plan and the error ``e = x - r`` at the nodes; ``chord`` (G, N) m, how far ``e`` may
    leave the chord between two nodes; ``end_error``, ``end_rate`` (N, D): ``e``, ``e'`` at the
    last node, after which the error is the free response. ``command`` bounds the linear law's
    command (m/s^2), ``largest`` the error's norm (m), over the whole motion; ``commands`` and
    ``feedback`` (2K+1, N) bound, per half-segment (the settle window last) and robot, the
    command and its feedback part ``u - a_ff``.
    """

    times: FloatArray
    segment: NDArray[np.intp]
    reference: FloatArray
    error: FloatArray
    chord: FloatArray
    end_error: FloatArray
    end_rate: FloatArray
    command: float
    largest: float
    commands: FloatArray
    feedback: FloatArray

    def headroom(self) -> FloatArray:
        """Per waypoint and robot (K+1, N), the largest feedback part ``|u - a_ff|`` of the
        command (m/s^2) on the half-segments on either side, whose ``a_ff`` is the waypoint's
        acceleration: a plan whose waypoint accelerations keep that much below the limit keeps
        the command below it (while the feedback stays what it was)."""
        fb = self.feedback[:-1]  # (2K, N): the settle window has no feedforward
        out = np.zeros((fb.shape[0] // 2 + 1, fb.shape[1]))
        out[:-1] = fb[0::2]
        out[1:] = np.maximum(out[1:], fb[1::2])
        return out

    def tail(self, i: NDArray[np.intp], j: NDArray[np.intp]) -> FloatArray:
        """Bounds (M,) on ``|e_i - e_j|`` after the last node: the free response from
        ``(h, h')``, ``(1 + w0 s) exp(-w0 s) h + s exp(-w0 s) h'``, is at most
        ``|h| + |h'| / (w0 e)``."""
        w0 = math.sqrt(KP)
        h0 = np.linalg.norm(self.end_error[i] - self.end_error[j], axis=1)
        h1 = np.linalg.norm(self.end_rate[i] - self.end_rate[j], axis=1)
        return h0 + h1 / (w0 * math.e)

    def robot_bound(self) -> FloatArray:
        """Per segment (K+1 with the settle window) and robot, a bound (K+1, N) on ``|e|``."""
        k = int(self.segment.max()) + 1
        node = np.linalg.norm(self.error, axis=2)  # (G+1, N)
        worst = np.maximum(node[:-1], node[1:]) + self.chord  # (G, N)
        out = np.zeros((k, node.shape[1]))
        np.maximum.at(out, self.segment, worst)
        tail = np.linalg.norm(self.end_error, axis=1) + np.linalg.norm(self.end_rate, axis=1) / (
            math.sqrt(KP) * math.e
        )
        out[-1] = np.maximum(out[-1], tail)
        return out


def _expm(m: FloatArray) -> FloatArray:
    """``exp(m)`` of a small square matrix: the Taylor series to round-off (20 terms at norm at
    most 1/2, whose tail is below 1e-25) after halving ``m`` s times, then s squarings."""
    norm = float(np.abs(m).sum(axis=1).max())
    s = max(0, math.ceil(math.log2(norm)) + 1) if norm > 0.5 else 0
    small = m / 2.0**s
    out = np.eye(m.shape[0])
    term = np.eye(m.shape[0])
    for k in range(1, 21):
        term = term @ small / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def _propagators(length: float, q: int) -> FloatArray:
    """``expm(A s)`` (q+1, 4, 4) at ``s = m length / q``, m = 0..q, for the augmented state
    ``(e, e', f, f')`` with linear forcing ``f``."""
    a = np.array(
        [[0.0, 1.0, 0.0, 0.0], [-KP, -KD, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]]
    )
    step = _expm(a * (length / q))
    out = np.empty((q + 1, 4, 4))
    out[0] = np.eye(4)
    for m in range(1, q + 1):
        out[m] = step @ out[m - 1]
    return out


def _halves(plan: Plan) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The plan's half-segments (2K): durations, the reference velocity ``r'`` on each, and at
    each one's start ``w = v_ff - r'`` and the constant ``a_ff``, plus the plan's velocities
    with rest padded (K+2, N, 2), exactly as the integrator's reference builds them."""
    p = plan.positions
    dt = np.diff(plan.times)
    v = np.diff(p, axis=0) / dt[:, None, None]  # (K, N, 2)
    zero = np.zeros_like(p[:1])
    vpad = np.concatenate([zero, v, zero])
    span = np.concatenate([[dt[0] / 2], (dt[:-1] + dt[1:]) / 2, [dt[-1] / 2]])
    slope = np.diff(vpad, axis=0) / span[:, None, None]  # (K+1, N, 2): a_ff around t_k
    before = np.concatenate([[0.0], dt[:-1] / 2])  # from the last knot to t_k
    v_at = vpad[:-2] + slope[:-1] * before[:, None, None]  # v_ff at t_k, (K, N, 2)
    k = dt.size
    lengths = np.repeat(dt / 2, 2)
    rate = np.repeat(v, 2, axis=0)  # r' on each half
    w0 = np.empty((2 * k,) + p.shape[1:])
    w0[0::2] = v_at - v
    w0[1::2] = 0.0
    acc = np.empty_like(w0)
    acc[0::2] = slope[:-1]
    acc[1::2] = slope[1:]
    return lengths, rate, w0, acc, vpad


def tracking_error(plan: Plan, radius: float) -> TrackedError:
    """The tracking error of ``plan`` under the tracker's linear law (see the module docstring),
    for robots of planning radius ``radius`` (m, sets the grid's chord tolerance). Whether the
    law is linear on it (command below the limit, error inside the position term's linear
    part) is for the caller to judge, from ``command`` and ``largest``."""
    lengths, rate, w_start, acc, vpad = _halves(plan)
    w0 = math.sqrt(KP)
    n = plan.positions.shape[1]
    # Global bounds per robot: |w|, |a_ff|; then |e| <= 2 W / w0, |e'| <= 2 W, and
    # |e''| <= |f| + KD |e'| + KP |e| with |f| <= A + KD W.
    w_end = w_start + acc * lengths[:, None, None]
    big_w = np.maximum(np.linalg.norm(w_start, axis=2), np.linalg.norm(w_end, axis=2)).max(0)
    big_a = np.linalg.norm(acc, axis=2).max(axis=0)
    e1 = 2.0 * big_w
    e0 = 2.0 * big_w / w0
    e2 = big_a + KD * big_w + KD * e1 + KP * e0  # (N,)
    u2 = abs(KD * KD - KP) * e2 + KD * KD * big_a + KD * KP * e1  # bound on |u''|
    h_target = math.sqrt(8.0 * CHORD_TOL * radius / max(float(e2.max()), 1e-12))
    settle = SETTLE / w0
    all_lengths = np.concatenate([lengths, [settle]])
    budget = max(MIN_NODES, MAX_NODE_ROBOTS // n) - all_lengths.size
    if np.ceil(all_lengths / h_target).sum() > budget:
        # sum(ceil(L / h)) <= sum(L) / h + count <= the node budget
        h_target = float(all_lengths.sum()) / budget
    subs = np.maximum(np.ceil(all_lengths / h_target), 1).astype(int)
    cache: dict[tuple[float, int], FloatArray] = {}
    pos = plan.positions
    dim = pos.shape[2]
    times, segment, ref, err, chord = [plan.times[:1]], [], [pos[:1]], [np.zeros((1, n, dim))], []
    e = np.zeros((n, dim))
    de = np.zeros((n, dim))
    commands: list[FloatArray] = []
    feedback: list[FloatArray] = []
    t0 = float(plan.times[0])
    start = pos[0]
    count = lengths.size
    for j in range(count + 1):
        length, q = float(all_lengths[j]), int(subs[j])
        if j % 2 == 0:
            # A waypoint: the reference's velocity jumps, the robot's does not.
            de = de - (vpad[j // 2 + 1] - vpad[j // 2])
        key = (length, q)
        if key not in cache:
            cache[key] = _propagators(length, q)
        prop = cache[key]
        if j < count:
            w_j, a_j, v_j = w_start[j], acc[j], rate[j]
        else:
            w_j = a_j = v_j = np.zeros((n, dim))
        state = np.stack([e, de, a_j + KD * w_j, KD * a_j], axis=-1)  # (N, 2, 4)
        z = np.einsum("mab,ndb->mnda", prop[:, :2], state)  # (q+1, N, 2, 2)
        s = np.linspace(0.0, length, q + 1)
        w_nodes = w_j[None] + s[:, None, None] * a_j[None]
        u = a_j[None] - KP * z[..., 0] + KD * (w_nodes - z[..., 1])
        h = length / q
        rem = h * h / 8.0 * u2
        commands.append((np.linalg.norm(u, axis=2) + rem).max(axis=0))
        feedback.append((np.linalg.norm(u - a_j[None], axis=2) + rem).max(axis=0))
        times.append(t0 + s[1:])
        segment.append(np.full(q, min(j // 2, count // 2)))
        ref.append(start[None] + s[1:, None, None] * v_j[None])
        err.append(z[1:, ..., 0])
        if j == count:
            # At rest after the plan: the free response from (e, e'), whose |h''| =
            # |KP h + KD h'| is bounded by the propagator's sups (1, 1/(w0 e); w0/e, 1).
            n0, n1 = np.linalg.norm(e, axis=1), np.linalg.norm(de, axis=1)
            local = KP * (n0 + n1 / (w0 * math.e)) + KD * (w0 / math.e * n0 + n1)
            chord.append(np.broadcast_to(h * h / 8.0 * np.minimum(e2, local), (q, n)))
        else:
            chord.append(np.broadcast_to(h * h / 8.0 * e2, (q, n)))
        e, de = z[-1, ..., 0], z[-1, ..., 1]
        t0 += length
        start = start + length * v_j
        if j % 2 == 1:
            start = pos[j // 2 + 1]  # the waypoint itself, not the sum of the halves
    error = np.concatenate(err)
    chords = np.concatenate(chord)
    node = np.linalg.norm(error, axis=2)
    largest = float((np.maximum(node[:-1], node[1:]) + chords).max())
    return TrackedError(
        times=np.concatenate(times),
        segment=np.concatenate(segment),
        reference=np.concatenate(ref),
        error=error,
        chord=chords,
        end_error=e,
        end_rate=de,
        command=float(np.max(commands)),
        largest=largest,
        commands=np.stack(commands),
        feedback=np.stack(feedback),
    )


def _nodes(tracked: TrackedError, k: int) -> tuple[int, int]:
    """The grid intervals ``g0 .. g1 - 1`` (nodes ``g0 .. g1``) of segment ``k``."""
    seg = tracked.segment
    return int(np.searchsorted(seg, k, "left")), int(np.searchsorted(seg, k, "right"))


def pair_margins(
    tracked: TrackedError, k: NDArray[np.intp], i: NDArray[np.intp], j: NDArray[np.intp]
) -> FloatArray:
    """For pairs (``i``, ``j``) on plan segments ``k`` (M,), a bound (M,) on ``|e_i - e_j|``
    over the segment: the separation beyond 2R the plan must keep there so that the tracked
    pair keeps 2R (the plan's offset ``r_i - r_j`` minus that bound bounds the tracked one)."""
    out = np.zeros(k.size)
    for kk in np.unique(k):
        sel = np.flatnonzero(k == kk)
        g0, g1 = _nodes(tracked, int(kk))
        ii, jj = i[sel], j[sel]
        rel = tracked.error[g0 : g1 + 1, ii] - tracked.error[g0 : g1 + 1, jj]
        chord = tracked.chord[g0:g1, ii] + tracked.chord[g0:g1, jj]
        out[sel] = np.linalg.norm(rel, axis=2).max(axis=0) + chord.max(axis=0)
    return out


@dataclass(frozen=True)
class TrackingCheck:
    """What :func:`check_tracking` proved of the tracked motion of a linear plan.

    ``min_separation`` and ``min_clearance`` (m) are lower bounds on the tracked pairs' distance
    and the robots' clearance from obstacles (inf when nothing comes near); ``where`` names the
    closest pair and when; ``margin`` (m) is the largest bound on a near pair's relative error,
    the separation the tracker may take from it; ``command`` (m/s^2) and ``largest`` (m) bound
    the linear law's command and error. ``reason`` is None when the bound proves the tracked
    motion keeps 2R and R, else why not, in words."""

    min_separation: float
    min_clearance: float
    where: str
    margin: float
    command: float
    largest: float
    reason: str | None

    @property
    def ok(self) -> bool:
        return self.reason is None


def _pair_minimum(tracked: TrackedError, problem: Problem, plan: Plan) -> tuple[float, str, float]:
    """Lower bound on every tracked pair's distance, where, and the largest relative-error
    bound on a segment among the pairs that come within ``2R`` plus twice the largest robot's
    error bound on it. In 3D all of it in the ellipsoid metric: positions scaled, and every
    error bound times ``max(1, R / H)``, the most the scaling stretches a true error."""
    r = problem.robot.radius
    gain = problem.robot.error_gain(plan.positions.shape[2])  # 1.0 in the plane
    bound = gain * tracked.robot_bound()  # (K+1, N)
    chord = gain * tracked.chord
    pos = problem.robot.metric(plan.positions)
    dim = pos.shape[2]
    k_seg = pos.shape[0] - 1
    x = problem.robot.metric(tracked.reference + tracked.error)
    best, where, margin = np.inf, "", 0.0
    for k in range(k_seg + 1):
        a, b = (pos[k], pos[k + 1]) if k < k_seg else (pos[-1], pos[-1])
        reach = 2.0 * r + 2.0 * float(bound[k].max())
        pairs = swept_box_pairs(a, b, reach)
        if pairs.size == 0:
            continue
        i, j = pairs[:, 0], pairs[:, 1]
        plan_d = closest_approach(a[i] - a[j], (b[i] - b[j]) - (a[i] - a[j]))
        if k < k_seg:
            within = np.flatnonzero(plan_d < reach)
            if within.size:
                seg = np.full(within.size, k)
                found = pair_margins(tracked, seg, i[within], j[within])
                margin = max(margin, gain * float(found.max()))
        apart = plan_d - bound[k, i] - bound[k, j]
        near = apart < 2.0 * r
        if not near.all():
            best = min(best, float(apart[~near].min()))
        i, j = i[near], j[near]
        if i.size == 0:
            continue
        g0, g1 = _nodes(tracked, k)
        rel = x[g0 : g1 + 1, i] - x[g0 : g1 + 1, j]  # (nodes, M, D)
        d = closest_approach(rel[:-1].reshape(-1, dim), np.diff(rel, axis=0).reshape(-1, dim))
        d = d.reshape(g1 - g0, -1) - (chord[g0:g1, i] + chord[g0:g1, j])
        if k == k_seg:
            gap = np.linalg.norm(pos[-1, i] - pos[-1, j], axis=1)
            d = np.vstack([d, (gap - gain * tracked.tail(i, j))[None]])
        at = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[at] < best:
            best = float(d[at])
            t = tracked.times[min(g0 + int(at[0]), tracked.times.size - 1)]
            where = f"robots {int(i[at[1]])} and {int(j[at[1]])} near t = {t:.4g} s"
            if k == 0:
                where += ", on the first segment: their starts leave too little room"
            elif k == k_seg:
                where += ", after the plan, settling at their goals"
    return best, where, margin


def _clearance(tracked: TrackedError, problem: Problem, plan: Plan) -> float:
    """Lower bound on every tracked robot's distance from every obstacle."""
    if not problem.obstacles:
        return float("inf")
    if plan.positions.shape[2] != 2:
        return _prism_clearance(tracked, problem, plan)
    r = problem.robot.radius
    bound = tracked.robot_bound()
    pos = plan.positions
    k_seg = pos.shape[0] - 1
    x = tracked.reference + tracked.error
    tail = np.linalg.norm(tracked.end_error, axis=1) + np.linalg.norm(tracked.end_rate, axis=1) / (
        math.sqrt(KP) * math.e
    )
    best = np.inf
    for o in problem.obstacles:
        for k in range(k_seg + 1):
            a, b = (pos[k], pos[k + 1]) if k < k_seg else (pos[-1], pos[-1])
            plan_d = segment_polygon_distance(a, b, o.vertices)
            near = np.flatnonzero(plan_d < r + bound[k])
            if near.size == 0:
                continue
            g0, g1 = _nodes(tracked, k)
            xa = x[g0:g1, near].reshape(-1, 2)
            xb = x[g0 + 1 : g1 + 1, near].reshape(-1, 2)
            d = segment_polygon_distance(xa, xb, o.vertices).reshape(g1 - g0, -1)
            d = d - tracked.chord[g0:g1, near]
            best = min(best, float(d.min()))
            if k == k_seg:
                best = min(best, float((plan_d[near] - tail[near]).min()))
    return best


def _prism_clearance(tracked: TrackedError, problem: Problem, plan: Plan) -> float:
    """3D :func:`_clearance`: a lower bound on every tracked robot's clearance from every prism
    (:mod:`planner.prism`). A tracked robot inside a prism's band has its reference within its
    error bound ``b`` of it, so inside the band widened by ``b``, and horizontally within ``b`` of
    it: the exact clearance of the plan's segment from the widened band, minus ``b``."""
    bound = tracked.robot_bound()  # (K+1, N), the settle window's tail in the last row
    pos = plan.positions
    k_seg = pos.shape[0] - 1
    height = problem.robot.vertical
    best = np.inf
    for o in problem.obstacles:
        for k in range(k_seg + 1):
            a, b = (pos[k], pos[k + 1]) if k < k_seg else (pos[-1], pos[-1])
            z_range = band(o.z_min, o.z_max, height, float(bound[k].max()))
            d = segments_clearance(a, b, o.vertices, z_range) - bound[k]
            best = min(best, float(d.min()))
    return best


def check_tracking(
    problem: Problem, plan: Plan, tracked: TrackedError | None = None
) -> TrackingCheck:
    """Whether the tracker's error provably leaves the tracked robots 2R apart and R from
    every obstacle (see the module docstring); the bounds and, if not, why. ``tracked``: the
    plan's :func:`tracking_error`, if the caller has it."""
    r = problem.robot.radius
    a_lim = problem.robot.max_accel
    if tracked is None:
        tracked = tracking_error(plan, r)
    sep, where, margin = _pair_minimum(tracked, problem, plan)
    clear = _clearance(tracked, problem, plan)
    switch = a_lim * (KD / KP) ** 2
    reason = None
    if tracked.command > a_lim:
        reason = (
            f"the tracker's command may reach {tracked.command:.4g} m/s^2, above max_accel "
            f"{a_lim:.4g}: the error bound holds only below it"
        )
    elif tracked.largest > switch:
        reason = (
            f"the tracking error may reach {tracked.largest:.4g} m, beyond the tracker's linear "
            f"range {switch:.4g} m"
        )
    elif sep < 2.0 * r:
        reason = (
            f"tracked robots may come {sep:.4g} m apart (< 2R = {2 * r:.4g} m; {where}): the "
            f"tracker's error takes up to {margin:.3g} m from a pair"
        )
    elif clear < r:
        reason = f"a tracked robot may come {clear:.4g} m from an obstacle (< R = {r:.4g} m)"
    return TrackingCheck(sep, clear, where, margin, tracked.command, tracked.largest, reason)


__all__ = [
    "KD",
    "KP",
    "TrackedError",
    "TrackingCheck",
    "check_tracking",
    "pair_margins",
    "tracking_error",
]
