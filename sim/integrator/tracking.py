"""Exact tracking of a piecewise-polynomial reference by PD-controlled double integrators.

Each robot obeys ``x'' = sat(a_ff + kp (r - x) + kd (v_ff - v))`` (docs/model.md section 7.1).
With ``e = x - r`` and the command unsaturated (and the position term linear, see
:func:`sim.integrator.law.position_correction`), the error is a linear system with polynomial
forcing on every interval where the reference and the feedforward are polynomials:

    e'' + kd e' + kp e = f,    f = a_ff - r'' + kd (v_ff - r').

Its solution is ``e = p + h``: ``p`` the unique polynomial with ``p'' + kd p' + kp p = f`` (solved
from the top coefficient down, since kp > 0), and ``h`` the free response, ``(h, h')(tau) =
exp(A tau) (h, h')(0)`` with ``A = [[0, 1], [-kp, -kd]]``, whose exponential is closed form
(:func:`propagator`). So one interval costs the same whatever its duration, and ``x`` and ``v`` are
carried exactly from interval to interval: a velocity jump of the reference at a waypoint is a
jump of ``e'``, nothing else (``x`` and ``v`` are continuous).

Inside an interval the free response is a damped sum of exponentials: ``|h(tau)| <=
sup|E11| |h0| + sup|E12| |h0'|`` with the propagator's entries' sups taken on a template of
times that is fine where they vary (within ``40 / sqrt(kp)`` of the start) and uniform beyond; for
the default critically damped gains the sups are attained on the template (E11, E22 peak at 0,
E12, E21 at ``1 / sqrt(kp)``, which it holds), and a margin ``SUP_MARGIN`` covers other gains. A
polynomial's norm is bounded by its Bézier control points on the interval. That gives, per
interval and robot, a bound on ``|e|`` (used by the separation and clearance checks) and on the
command ``|u| = |r'' + p'' - kp h - kd h'|``; the exact values at the template times give the
reported tracking error, speed and acceleration.

Saturation (``|u| > a_lim``) or a position error beyond the linear part of the position term can
only happen where those bounds say so; only those robots on only those intervals are stepped
finely (semi-implicit Euler with the full saturated law), after which they continue exactly from
their stepped state. Robots are independent of each other, so every robot flagged anywhere is
stepped in one loop vectorised over (interval, robot) rows, each row on its own interval: a window
is ``WINDOW / sqrt(kp)`` s (or the rest of the interval) in a fixed ``WINDOW_STEPS`` steps, so the
work follows the number of saturated windows, not the plan's duration. After each window a row
is checked exactly on the rest of its interval (or, at the interval's end, on the next one) and
continues exactly from there if unflagged; the next exact pass takes every robot from its own
interval.

The parts: :mod:`sim.integrator.propagation` (the closed form, every interval's pieces),
:mod:`sim.integrator.bounds` (the sound bounds), :mod:`sim.integrator.fallback` (the stepping
where they flag), :mod:`sim.integrator.record` (what a run measured and stepped); this module is
the exact pass over the intervals and :func:`track`, which alternates it with the fallback.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray, IndexArray
from sim.integrator.bounds import SAT_TOL, command_rem, template_sup
from sim.integrator.fallback import fallback
from sim.integrator.propagation import (
    GEOMETRIC,
    ROW_CHUNK,
    UNIFORM,
    Gains,
    Pieces,
    PolyReference,
    build_pieces,
    horner_rows,
    propagator,
    sharp_templates,
    templates,
)
from sim.integrator.record import StepLog, Tracking

#: Rows of the largest bounds sampled first for the reported maxima (see :func:`exact_pass`).
TOP_ROWS = 16


def _sampled(
    pieces: Pieces,
    js: IndexArray,
    robots: IndexArray,
    h0: FloatArray,
    h1: FloatArray,
    kp: float,
    kd: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact |e|, speed and |u| maxima (R,) on the template of rows (interval ``js``, robot
    ``robots``) whose free response starts at ``h0``, ``h1`` (R, 2)."""
    out_e, out_v, out_u = (np.zeros(js.size) for _ in range(3))
    step = max(1, ROW_CHUNK // (GEOMETRIC.size + UNIFORM.size))
    for c0 in range(0, js.size, step):
        sel = slice(c0, c0 + step)
        j, i = js[sel], robots[sel]
        sig = templates(pieces.lengths[j], kp)
        big_e = propagator(sig, kp, kd)  # (R, S, 2, 2)
        a, b = h0[sel][:, None], h1[sel][:, None]
        he = big_e[..., 0, 0, None] * a + big_e[..., 0, 1, None] * b
        hd = big_e[..., 1, 0, None] * a + big_e[..., 1, 1, None] * b
        e = horner_rows(pieces.p[j, i], sig) + he
        speed = horner_rows(pieces.rd[j, i] + pieces.pd[j, i], sig) + hd
        u = horner_rows(pieces.q[j, i], sig) - kp * he - kd * hd
        out_e[sel] = np.linalg.norm(e, axis=2).max(axis=1)
        out_v[sel] = np.linalg.norm(speed, axis=2).max(axis=1)
        out_u[sel] = np.linalg.norm(u, axis=2).max(axis=1)
    return out_e, out_v, out_u


def _free_bound(
    pieces: Pieces,
    js: IndexArray,
    active: NDArray[np.bool_],
    h0: FloatArray,
    h1: FloatArray,
    q_bound: FloatArray,
    limit: float,
    gains: Gains,
) -> FloatArray:
    """Bounds (A, n) on the free response's part of the command on rows (interval ``js[a]``,
    robot) from ``(h, h')`` = ``h0``, ``h1`` (A, n, 2) at their starts: the better of ``sup|E1j''|
    |h0| + ...`` and ``sup|E11| |w0| + sup|E12| |w1|`` (:func:`template_sup`'s ``w``), and
    on the ``active`` rows where that still lets the command (``q_bound`` plus it) exceed
    ``limit``, :func:`template_sup`'s bound."""
    kp, kd = gains.kp, gains.kd
    sup, sup_u = pieces.sup[js], pieces.sup_u[js]
    n0 = np.sqrt((h0 * h0).sum(-1))
    n1 = np.sqrt((h1 * h1).sum(-1))
    free = sup_u[:, 0, None] * n0 + sup_u[:, 1, None] * n1
    if not (active & (q_bound + free > limit)).any():
        return free  # the coarse bound is enough (a smooth plan's rows, typically)
    w0 = kp * h0 + kd * h1
    w1 = kp * h1 - kd * w0
    g0 = np.sqrt((w0 * w0).sum(-1))
    g1 = np.sqrt((w1 * w1).sum(-1))
    free = np.minimum(free, sup[:, 0, 0, None] * g0 + sup[:, 0, 1, None] * g1)
    rows = np.flatnonzero((active & (q_bound + free > limit)).ravel())
    if rows.size:
        n = h0.shape[1]
        flat = free.reshape(-1)
        sharp = sharp_templates(pieces, gains)
        step = max(1, ROW_CHUNK // sharp["quad"].shape[1])
        for c0 in range(0, rows.size, step):
            sel = rows[c0 : c0 + step]
            ra, ri = np.divmod(sel, n)
            j = js[ra]
            a, b = w0[ra, ri], w1[ra, ri]
            rem = command_rem(sharp["rem"][j], a, b)
            _, bound = template_sup(sharp["quad"][j], a, b, rem)
            flat[sel] = np.minimum(flat[sel], bound)
    return free


def exact_pass(
    pieces: Pieces,
    starts: IndexArray,
    idx: IndexArray,
    x: FloatArray,
    v: FloatArray,
    gains: Gains,
    out: Tracking,
    deadline: float | None,
) -> tuple[IndexArray, FloatArray, FloatArray]:
    """Robots ``idx`` exactly, each from the start of its own interval ``starts`` (n,) in state
    ``x``, ``v`` (n, 2), as far as each robot's first flagged interval. Records what it accepts
    in ``out`` and returns each robot's first flagged interval (J if none) and its state at that
    interval's start (at the end of the plan if none)."""
    count = pieces.lengths.size
    j0 = int(starts.min())
    js = np.arange(j0, count)
    n = idx.size
    offset = starts - j0
    dim = x.shape[1]
    free = np.empty((js.size, 2, n, dim))
    init = (np.stack([x, v], axis=1) - pieces.start[starts, :, idx]).transpose(1, 0, 2)
    late = {int(a): np.flatnonzero(offset == a) for a in np.unique(offset)}
    h = np.zeros((2, n, dim))
    prop = pieces.prop
    gap = pieces.gap[j0:][:, :, idx]
    # The affine recursion of the free response from interval to interval: its only loop. A
    # robot joins at its own interval (before that its rows are unused).
    for a in range(js.size):
        joining = late.get(a)
        if joining is not None:
            h[:, joining] = init[:, joining]
        free[a] = h
        j = j0 + a
        if deadline is not None and a % 64 == 63 and time.monotonic() > deadline:
            out.timed_out = True
            return np.full(n, count), x, v
        h = np.einsum("ab,b...->a...", prop[j], h) + gap[a]
    active = np.arange(js.size)[:, None] >= offset[None, :]  # (A, n)
    h0, h1 = free[:, 0], free[:, 1]  # (A, n, 2)
    n0, n1 = np.linalg.norm(h0, axis=2), np.linalg.norm(h1, axis=2)
    sup = pieces.sup[js]
    e_bound = pieces.p_bound[js][:, idx] + sup[:, 0, 0, None] * n0 + sup[:, 0, 1, None] * n1
    limit = gains.a_lim * (1.0 + SAT_TOL)
    q_bound = pieces.q_bound[js][:, idx]
    free_u = _free_bound(pieces, js, active, h0, h1, q_bound, limit, gains)
    u_bound = q_bound + free_u
    # Where the error may leave the position term's linear part: ``e = p + h`` on the
    # template, its curvature ``|e''| <= |p''| + |w|`` bounded with the command's bound.
    rows = np.flatnonzero((active & (e_bound > gains.switch)).ravel())
    chunk = max(1, ROW_CHUNK // (GEOMETRIC.size + UNIFORM.size))
    for c0 in range(0, rows.size, chunk):
        sharp = sharp_templates(pieces, gains)
        ra, ri = np.divmod(rows[c0 : c0 + chunk], n)
        jr = js[ra]
        rem = sharp["chord"][jr] * (free_u[ra, ri] + sharp["pdd"][jr, idx[ri]])[:, None]
        poly = horner_rows(pieces.p[jr, idx[ri]], sharp["sig"][jr])
        _, tight = template_sup(sharp["quad"][jr], h0[ra, ri], h1[ra, ri], rem, poly)
        e_bound[ra, ri] = np.minimum(e_bound[ra, ri], tight)
    v_bound = pieces.v_bound[js][:, idx] + sup[:, 1, 0, None] * n0 + sup[:, 1, 1, None] * n1
    sampled_e = np.zeros((js.size, n))
    sampled_u = np.zeros((js.size, n))
    sampled_v = np.zeros((js.size, n))
    quiet = np.zeros((js.size, n), dtype=bool)
    if pieces.quiet is not None:
        # No forcing: e = h, the free response, exactly. Its bound is the error reported, and
        # the reference's own sampled speed and acceleration plus the free response's bounds
        # stand for the tracked ones (equal up to that bound), without any template.
        assert pieces.ref_speed is not None and pieces.ref_accel is not None
        quiet = pieces.quiet[js][:, idx]
        free_v = v_bound - pieces.v_bound[js][:, idx]
        sampled_e[quiet] = e_bound[quiet]
        sampled_v[quiet] = pieces.ref_speed[js][:, idx][quiet] + free_v[quiet]
        sampled_u[quiet] = pieces.ref_accel[js][:, idx][quiet] + free_u[quiet]
    # Rows flagged whatever their samples say, and each robot's first: rows from there on are
    # not accepted in this pass, so nothing there needs sampling.
    sure = active & (
        ((u_bound > limit) & (free_u > SAT_TOL * gains.a_lim)) | (e_bound > gains.switch)
    )
    first = np.where(sure.any(axis=0), np.argmax(sure, axis=0), js.size)  # (n,)
    before = active & (np.arange(js.size)[:, None] < first[None, :]) & ~quiet
    # The command's samples decide a flag only where its bound is above the limit.
    decide = np.flatnonzero((before & (u_bound > limit)).ravel())
    sampled = np.zeros((js.size, n), dtype=bool)

    def sample(rows: IndexArray) -> None:
        if rows.size:
            ra, ri = np.divmod(rows, n)
            se, sv, su = _sampled(
                pieces, js[ra], idx[ri], h0[ra, ri], h1[ra, ri], gains.kp, gains.kd
            )
            sampled_e[ra, ri], sampled_v[ra, ri], sampled_u[ra, ri] = se, sv, su
            sampled[ra, ri] = True

    sample(decide)
    flagged = sure | (active & (sampled_u > limit))
    first = np.where(flagged.any(axis=0), np.argmax(flagged, axis=0), js.size)  # (n,)
    valid = active & (np.arange(js.size)[:, None] < first[None, :])
    if not quiet.all() and valid.any():
        # The reported maxima are exact values on the templates of the accepted rows: only a
        # row whose bound is above the largest value known can raise one. The rows of the
        # largest bounds first, then the rest above what they gave.
        at_start = (
            np.stack([h0, h1], axis=1)
            + pieces.start[js][:, :, idx]
            - np.stack([pieces.r[js][:, idx][..., 0], np.zeros_like(h0)], axis=1)
        )
        open_ = valid & ~quiet
        e0 = np.where(valid, np.linalg.norm(at_start[:, 0], axis=2), 0.0)
        v0 = np.where(valid, np.linalg.norm(at_start[:, 1], axis=2), 0.0)
        bounds = [e_bound, v_bound, u_bound]
        known = [
            max(out.tracking_error, float(e0.max())),
            max(out.max_speed, float(v0.max())),
            out.max_accel,
        ]
        cand = [
            np.flatnonzero((open_ & (b > k)).ravel()) for b, k in zip(bounds, known, strict=True)
        ]
        top = [c[np.argsort(b.ravel()[c])[-TOP_ROWS:]] for b, c in zip(bounds, cand, strict=True)]
        first_rows = np.unique(np.concatenate(top))
        sample(first_rows[~sampled.ravel()[first_rows]])
        have = valid & (sampled | quiet)
        for q, (b, kn) in enumerate(zip(bounds, known, strict=True)):
            values = (sampled_e, sampled_v, sampled_u)[q]
            best = max(kn, float(np.where(have, values, 0.0).max()))
            rest = cand[q][b.ravel()[cand[q]] > best]
            sample(rest[~sampled.ravel()[rest]])
    if valid.any():
        va, vi = np.nonzero(valid)
        seg = pieces.segment[js[va]]
        bound = np.maximum(e_bound[va, vi], sampled_e[va, vi])
        np.maximum.at(out.error_bound, (seg, idx[vi]), bound)
        out.tracking_error = max(out.tracking_error, float(sampled_e[va, vi].max()))
        out.max_speed = max(out.max_speed, float(sampled_v[va, vi].max()))
        out.max_accel = max(out.max_accel, float(sampled_u[va, vi].max()))
        out.free[js[va], :, idx[vi]] = free[va, :, vi]
        out.exact[js[va], idx[vi]] = True
    # State at each robot's first flagged interval, or after the last one.
    stop = js[0] + first
    x_out, v_out = np.empty_like(x), np.empty_like(v)
    inside = first < js.size
    if inside.any():
        k = np.flatnonzero(inside)
        s = pieces.start[stop[k], :, idx[k]] + free[first[k], :, k]
        x_out[k], v_out[k] = s[:, 0], s[:, 1]
    done = ~inside
    if done.any():
        k = np.flatnonzero(done)
        s = pieces.end[count - 1][:, idx[k]] + np.einsum(
            "ab,bn...->an...", prop[count - 1], free[-1][:, k]
        )
        x_out[k], v_out[k] = s[0], s[1]
    return stop, x_out, v_out


def track(
    ref: PolyReference,
    x0: FloatArray,
    v0: FloatArray,
    *,
    kp: float,
    kd: float,
    a_lim: float,
    deadline: float | None = None,
    ref_maxima: tuple[FloatArray, FloatArray] | None = None,
) -> Tracking:
    """Track ``ref`` from state ``x0``, ``v0`` (N, D) at the start of its first interval.

    ``ref_maxima``: the reference's own largest sampled speed and acceleration (J, N) on every
    interval, if the caller has them. On a row with no forcing (``f`` and so ``p`` identically
    0: a curve tracked with its own derivatives as feedforward) the error is the free response
    alone and is bounded without sampling; the tracked speed and command are reported as those
    maxima plus the free response's bounds, and saturation is judged on them.

    Every interval's particular solution, propagator and bounds are computed for all robots at
    once (:func:`build_pieces`); a pass (:func:`exact_pass`) then runs the affine recursion of
    the free response over the intervals for every robot not yet at the end, each from its own
    interval, and accepts each robot up to its first flagged interval. Every flagged robot is
    then stepped (:func:`fallback`, all of them in one loop) until it is exact again, and the
    next pass takes each from where it was released."""
    gains = Gains(kp, kd, a_lim)
    n = x0.shape[0]
    count = int(ref.durations.shape[0])
    out = Tracking(error_bound=np.zeros((ref.segments, n)))
    out.free = np.zeros((count, 2, n, x0.shape[1]))
    out.exact = np.zeros((count, n), dtype=bool)
    x = np.array(x0, dtype=float)
    v = np.array(v0, dtype=float)
    pieces = build_pieces(ref, gains, ref_maxima)
    out.pieces = pieces
    start = np.zeros(n, dtype=np.intp)  # each robot's next interval to run exactly
    log = StepLog()
    while True:
        idx = np.flatnonzero(start < count)
        if idx.size == 0:
            break
        if deadline is not None and time.monotonic() > deadline:
            out.timed_out = True
            break
        stop, xs, vs = exact_pass(pieces, start[idx], idx, x[idx], v[idx], gains, out, deadline)
        if out.timed_out:
            break
        x[idx], v[idx], start[idx] = xs, vs, stop
        hit = stop < count
        if hit.any():
            fallback(pieces, idx[hit], x, v, start, gains, out, deadline, log)
        if out.timed_out or out.exhausted:
            break
    left = start[start < count]
    out.intervals = int(left.min()) if (out.timed_out and left.size) else count
    out.simulated = float(pieces.lengths[: out.intervals].sum())
    out.x, out.v = x, v
    out.stepped = log.records(pieces, gains)
    return out


__all__ = ["track"]
