"""The fallback of the exact tracking (docs/model.md section 7.1): where the bounds say the
command may saturate, or the error leave the position term's linear part, only those robots on
only those intervals are stepped finely (semi-implicit Euler with the full saturated law), after
which they continue exactly from their stepped state.

Robots are independent of each other, so every robot flagged anywhere is stepped in one loop
vectorised over (interval, robot) rows, each row on its own interval: a window is ``WINDOW /
sqrt(kp)`` s (or the rest of the interval) in a fixed ``WINDOW_STEPS`` steps, so the work follows
the number of saturated windows, not the plan's duration. After each window a row is checked
exactly on the rest of its interval (or, at the interval's end, on the next one) and continues
exactly from there if unflagged.
"""

from __future__ import annotations

import math
import time
from math import comb

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray, IndexArray
from sim.integrator.bounds import (
    SAT_TOL,
    SUP_MARGIN,
    command_rem,
    command_template,
    norm_bounds,
    template_sup,
)
from sim.integrator.law import position_correction
from sim.integrator.propagation import Gains, Pieces, derivative, horner_rows, propagator, templates
from sim.integrator.record import StepLog, Tracking

#: Fallback stepping: window length (in ``1 / sqrt(kp)``), the largest step (same unit), the
#: steps per window (fixed: a window shorter than ``WINDOW``, the rest of an interval, has
#: shorter steps), and the most robot-steps one run may spend on it.
WINDOW = 2.0


FALLBACK_STEP = 0.1


WINDOW_STEPS = math.ceil(WINDOW / FALLBACK_STEP)


MAX_FALLBACK_ROBOT_STEPS = 5_000_000


def fallback(
    pieces: Pieces,
    robots: IndexArray,
    x: FloatArray,
    v: FloatArray,
    start: IndexArray,
    gains: Gains,
    out: Tracking,
    deadline: float | None,
    log: StepLog,
) -> None:
    """Step ``robots``, each from the start of its interval ``start[robot]`` in state ``x``,
    ``v`` (rows of the (N, 2) arrays), all in one loop, window by window, until each is exact
    again: after a window the rest of its interval is checked exactly from the stepped state
    (the next interval, from its start, if the window ended it). A robot leaves as soon as a
    check passes; ``x``, ``v``, ``start`` then hold its state at the start of its next interval
    (the end of the plan, ``start`` = J, after the last)."""
    count = pieces.lengths.size
    window = WINDOW / gains.omega
    js = start[robots].copy()
    tau0 = np.zeros(robots.size)
    k = np.zeros(robots.size, dtype=np.intp)
    xs, vs = x[robots], v[robots]
    while robots.size:
        if out.fallback_robot_steps > MAX_FALLBACK_ROBOT_STEPS:
            out.exhausted = True
            log.cut.append((js, robots))
            break
        if deadline is not None and time.monotonic() > deadline:
            out.timed_out = True
            log.cut.append((js, robots))
            break
        length = pieces.lengths[js]
        span = np.minimum(window, length - tau0)
        xs, vs, taus, path = _step_rows(pieces, js, robots, tau0, span, xs, vs, gains, out)
        log.windows.append((js, robots, k, taus, path))
        tau0 = tau0 + span
        k = k + 1
        ended = tau0 >= length * (1.0 - 1e-12)
        # A row that ended its interval is checked on the next one, from its start.
        last = ended & (js + 1 >= count)
        if last.any():
            x[robots[last]], v[robots[last]], start[robots[last]] = xs[last], vs[last], count
        keep = ~last
        robots, js, k, ended = robots[keep], js[keep], k[keep], ended[keep]
        tau0, xs, vs = tau0[keep], xs[keep], vs[keep]
        if robots.size == 0:
            break
        js = np.where(ended, js + 1, js)
        tau0 = np.where(ended, 0.0, tau0)
        k = np.where(ended, 0, k)
        flagged, x_end, v_end, h = _check_rows(
            pieces, js, robots, tau0, xs, vs, gains, out, accept=~ended
        )
        ok = ~flagged
        inside = ok & ~ended  # resumed inside its interval: exact to its end
        if inside.any():
            log.resumed.append((js[inside], robots[inside], tau0[inside], h[inside]))
            r = robots[inside]
            x[r], v[r], start[r] = x_end[inside], v_end[inside], js[inside] + 1
        at_start = ok & ended  # the next interval is exact from its start: the pass takes it
        if at_start.any():
            r = robots[at_start]
            x[r], v[r], start[r] = xs[at_start], vs[at_start], js[at_start]
        robots, js, k = robots[flagged], js[flagged], k[flagged]
        tau0, xs, vs = tau0[flagged], xs[flagged], vs[flagged]


def _shift_rows(c: FloatArray, tau0: FloatArray) -> FloatArray:
    """Coefficients (R, 2, m+1) of ``q(sigma) = c(tau0 + sigma)`` (Taylor shift), one ``tau0``
    (R,) per row."""
    m = c.shape[-1]
    if not tau0.any():
        return c
    mat = np.zeros((tau0.size, m, m))  # mat[r, i, k]: coefficient i's share in power k
    for i in range(m):
        for kk in range(i + 1):
            mat[:, i, kk] = comb(i, kk) * tau0 ** (i - kk)
    return np.einsum("rci,rik->rck", c, mat)


def _check_rows(
    pieces: Pieces,
    js: IndexArray,
    robots: IndexArray,
    tau0: FloatArray,
    x: FloatArray,
    v: FloatArray,
    gains: Gains,
    out: Tracking,
    accept: NDArray[np.bool_],
) -> tuple[NDArray[np.bool_], FloatArray, FloatArray, FloatArray]:
    """Rows (interval ``js``, robot ``robots``) exactly from local time ``tau0`` (R,) to their
    interval's end, starting at ``x``, ``v`` (R, 2): which are flagged (the command may
    saturate or the error leave the position term's linear part: the bounds of the module
    docstring on the rest of the interval), their end states, and their free responses ``(h,
    h')`` (R, 2, 2) at ``tau0``. Records in ``out`` the rows ``accept`` says and it does not
    flag."""
    kp, kd = gains.kp, gains.kd
    length = np.maximum(pieces.lengths[js] - tau0, 0.0)
    sig = np.sort(templates(length, kp), axis=1)  # (R, S)
    big_e = propagator(sig, kp, kd)  # (R, S, 2, 2)

    def sub(c: FloatArray) -> FloatArray:
        return _shift_rows(c[js, robots], tau0)

    r, rd, p, pd, q = sub(pieces.r), sub(pieces.rd), sub(pieces.p), sub(pieces.pd), sub(pieces.q)
    h0 = x - r[..., 0] - p[..., 0]
    h1 = v - rd[..., 0] - pd[..., 0]
    a, b = h0[:, None], h1[:, None]
    he = big_e[..., 0, 0, None] * a + big_e[..., 0, 1, None] * b  # (R, S, 2)
    hd = big_e[..., 1, 0, None] * a + big_e[..., 1, 1, None] * b
    e = horner_rows(p, sig) + he
    ed = horner_rows(pd, sig) + hd
    u = horner_rows(q, sig) - kp * he - kd * hd
    n0, n1 = np.linalg.norm(h0, axis=1), np.linalg.norm(h1, axis=1)
    sup = SUP_MARGIN * np.abs(big_e).max(axis=1)  # (R, 2, 2)
    cmd = kp * big_e[..., 0, :] + kd * big_e[..., 1, :]  # (R, S, 2): rows of -h'' per (h0, h1)
    e_bound = norm_bounds(p, length) + sup[:, 0, 0] * n0 + sup[:, 0, 1] * n1
    w0 = kp * h0 + kd * h1
    w1 = kp * h1 - kd * w0
    quad, chord, rem = command_template(sig, big_e, cmd)
    _, free_u = template_sup(quad, w0, w1, command_rem(rem, w0, w1))
    u_bound = norm_bounds(q, length) + free_u
    # The error ``p + h`` on the same template, ``|e''| <= |p''| + |w|``.
    rem_e = chord * (free_u + norm_bounds(derivative(pd), length))[:, None]
    _, tight = template_sup(quad, h0, h1, rem_e, horner_rows(p, sig))
    e_bound = np.minimum(e_bound, tight)
    # The polynomial part of the command (the curve's own acceleration once the free response
    # is gone) is judged on the template; the free response by its bound.
    limit = gains.a_lim * (1.0 + SAT_TOL)
    un = np.linalg.norm(u, axis=2)  # (R, S)
    flagged = (
        (un.max(axis=1) > limit)
        | ((u_bound > limit) & (free_u > SAT_TOL * gains.a_lim))
        | (e_bound > gains.switch)
    )
    ok = np.flatnonzero(~flagged & accept)
    if ok.size:
        en = np.linalg.norm(e[ok], axis=2)
        seg = pieces.segment[js[ok]]
        np.maximum.at(out.error_bound, (seg, robots[ok]), np.maximum(e_bound[ok], en.max(axis=1)))
        out.tracking_error = max(out.tracking_error, float(en.max()))
        speed = np.linalg.norm(horner_rows(rd[ok], sig[ok]) + ed[ok], axis=2)
        out.max_speed = max(out.max_speed, float(speed.max()))
        out.max_accel = max(out.max_accel, float(un[ok].max()))
    x_end = horner_rows(r, sig[:, -1:])[:, 0] + e[:, -1]
    v_end = horner_rows(rd, sig[:, -1:])[:, 0] + ed[:, -1]
    return flagged, x_end, v_end, np.stack([h0, h1], axis=1)


def _step_rows(
    pieces: Pieces,
    js: IndexArray,
    robots: IndexArray,
    tau0: FloatArray,
    span: FloatArray,
    x: FloatArray,
    v: FloatArray,
    gains: Gains,
    out: Tracking,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Semi-implicit Euler with the saturated law for rows (interval ``js``, robot ``robots``)
    from local times ``tau0`` over ``span`` (R,) s, ``WINDOW_STEPS`` steps each: the end states,
    and the step times (R, S+1) (local) with the positions (R, S+1, 2)."""
    kp, kd, a_lim = gains.kp, gains.kd, gains.a_lim
    steps = WINDOW_STEPS
    h = span / steps
    taus = tau0[:, None] + h[:, None] * np.arange(steps + 1)
    # The reference at every step time at once; the loop is only the saturated law.
    ref = horner_rows(pieces.r[js, robots], taus)  # (R, S+1, 2)
    ref_v = horner_rows(pieces.rd[js, robots], taus)
    vff = horner_rows(pieces.vff[js, robots], taus)
    aff = horner_rows(pieces.aff[js, robots], taus)
    hh = h[:, None]
    sat = np.zeros(robots.size)
    path = np.empty((robots.size, steps + 1, x.shape[1]))
    vel = np.empty_like(path)
    acc = np.empty((robots.size, steps))
    path[:, 0], vel[:, 0] = x, v
    switch = gains.switch
    for s in range(steps):
        err = ref[:, s] - x
        # The position term: position_correction, its linear part inline (the common case).
        size = np.sqrt((err * err).sum(axis=1))
        if (size > switch).any():
            corr = position_correction(err, kp, kd, a_lim)
        else:
            corr = kp * err
        a = aff[:, s] + corr + kd * (vff[:, s] - v)
        norm = np.sqrt((a * a).sum(axis=1))
        over = norm > a_lim
        if over.any():
            sat += over
            a[over] *= (a_lim / norm[over])[:, None]
            norm = np.minimum(norm, a_lim)
        acc[:, s] = norm
        v = v + hh * a
        x = x + hh * v
        path[:, s + 1], vel[:, s + 1] = x, v
    err = np.linalg.norm(path[:, 1:] - ref[:, 1:], axis=2).max(axis=1)
    err_rate = np.linalg.norm(vel[:, 1:] - ref_v[:, 1:], axis=2).max(axis=1)
    # Between steps the error moves by at most about h |e'|: the bound, not the report.
    np.maximum.at(out.error_bound, (pieces.segment[js], robots), err + h * err_rate)
    out.tracking_error = max(out.tracking_error, float(err.max()))
    out.max_speed = max(out.max_speed, float(np.linalg.norm(vel[:, 1:], axis=2).max()))
    out.max_accel = max(out.max_accel, float(acc.max()))
    out.saturated_time += float((sat * h).sum())
    out.fallback_steps += steps
    out.fallback_robot_steps += steps * robots.size
    return x, v, taus, path


__all__ = ["FALLBACK_STEP", "MAX_FALLBACK_ROBOT_STEPS", "WINDOW", "WINDOW_STEPS", "fallback"]
