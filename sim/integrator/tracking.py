"""Exact tracking of a piecewise-polynomial reference by PD-controlled double integrators.

Each robot obeys ``x'' = sat(a_ff + kp (r - x) + kd (v_ff - v))`` (docs/model.md section 7.1).
With ``e = x - r`` and the command unsaturated (and the position term linear, see
:func:`sim.integrator.stepping.position_correction`), the error is a linear system with polynomial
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
finely (semi-implicit Euler with the full saturated law, ``WINDOW`` s at a time, at most
``FALLBACK_STEP`` s per step), after which they continue exactly from their stepped state.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from math import comb

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray, IndexArray
from planner.smooth.bezier import monomial_to_bernstein
from sim.integrator.report import REF_TOL
from sim.integrator.stepping import position_correction

#: Template times per interval: fine geometric times ``GEOMETRIC / sqrt(kp)`` (clipped to the
#: interval) plus ``UNIFORM`` uniform fractions of the interval.
GEOMETRIC = np.concatenate([[0.0], np.geomspace(0.02, 40.0, 40), [1.0, 2.0]])
UNIFORM = np.linspace(0.0, 1.0, 17)
#: Margin on the propagator's sampled sups (exact on the template for critical damping).
SUP_MARGIN = 1.05
#: A command within this fraction above ``a_lim`` counts as unsaturated (round-off of a plan
#: that demands exactly the limit: the clip it ignores is below ``REF_TOL * a_lim``).
SAT_TOL = REF_TOL
#: Fallback stepping: window length (in ``1 / sqrt(kp)``), largest step (same unit), fewest
#: steps per window, and the most robot-steps one run may spend on it.
WINDOW = 2.0
FALLBACK_STEP = 0.1
MIN_WINDOW_STEPS = 20
MAX_FALLBACK_ROBOT_STEPS = 5_000_000
#: Template rows (interval-robot pairs times template times) evaluated at once.
ROW_CHUNK = 1_000_000


@dataclass(frozen=True)
class PolyReference:
    """Reference and feedforward of N robots on J consecutive intervals.

    ``durations`` (J,) s; ``position``, ``velocity`` (the velocity feedforward) and ``accel``
    (the acceleration feedforward) (J, N, 2, m+1), ascending monomials in each interval's local
    time; ``segment`` (J,) the reference segment each interval belongs to (the unit of the
    separation and clearance checks), non-decreasing, in ``0..segments-1``."""

    durations: FloatArray
    position: FloatArray
    velocity: FloatArray
    accel: FloatArray
    segment: IndexArray
    segments: int


@dataclass
class Tracking:
    """What :func:`track` measured. ``error_bound`` (segments, N) m bounds ``|x - r|`` on every
    segment; the other maxima are exact values at the template times and fallback steps."""

    error_bound: FloatArray
    tracking_error: float = 0.0
    max_speed: float = 0.0
    max_accel: float = 0.0
    saturated_time: float = 0.0
    x: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    v: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    intervals: int = 0
    fallback_steps: int = 0
    fallback_robot_steps: int = 0
    simulated: float = 0.0
    timed_out: bool = False
    exhausted: bool = False
    #: The free response ``(h, h')`` (J, 2, N, 2) at the start of every interval where
    #: ``exact`` (J, N) says the robot was solved exactly from that start (see
    #: :func:`pair_error_bound`), and the intervals' polynomials.
    free: FloatArray = field(default_factory=lambda: np.zeros((0, 2, 0, 2)))
    exact: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    pieces: _Pieces | None = None
    #: Per interval stepped by :func:`_within`, one record per call: see :class:`Stepped`.
    stepped: dict[int, list[Stepped]] = field(default_factory=dict)


@dataclass(frozen=True)
class Stepped:
    """Robots ``idx`` (g,) that interval ``j``'s exact pass flagged, as :func:`_within` moved
    them: positions ``path`` (S+1, g, 2) at local times ``taus`` (S+1,) from the interval's
    start to ``until`` (stepped, or exact after a robot left the fallback), and from ``until``
    on (if before the interval's end) every one exact, its free response starting at ``free``
    (2, g, 2) = (h, h') there. ``since`` (g,): when each robot left the fallback (``until`` for
    those stepped throughout): stepped before, exact after."""

    idx: IndexArray
    taus: FloatArray
    path: FloatArray
    until: float
    free: FloatArray
    since: FloatArray


def derivative(c: FloatArray) -> FloatArray:
    """Coefficients (..., m+1) of d/dtau, padded to the same length."""
    k = np.arange(1, c.shape[-1])
    return np.concatenate([c[..., 1:] * k, np.zeros_like(c[..., :1])], axis=-1)


def horner(c: FloatArray, tau: FloatArray) -> FloatArray:
    """Values (S, ...) of coefficients (..., m+1) at times ``tau`` (S,)."""
    tau = np.asarray(tau, dtype=float)
    out = np.zeros(tau.shape + c.shape[:-1])
    t = tau.reshape(tau.shape + (1,) * (c.ndim - 1))
    for k in range(c.shape[-1] - 1, -1, -1):
        out = out * t + c[..., k]
    return out


def shift(c: FloatArray, tau0: float) -> FloatArray:
    """Coefficients of ``q(sigma) = c(tau0 + sigma)`` (Taylor shift), same shape."""
    if tau0 == 0.0:
        return c
    m = c.shape[-1]
    out = np.zeros_like(c)
    for k in range(m):
        for i in range(k, m):
            out[..., k] += c[..., i] * comb(i, k) * tau0 ** (i - k)
    return out


def norm_bound(c: FloatArray, length: float) -> FloatArray:
    """Upper bound (...,) on ``|q(sigma)|`` over sigma in [0, length] for planar polynomials
    ``c`` (..., 2, m+1): the largest Bézier control point (the curve lies in their hull)."""
    m = c.shape[-1] - 1
    a = c * length ** np.arange(m + 1)
    b = np.einsum("jk,...k->...j", monomial_to_bernstein(m), a)  # (..., 2, m+1)
    return np.sqrt((b**2).sum(axis=-2)).max(axis=-1)


def particular(f: FloatArray, kp: float, kd: float) -> FloatArray:
    """The polynomial ``p`` (..., m+1) with ``p'' + kd p' + kp p = f`` (coefficients (..., m+1))."""
    m = f.shape[-1]
    p = np.zeros_like(f)
    for k in range(m - 1, -1, -1):
        acc = f[..., k].copy()
        if k + 1 < m:
            acc -= kd * (k + 1) * p[..., k + 1]
        if k + 2 < m:
            acc -= (k + 2) * (k + 1) * p[..., k + 2]
        p[..., k] = acc / kp
    return p


def propagator(tau: FloatArray, kp: float, kd: float) -> FloatArray:
    """``exp(A tau)`` (S, 2, 2) for ``A = [[0, 1], [-kp, -kd]]`` at times ``tau`` (S,) >= 0.

    ``exp(A tau) = e^(alpha tau) (C I + S (A - alpha I))`` with ``alpha = -kd / 2`` and
    ``beta^2 = kd^2 / 4 - kp``: C, S are cosh, sinh / beta (overdamped), cos, sin / |beta|
    (underdamped), 1, tau (critical); written with decaying exponentials only, so that long
    intervals underflow to 0 rather than overflow."""
    tau = np.asarray(tau, dtype=float)
    alpha = -0.5 * kd
    b2 = 0.25 * kd * kd - kp
    if b2 > 0.0:
        beta = math.sqrt(b2)
        fast, slow = np.exp((alpha - beta) * tau), np.exp((alpha + beta) * tau)
        ec = 0.5 * (slow + fast)
        es = 0.5 * (slow - fast) / beta
    elif b2 < 0.0:
        gamma = math.sqrt(-b2)
        decay = np.exp(alpha * tau)
        ec = decay * np.cos(gamma * tau)
        es = decay * np.sin(gamma * tau) / gamma
    else:
        decay = np.exp(alpha * tau)
        ec = decay
        es = decay * tau
    out = np.empty(tau.shape + (2, 2))
    out[..., 0, 0] = ec - alpha * es
    out[..., 0, 1] = es
    out[..., 1, 0] = -kp * es
    out[..., 1, 1] = ec + alpha * es
    return out


def template(length: float, kp: float) -> FloatArray:
    """Sorted template offsets (S,) in [0, length], ``length`` included."""
    fine = np.minimum(GEOMETRIC / math.sqrt(kp), length)
    return np.unique(np.concatenate([fine, UNIFORM * length]))


@dataclass(frozen=True)
class _Interval:
    """One interval's polynomials for a subset of robots, local time from its start."""

    r: FloatArray  # (n, 2, m+1)
    rd: FloatArray
    rdd: FloatArray
    vff: FloatArray
    aff: FloatArray
    p: FloatArray
    pd: FloatArray
    q: FloatArray  # r'' + p'': the command once the free response has died out


class _Gains:
    def __init__(self, kp: float, kd: float, a_lim: float) -> None:
        self.kp, self.kd, self.a_lim = kp, kd, a_lim
        self.omega = math.sqrt(kp)
        gain = kp / kd if kd > 0 else math.inf
        # Beyond this error the position term leaves its linear part (position_correction).
        self.switch = a_lim / gain**2 if kd > 0 and a_lim > 0 else math.inf


def _interval(ref: PolyReference, j: int, gains: _Gains) -> _Interval:
    r = ref.position[j]
    rd = derivative(r)
    rdd = derivative(rd)
    f = ref.accel[j] - rdd + gains.kd * (ref.velocity[j] - rd)
    p = particular(f, gains.kp, gains.kd)
    pd = derivative(p)
    return _Interval(r, rd, rdd, ref.velocity[j], ref.accel[j], p, pd, rdd + derivative(pd))


def _exact(
    piece: _Interval,
    idx: IndexArray,
    tau0: float,
    length: float,
    x: FloatArray,
    v: FloatArray,
    gains: _Gains,
    out: Tracking,
    seg: int,
) -> tuple[FloatArray, FloatArray, IndexArray]:
    """Exact motion of robots ``idx`` from local time ``tau0`` for ``length`` s, starting at
    ``x``, ``v`` (n, 2). Updates ``out`` for the robots it accepts and returns their end state
    and the robots (positions in ``idx``) it flags for stepping (whose end state is garbage)."""
    kp, kd = gains.kp, gains.kd
    sig = template(length, kp)
    big_e = propagator(sig, kp, kd)  # (S, 2, 2)
    sub = lambda c: shift(c[idx], tau0)  # noqa: E731
    r, rd, p, pd, q = sub(piece.r), sub(piece.rd), sub(piece.p), sub(piece.pd), sub(piece.q)
    h0 = x - horner(r, np.zeros(1))[0] - horner(p, np.zeros(1))[0]
    h1 = v - horner(rd, np.zeros(1))[0] - horner(pd, np.zeros(1))[0]
    # Free response (S, n, 2) and the values at the template times.
    he = big_e[:, 0, 0, None, None] * h0 + big_e[:, 0, 1, None, None] * h1
    hd = big_e[:, 1, 0, None, None] * h0 + big_e[:, 1, 1, None, None] * h1
    e = horner(p, sig) + he
    ed = horner(pd, sig) + hd
    u = horner(q, sig) - kp * he - kd * hd
    # Sound bounds over the whole interval.
    n0, n1 = np.linalg.norm(h0, axis=1), np.linalg.norm(h1, axis=1)
    sup = SUP_MARGIN * np.abs(big_e).max(axis=0)  # (2, 2)
    cmd = kp * big_e[:, 0, :] + kd * big_e[:, 1, :]  # (S, 2): rows of -h'' per (h0, h1)
    sup_u = SUP_MARGIN * np.abs(cmd).max(axis=0)
    e_bound = norm_bound(p, length) + sup[0, 0] * n0 + sup[0, 1] * n1
    u_bound = norm_bound(q, length) + sup_u[0] * n0 + sup_u[1] * n1
    # The polynomial part of the command (the curve's own acceleration once the free response
    # is gone) is judged on the template; the free response by its bound.
    limit = gains.a_lim * (1.0 + SAT_TOL)
    free = sup_u[0] * n0 + sup_u[1] * n1
    sampled = np.linalg.norm(u, axis=2).max(axis=0)
    flagged = (
        (sampled > limit)
        | ((u_bound > limit) & (free > SAT_TOL * gains.a_lim))
        | (e_bound > gains.switch)
    )
    ok = ~flagged
    if ok.any():
        en = np.linalg.norm(e[:, ok], axis=2)
        out.error_bound[seg, idx[ok]] = np.maximum(
            out.error_bound[seg, idx[ok]], np.maximum(e_bound[ok], en.max(axis=0))
        )
        out.tracking_error = max(out.tracking_error, float(en.max()))
        speed = np.linalg.norm(horner(rd[ok], sig) + ed[:, ok], axis=2)
        out.max_speed = max(out.max_speed, float(speed.max()))
        out.max_accel = max(out.max_accel, float(np.linalg.norm(u[:, ok], axis=2).max()))
    x_end = horner(r, sig[-1:])[0] + e[-1]
    v_end = horner(rd, sig[-1:])[0] + ed[-1]
    return x_end, v_end, np.flatnonzero(flagged)


def _step(
    piece: _Interval,
    idx: IndexArray,
    tau0: float,
    length: float,
    x: FloatArray,
    v: FloatArray,
    gains: _Gains,
    out: Tracking,
    seg: int,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Semi-implicit Euler with the saturated law for robots ``idx`` over ``length`` s: the end
    state, and the step times (S+1,) (local, from ``tau0``) with the positions (S+1, n, 2)."""
    kp, kd, a_lim = gains.kp, gains.kd, gains.a_lim
    count = max(MIN_WINDOW_STEPS, math.ceil(length * gains.omega / FALLBACK_STEP))
    h = length / count
    taus = tau0 + h * np.arange(count + 1)
    # The reference at every step time at once; the loop is only the saturated law.
    ref = horner(piece.r[idx], taus)
    ref_v = horner(piece.rd[idx], taus)
    vff = horner(piece.vff[idx], taus)
    aff = horner(piece.aff[idx], taus)
    err = np.zeros(len(idx))
    err_rate = np.zeros(len(idx))
    sat = 0
    x, v = x.copy(), v.copy()
    path = np.empty((count + 1,) + x.shape)
    path[0] = x
    for s in range(count):
        a = aff[s] + position_correction(ref[s] - x, kp, kd, a_lim) + kd * (vff[s] - v)
        norm = np.sqrt((a * a).sum(axis=1))
        over = norm > a_lim
        if over.any():
            sat += int(over.sum())
            a[over] *= (a_lim / norm[over])[:, None]
            norm = np.minimum(norm, a_lim)
        out.max_accel = max(out.max_accel, float(norm.max()))
        v = v + h * a
        x = x + h * v
        path[s + 1] = x
        err = np.maximum(err, np.sqrt(((x - ref[s + 1]) ** 2).sum(axis=1)))
        err_rate = np.maximum(err_rate, np.sqrt(((v - ref_v[s + 1]) ** 2).sum(axis=1)))
        out.max_speed = max(out.max_speed, float(np.sqrt((v * v).sum(axis=1)).max()))
    # Between steps the error moves by at most about h |e'|: the bound, not the report.
    out.error_bound[seg, idx] = np.maximum(out.error_bound[seg, idx], err + h * err_rate)
    out.tracking_error = max(out.tracking_error, float(err.max()))
    out.saturated_time += sat * h
    out.fallback_steps += count
    out.fallback_robot_steps += count * len(idx)
    return x, v, taus, path


@dataclass(frozen=True)
class _Pieces:
    """Every interval's polynomials and propagator for all robots, computed at once."""

    lengths: FloatArray  # (J,)
    segment: IndexArray  # (J,)
    r: FloatArray  # (J, N, 2, m+1)
    rd: FloatArray
    p: FloatArray
    pd: FloatArray
    q: FloatArray
    start: FloatArray  # (J, 2, N, 2): r + p and r' + p' at each interval's start
    gap: FloatArray  # (J, 2, N, 2): end value of interval j minus start value of j + 1
    end: FloatArray  # (J, 2, N, 2): r + p and r' + p' at each interval's end
    prop: FloatArray  # (J, 2, 2): exp(A L_j)
    sup: FloatArray  # (J, 2, 2): sup |exp(A tau)| over [0, L_j]
    sup_u: FloatArray  # (J, 2): sup of the command's free-response rows over [0, L_j]
    p_bound: FloatArray  # (J, N): sup |p| over the interval
    q_bound: FloatArray  # (J, N): sup |r'' + p''| over the interval
    v_bound: FloatArray  # (J, N): sup |r' + p'| over the interval
    #: (J, N): rows with no forcing (``p`` identically 0) whose reference's own sampled speed
    #: and acceleration maxima ``ref_speed``, ``ref_accel`` (J, N) were given (see :func:`track`).
    quiet: NDArray[np.bool_] | None = None
    ref_speed: FloatArray | None = None
    ref_accel: FloatArray | None = None


def _at(c: FloatArray, tau: FloatArray) -> FloatArray:
    """Values (J, ...) of coefficients (J, ..., m+1) at one time per interval ``tau`` (J,)."""
    t = tau.reshape(tau.shape + (1,) * (c.ndim - 2))
    out = np.zeros(c.shape[:-1])
    for k in range(c.shape[-1] - 1, -1, -1):
        out = out * t + c[..., k]
    return out


def _norm_bounds(c: FloatArray, lengths: FloatArray) -> FloatArray:
    """:func:`norm_bound` of coefficients (J, N, 2, m+1) with one length per interval (J,)."""
    m = c.shape[-1] - 1
    a = c * (lengths[:, None, None, None] ** np.arange(m + 1))
    b = np.einsum("jk,...k->...j", monomial_to_bernstein(m), a)
    return np.sqrt((b**2).sum(axis=-2)).max(axis=-1)


def _pieces(
    ref: PolyReference,
    gains: _Gains,
    ref_maxima: tuple[FloatArray, FloatArray] | None = None,
) -> _Pieces:
    kp, kd = gains.kp, gains.kd
    lengths = np.asarray(ref.durations, dtype=float)
    r = ref.position
    rd = derivative(r)
    rdd = derivative(rd)
    p = particular(ref.accel - rdd + kd * (ref.velocity - rd), kp, kd)
    pd = derivative(p)
    q = rdd + derivative(pd)
    zero = np.zeros_like(lengths)
    start = np.stack([_at(r, zero) + _at(p, zero), _at(rd, zero) + _at(pd, zero)], axis=1)
    end = np.stack([_at(r, lengths) + _at(p, lengths), _at(rd, lengths) + _at(pd, lengths)], 1)
    gap = np.zeros_like(end)
    gap[:-1] = end[:-1] - start[1:]
    # Sups of the propagator's entries over each interval, on its template.
    big_e = propagator(_templates(lengths, kp), kp, kd)  # (J, S, 2, 2)
    sup = SUP_MARGIN * np.abs(big_e).max(axis=1)
    cmd = kp * big_e[:, :, 0, :] + kd * big_e[:, :, 1, :]
    sup_u = SUP_MARGIN * np.abs(cmd).max(axis=1)
    quiet = ref_speed = ref_accel = None
    if ref_maxima is not None:
        ref_speed, ref_accel = (np.asarray(m, dtype=float) for m in ref_maxima)
        quiet = np.asarray(~p.any(axis=(2, 3)), dtype=bool)
    return _Pieces(
        lengths,
        np.asarray(ref.segment),
        r,
        rd,
        p,
        pd,
        q,
        start,
        gap,
        end,
        propagator(lengths, kp, kd),
        sup,
        sup_u,
        _norm_bounds(p, lengths),
        _norm_bounds(q, lengths),
        _norm_bounds(rd + pd, lengths),
        quiet,
        ref_speed,
        ref_accel,
    )


def _templates(lengths: FloatArray, kp: float) -> FloatArray:
    """:func:`template` of each length (R,) as rows (R, S), unsorted, repeats allowed."""
    fine = np.minimum(GEOMETRIC[None] / math.sqrt(kp), lengths[:, None])
    return np.concatenate([fine, UNIFORM[None] * lengths[:, None]], axis=1)


def _horner_rows(c: FloatArray, tau: FloatArray) -> FloatArray:
    """Values (R, S, 2) of coefficients (R, 2, m+1) at each row's times ``tau`` (R, S)."""
    out = np.zeros(tau.shape + (2,))
    t = tau[..., None]
    for k in range(c.shape[-1] - 1, -1, -1):
        out = out * t + c[:, None, :, k]
    return out


def _sampled(
    pieces: _Pieces,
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
        sig = _templates(pieces.lengths[j], kp)
        big_e = propagator(sig, kp, kd)  # (R, S, 2, 2)
        a, b = h0[sel][:, None], h1[sel][:, None]
        he = big_e[..., 0, 0, None] * a + big_e[..., 0, 1, None] * b
        hd = big_e[..., 1, 0, None] * a + big_e[..., 1, 1, None] * b
        e = _horner_rows(pieces.p[j, i], sig) + he
        speed = _horner_rows(pieces.rd[j, i] + pieces.pd[j, i], sig) + hd
        u = _horner_rows(pieces.q[j, i], sig) - kp * he - kd * hd
        out_e[sel] = np.linalg.norm(e, axis=2).max(axis=1)
        out_v[sel] = np.linalg.norm(speed, axis=2).max(axis=1)
        out_u[sel] = np.linalg.norm(u, axis=2).max(axis=1)
    return out_e, out_v, out_u


def _pass(
    pieces: _Pieces,
    j0: int,
    idx: IndexArray,
    x: FloatArray,
    v: FloatArray,
    gains: _Gains,
    out: Tracking,
    deadline: float | None,
) -> tuple[IndexArray, FloatArray, FloatArray]:
    """Robots ``idx`` exactly from the start of interval ``j0`` in state ``x``, ``v`` (n, 2),
    as far as each robot's first flagged interval. Records what it accepts in ``out`` and
    returns each robot's first flagged interval (J if none) and its state at that
    interval's start (at the end of the plan if none)."""
    count = pieces.lengths.size
    js = np.arange(j0, count)
    n = idx.size
    free = np.empty((js.size, 2, n, 2))
    h = np.stack([x, v]) - pieces.start[j0][:, idx]
    prop = pieces.prop
    gap = pieces.gap[j0:][:, :, idx]
    # The affine recursion of the free response from interval to interval: its only loop.
    for a in range(js.size):
        free[a] = h
        j = j0 + a
        if deadline is not None and a % 64 == 63 and time.monotonic() > deadline:
            out.timed_out = True
            return np.full(n, count), x, v
        h = np.einsum("ab,b...->a...", prop[j], h) + gap[a]
    h0, h1 = free[:, 0], free[:, 1]  # (A, n, 2)
    n0, n1 = np.linalg.norm(h0, axis=2), np.linalg.norm(h1, axis=2)
    sup, sup_u = pieces.sup[js], pieces.sup_u[js]
    e_bound = pieces.p_bound[js][:, idx] + sup[:, 0, 0, None] * n0 + sup[:, 0, 1, None] * n1
    free_u = sup_u[:, 0, None] * n0 + sup_u[:, 1, None] * n1
    u_bound = pieces.q_bound[js][:, idx] + free_u
    limit = gains.a_lim * (1.0 + SAT_TOL)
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
    need = np.zeros((js.size, n), dtype=bool)
    if not quiet.all():
        # Exact samples only where a bound could decide something: the command near the limit,
        # the error near the switch, or a bound above the values at the intervals' starts (the
        # reported maxima lie on such rows; elsewhere the bound itself is below them).
        at_start = (
            np.stack([h0, h1], axis=1)
            + pieces.start[js][:, :, idx]
            - np.stack([pieces.r[js][:, idx][..., 0], np.zeros_like(h0)], axis=1)
        )
        e0 = np.linalg.norm(at_start[:, 0], axis=2)
        v0 = np.linalg.norm(at_start[:, 1], axis=2)
        need = (u_bound > limit) | (e_bound > gains.switch)
        need |= e_bound > max(out.tracking_error, float(e0.max()))
        need |= v_bound > max(out.max_speed, float(v0.max()))
        need |= u_bound > out.max_accel
        need &= ~quiet
    rows = np.flatnonzero(need.ravel())
    if rows.size:
        ra, ri = np.divmod(rows, n)
        se, sv, su = _sampled(pieces, js[ra], idx[ri], h0[ra, ri], h1[ra, ri], gains.kp, gains.kd)
        sampled_e[ra, ri], sampled_v[ra, ri], sampled_u[ra, ri] = se, sv, su
    flagged = (
        (sampled_u > limit)
        | ((u_bound > limit) & (free_u > SAT_TOL * gains.a_lim))
        | (e_bound > gains.switch)
    )
    first = np.where(flagged.any(axis=0), np.argmax(flagged, axis=0), js.size)  # (n,)
    valid = np.arange(js.size)[:, None] < first[None, :]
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
    """Track ``ref`` from state ``x0``, ``v0`` (N, 2) at the start of its first interval.

    ``ref_maxima``: the reference's own largest sampled speed and acceleration (J, N) on every
    interval, if the caller has them. On a row with no forcing (``f`` and so ``p`` identically
    0: a curve tracked with its own derivatives as feedforward) the error is the free response
    alone and is bounded without sampling; the tracked speed and command are reported as those
    maxima plus the free response's bounds, and saturation is judged on them.

    Every interval's particular solution, propagator and bounds are computed for all robots at
    once (:func:`_pieces`); a pass (:func:`_pass`) then runs the affine recursion of the free
    response over the intervals for a group of robots and accepts each robot up to its first
    flagged interval. Only the flagged robots on that interval are stepped (and continued
    exactly inside it, as before), and they rejoin at the next interval as a new group."""
    gains = _Gains(kp, kd, a_lim)
    n = x0.shape[0]
    count = int(ref.durations.shape[0])
    out = Tracking(error_bound=np.zeros((ref.segments, n)))
    out.free = np.zeros((count, 2, n, 2))
    out.exact = np.zeros((count, n), dtype=bool)
    x = np.array(x0, dtype=float)
    v = np.array(v0, dtype=float)
    pieces = _pieces(ref, gains, ref_maxima)
    out.pieces = pieces
    window = WINDOW / gains.omega
    queue: dict[int, IndexArray] = {0: np.arange(n)}
    reached = 0
    while queue:
        j0 = min(queue)
        idx = queue.pop(j0)
        if deadline is not None and time.monotonic() > deadline:
            out.timed_out = True
            break
        stop, xs, vs = _pass(pieces, j0, idx, x[idx], v[idx], gains, out, deadline)
        x[idx], v[idx] = xs, vs
        if out.timed_out:
            break
        for j in np.unique(stop[stop < count]):
            group = idx[stop == j]
            _within(ref, int(j), group, x, v, gains, out, window)
            if out.exhausted:
                queue.clear()
                break
            if j + 1 < count:
                queue[int(j) + 1] = (
                    np.concatenate([queue[int(j) + 1], group]) if int(j) + 1 in queue else group
                )
        reached = max(reached, j0)
    out.intervals = count if not out.timed_out else reached
    out.simulated = float(pieces.lengths[: out.intervals].sum())
    out.x, out.v = x, v
    return out


def _within(
    ref: PolyReference,
    j: int,
    idx: IndexArray,
    x: FloatArray,
    v: FloatArray,
    gains: _Gains,
    out: Tracking,
    window: float,
) -> None:
    """Interval ``j`` for robots ``idx`` that its exact pass flagged: stepped ``window`` s at a
    time and continued exactly as soon as a window ends unflagged. Updates ``x``, ``v`` and
    records the motion in ``out.stepped[j]`` (:class:`Stepped`)."""
    length = float(ref.durations[j])
    seg = int(ref.segment[j])
    piece = _interval(ref, j, gains)
    tau0 = 0.0
    group = idx
    xs, vs = x[idx], v[idx]
    active = np.arange(idx.size)  # positions in ``group`` still stepped
    resumed_at = np.zeros(idx.size)
    left = np.zeros(idx.size, dtype=bool)
    resumed = np.zeros((2, idx.size, 2))  # free response where a robot resumed exactly
    taus_all: list[FloatArray] = [np.zeros(1)]
    paths: list[FloatArray] = [x[group][None]]
    all_resumed = False
    while True:
        if out.fallback_robot_steps > MAX_FALLBACK_ROBOT_STEPS:
            out.exhausted = True
            break
        span = min(window, length - tau0)
        xs, vs, taus, path = _step(piece, idx, tau0, span, xs, vs, gains, out, seg)
        full = np.empty((taus.size - 1, group.size, 2))
        full[:, active] = path[1:]
        done = np.setdiff1d(np.arange(group.size), active)
        if done.size:
            full[:, done] = _free_positions(
                piece, group[done], taus[1:], resumed_at[done], resumed[:, done], gains
            )
        taus_all.append(taus[1:])
        paths.append(full)
        tau0 += span
        if tau0 >= length * (1.0 - 1e-12):
            break
        x_end, v_end, flagged = _exact(piece, idx, tau0, length - tau0, xs, vs, gains, out, seg)
        keep = np.ones(idx.size, dtype=bool)
        keep[flagged] = False
        x[idx[keep]], v[idx[keep]] = x_end[keep], v_end[keep]
        if keep.any():
            base = _centre(piece, idx[keep], tau0)
            resumed[:, active[keep]] = np.stack([xs[keep], vs[keep]]) - base
            resumed_at[active[keep]] = tau0
            left[active[keep]] = True
        if not flagged.size:
            all_resumed = True
            break
        idx, xs, vs, active = idx[flagged], xs[flagged], vs[flagged], active[flagged]
    if not all_resumed:
        x[idx], v[idx] = xs, vs
    # From ``until`` on every robot of the group is exact (none is, if stepping ran to the
    # interval's end or ran out of budget: the latter is a violation of its own).
    until = tau0 if all_resumed else length
    free = np.zeros((2, group.size, 2))
    if all_resumed:
        big_e = propagator(until - resumed_at, gains.kp, gains.kd)  # (g, 2, 2)
        free = np.einsum("gab,bgc->agc", big_e, resumed)
    out.stepped.setdefault(j, []).append(
        Stepped(
            group,
            np.concatenate(taus_all),
            np.concatenate(paths),
            until,
            free,
            np.where(left, resumed_at, until),
        )
    )


def _centre(piece: _Interval, idx: IndexArray, tau: float) -> FloatArray:
    """``(r + p, r' + p')`` (2, n, 2) of robots ``idx`` at local time ``tau``."""
    t = np.array([tau])
    return np.stack(
        [
            horner(piece.r[idx], t)[0] + horner(piece.p[idx], t)[0],
            horner(piece.rd[idx], t)[0] + horner(piece.pd[idx], t)[0],
        ]
    )


def _free_positions(
    piece: _Interval,
    idx: IndexArray,
    taus: FloatArray,
    since: FloatArray,
    free: FloatArray,
    gains: _Gains,
) -> FloatArray:
    """Exact positions (S, n, 2) at local times ``taus`` (S,) of robots ``idx`` whose free
    response was ``free`` (2, n, 2) at local times ``since`` (n,)."""
    big_e = propagator(np.maximum(taus[:, None] - since[None], 0.0), gains.kp, gains.kd)
    h = big_e[..., 0, 0, None] * free[0][None] + big_e[..., 0, 1, None] * free[1][None]
    return horner(piece.r[idx], taus) + horner(piece.p[idx], taus) + h
