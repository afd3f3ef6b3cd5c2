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
finely (semi-implicit Euler with the full saturated law), after which they continue exactly from
their stepped state. Robots are independent of each other, so every robot flagged anywhere is
stepped in one loop vectorised over (interval, robot) rows, each row on its own interval: a window
is ``WINDOW / sqrt(kp)`` s (or the rest of the interval) in a fixed ``WINDOW_STEPS`` steps, so the
work follows the number of saturated windows, not the plan's duration. After each window a row
is checked exactly on the rest of its interval (or, at the interval's end, on the next one) and
continues exactly from there if unflagged; the next exact pass takes every robot from its own
interval.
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
GEOMETRIC = np.concatenate([[0.0], np.geomspace(0.02, 40.0, 40), [1.0, 2.0, 3.0]])
UNIFORM = np.linspace(0.0, 1.0, 17)
#: Margin on the propagator's sampled sups (exact on the template for critical damping).
SUP_MARGIN = 1.05
#: A command within this fraction above ``a_lim`` counts as unsaturated (round-off of a plan
#: that demands exactly the limit: the clip it ignores is below ``REF_TOL * a_lim``).
SAT_TOL = REF_TOL
#: Fallback stepping: window length (in ``1 / sqrt(kp)``), the largest step (same unit), the
#: steps per window (fixed: a window shorter than ``WINDOW``, the rest of an interval, has
#: shorter steps), and the most robot-steps one run may spend on it.
WINDOW = 2.0
FALLBACK_STEP = 0.1
WINDOW_STEPS = math.ceil(WINDOW / FALLBACK_STEP)
MAX_FALLBACK_ROBOT_STEPS = 5_000_000
#: Rows of the largest bounds sampled first for the reported maxima (see :func:`_pass`).
TOP_ROWS = 16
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
    #: Per interval stepped by :func:`_fallback`, its record: see :class:`Stepped`.
    stepped: dict[int, list[Stepped]] = field(default_factory=dict)


@dataclass(frozen=True)
class Stepped:
    """Robots ``idx`` (g,) that interval ``j``'s exact pass flagged, as :func:`_fallback` moved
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


class _Gains:
    def __init__(self, kp: float, kd: float, a_lim: float) -> None:
        self.kp, self.kd, self.a_lim = kp, kd, a_lim
        self.omega = math.sqrt(kp)
        gain = kp / kd if kd > 0 else math.inf
        # Beyond this error the position term leaves its linear part (position_correction).
        self.switch = a_lim / gain**2 if kd > 0 and a_lim > 0 else math.inf


@dataclass(frozen=True)
class _Pieces:
    """Every interval's polynomials and propagator for all robots, computed at once."""

    lengths: FloatArray  # (J,)
    segment: IndexArray  # (J,)
    r: FloatArray  # (J, N, 2, m+1)
    rd: FloatArray
    vff: FloatArray  # the feedforward, for the fallback's steps
    aff: FloatArray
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
    #: Computed on first use (:func:`_sharp`): each interval's sorted template times (J, S),
    #: :func:`_command_template` of it, and ``sup |p''|`` (J, N).
    sharp: dict[str, FloatArray] = field(default_factory=dict)


def _at(c: FloatArray, tau: FloatArray) -> FloatArray:
    """Values (J, ...) of coefficients (J, ..., m+1) at one time per interval ``tau`` (J,)."""
    t = tau.reshape(tau.shape + (1,) * (c.ndim - 2))
    out = np.zeros(c.shape[:-1])
    for k in range(c.shape[-1] - 1, -1, -1):
        out = out * t + c[..., k]
    return out


def _norm_bounds(c: FloatArray, lengths: FloatArray) -> FloatArray:
    """Upper bounds (...,) on ``|q(sigma)|`` over sigma in [0, length] for planar polynomials
    ``c`` (..., 2, m+1), one length per leading index (``lengths`` of the leading shape of
    ``c``): the largest Bézier control point (the curve lies in their hull)."""
    m = c.shape[-1] - 1
    scale = lengths.reshape(lengths.shape + (1,) * (c.ndim - lengths.ndim))
    a = c * scale ** np.arange(m + 1)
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
    forcing = ref.accel - rdd + kd * (ref.velocity - rd)
    zero = np.zeros_like(lengths)
    if forcing.any():
        p = particular(forcing, kp, kd)
        pd = derivative(p)
        q = rdd + derivative(pd)
        start = np.stack([_at(r, zero) + _at(p, zero), _at(rd, zero) + _at(pd, zero)], axis=1)
        end = np.stack([_at(r, lengths) + _at(p, lengths), _at(rd, lengths) + _at(pd, lengths)], 1)
        p_bound = _norm_bounds(p, lengths)
    else:  # the feedforward is the reference's own (a smooth plan): p = 0 exactly
        p = pd = np.zeros(r.shape)
        q = np.asarray(rdd, dtype=np.float64)
        start = np.stack([_at(r, zero), _at(rd, zero)], axis=1)
        end = np.stack([_at(r, lengths), _at(rd, lengths)], axis=1)
        p_bound = np.zeros(r.shape[:2])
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
        ref.velocity,
        ref.accel,
        p,
        pd,
        q,
        start,
        gap,
        end,
        propagator(lengths, kp, kd),
        sup,
        sup_u,
        p_bound,
        _norm_bounds(q, lengths),
        _norm_bounds(rd + pd, lengths),
        quiet,
        ref_speed,
        ref_accel,
    )


def _sharp(pieces: _Pieces, gains: _Gains) -> dict[str, FloatArray]:
    """``pieces.sharp``, computed on first use: the sorted templates ``sig``, their
    :func:`_command_template` ``quad``, ``chord``, ``rem``, and ``pdd`` = sup ``|p''|``."""
    if not pieces.sharp:
        kp, kd = gains.kp, gains.kd
        sig = np.sort(_templates(pieces.lengths, kp), axis=1)
        big_e = propagator(sig, kp, kd)
        cmd = kp * big_e[..., 0, :] + kd * big_e[..., 1, :]
        quad, chord, rem = _command_template(sig, big_e, cmd)
        pdd = _norm_bounds(derivative(pieces.pd), pieces.lengths)
        pieces.sharp.update(sig=sig, quad=quad, chord=chord, rem=rem, pdd=pdd)
    return pieces.sharp


def _command_template(
    sig: FloatArray, big_e: FloatArray, cmd: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """For rows of sorted template times ``sig`` (R, S), the propagator there ``big_e``
    (R, S, 2, 2) and ``cmd`` (R, S, 2) = ``-(E11'', E12'')`` = ``kp E1j + kd E2j``: the
    weights ``(E11, E12)`` (R, S, 2) at those times, each window's ``width^2 / 8`` (R, S-1) and
    that times the window sups of ``|E11''|``, ``|E12''|`` (R, S-1, 2), for
    :func:`_template_sup`.

    The window sup of ``|E1j''|`` is the larger end value times ``SUP_MARGIN``: exact for the
    critically damped gains, where ``E11''`` and ``E12''`` are ``e^(-s)`` times a degree-1
    polynomial in ``s = sqrt(kp) tau``, extremal only at ``s = 2`` and ``s = 3``, which the
    template holds (so they are monotone on every window); the margin covers other gains, as
    for :data:`SUP_MARGIN`'s other sups."""
    quad = big_e[..., 0, :]  # (R, S, 2): E11, E12
    a = np.abs(cmd)
    width = np.diff(sig, axis=-1)
    top = np.maximum(a[:, :-1], a[:, 1:])
    with np.errstate(over="ignore", invalid="ignore"):
        chord = 0.125 * width * width
        # A window where both ends underflowed to 0 adds nothing (monotone between them),
        # however wide.
        rem = np.where(top > 0.0, (SUP_MARGIN * chord)[..., None] * top, 0.0)
    return quad, chord, rem


def _template_sup(
    quad: FloatArray,
    x0: FloatArray,
    x1: FloatArray,
    rem: FloatArray,
    extra: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """For a free response ``y(tau) = E11(tau) x0 + E12(tau) x1`` ((R, 2) each) on rows of
    templates (:func:`_command_template`'s ``quad``): its exact largest norm on the template,
    and a sound bound on its sup over the template's span given ``rem`` (R, S-1), each window's
    ``width^2 / 8`` times a bound on ``|y''|`` there: between two template times ``y`` is within
    that of its chord, whose norm is at most the larger end's. (R,) each.

    Used for the error ``h`` itself (``x0, x1 = h0, h0'``; ``h'' = -w``, bounded by the
    command's bound) and for the free response's part of the command, ``w = kp h + kd h' =
    -h''``, which solves the same equation, so ``w = E11 w0 + E12 w1`` with ``w0 = kp h0 + kd
    h0'`` and ``w1 = w'(0) = kp h0' - kd w0``, and ``|w''| <= |E11''| |w0| + |E12''| |w1|``.
    The norm at every template time is exact: no cancellation between the two terms is lost,
    unlike ``sup|E11| |x0| + sup|E12| |x1|``. ``extra`` (R, S, 2): values of a polynomial
    added to ``y`` at the template times (the particular solution, for the error ``p + h``;
    ``rem`` then bounds the sum's second derivative)."""
    yx = quad[..., 0] * x0[:, None, 0] + quad[..., 1] * x1[:, None, 0]  # (R, S)
    yy = quad[..., 0] * x0[:, None, 1] + quad[..., 1] * x1[:, None, 1]
    if extra is not None:
        yx = yx + extra[..., 0]
        yy = yy + extra[..., 1]
    vals = np.sqrt(yx * yx + yy * yy)
    ends = np.maximum(vals[:, :-1], vals[:, 1:])
    bound = (ends + rem).max(axis=1)
    # Overflowed remainders (inf times 0) bound nothing: no bound rather than a wrong one.
    return vals.max(axis=1), np.where(np.isnan(bound), np.inf, bound)


def _command_rem(rem: FloatArray, w0: FloatArray, w1: FloatArray) -> FloatArray:
    """:func:`_template_sup`'s ``rem`` (R, S-1) for the command's free response from ``w0``,
    ``w1`` (R, 2), given :func:`_command_template`'s ``rem`` (R, S-1, 2)."""
    g0, g1 = np.sqrt((w0 * w0).sum(-1)), np.sqrt((w1 * w1).sum(-1))
    return rem[..., 0] * g0[:, None] + rem[..., 1] * g1[:, None]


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


def _free_bound(
    pieces: _Pieces,
    js: IndexArray,
    active: NDArray[np.bool_],
    h0: FloatArray,
    h1: FloatArray,
    q_bound: FloatArray,
    limit: float,
    gains: _Gains,
) -> FloatArray:
    """Bounds (A, n) on the free response's part of the command on rows (interval ``js[a]``,
    robot) from ``(h, h')`` = ``h0``, ``h1`` (A, n, 2) at their starts: the better of ``sup|E1j''|
    |h0| + ...`` and ``sup|E11| |w0| + sup|E12| |w1|`` (:func:`_template_sup`'s ``w``), and
    on the ``active`` rows where that still lets the command (``q_bound`` plus it) exceed
    ``limit``, :func:`_template_sup`'s bound."""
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
        sharp = _sharp(pieces, gains)
        step = max(1, ROW_CHUNK // sharp["quad"].shape[1])
        for c0 in range(0, rows.size, step):
            sel = rows[c0 : c0 + step]
            ra, ri = np.divmod(sel, n)
            j = js[ra]
            a, b = w0[ra, ri], w1[ra, ri]
            rem = _command_rem(sharp["rem"][j], a, b)
            _, bound = _template_sup(sharp["quad"][j], a, b, rem)
            flat[sel] = np.minimum(flat[sel], bound)
    return free


def _pass(
    pieces: _Pieces,
    starts: IndexArray,
    idx: IndexArray,
    x: FloatArray,
    v: FloatArray,
    gains: _Gains,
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
    free = np.empty((js.size, 2, n, 2))
    init = (np.stack([x, v], axis=1) - pieces.start[starts, :, idx]).transpose(1, 0, 2)
    late = {int(a): np.flatnonzero(offset == a) for a in np.unique(offset)}
    h = np.zeros((2, n, 2))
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
        sharp = _sharp(pieces, gains)
        ra, ri = np.divmod(rows[c0 : c0 + chunk], n)
        jr = js[ra]
        rem = sharp["chord"][jr] * (free_u[ra, ri] + sharp["pdd"][jr, idx[ri]])[:, None]
        poly = _horner_rows(pieces.p[jr, idx[ri]], sharp["sig"][jr])
        _, tight = _template_sup(sharp["quad"][jr], h0[ra, ri], h1[ra, ri], rem, poly)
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
    """Track ``ref`` from state ``x0``, ``v0`` (N, 2) at the start of its first interval.

    ``ref_maxima``: the reference's own largest sampled speed and acceleration (J, N) on every
    interval, if the caller has them. On a row with no forcing (``f`` and so ``p`` identically
    0: a curve tracked with its own derivatives as feedforward) the error is the free response
    alone and is bounded without sampling; the tracked speed and command are reported as those
    maxima plus the free response's bounds, and saturation is judged on them.

    Every interval's particular solution, propagator and bounds are computed for all robots at
    once (:func:`_pieces`); a pass (:func:`_pass`) then runs the affine recursion of the free
    response over the intervals for every robot not yet at the end, each from its own interval,
    and accepts each robot up to its first flagged interval. Every flagged robot is then stepped
    (:func:`_fallback`, all of them in one loop) until it is exact again, and the next pass
    takes each from where it was released."""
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
    start = np.zeros(n, dtype=np.intp)  # each robot's next interval to run exactly
    log = _Log()
    while True:
        idx = np.flatnonzero(start < count)
        if idx.size == 0:
            break
        if deadline is not None and time.monotonic() > deadline:
            out.timed_out = True
            break
        stop, xs, vs = _pass(pieces, start[idx], idx, x[idx], v[idx], gains, out, deadline)
        if out.timed_out:
            break
        x[idx], v[idx], start[idx] = xs, vs, stop
        hit = stop < count
        if hit.any():
            _fallback(pieces, idx[hit], x, v, start, gains, out, deadline, log)
        if out.timed_out or out.exhausted:
            break
    left = start[start < count]
    out.intervals = int(left.min()) if (out.timed_out and left.size) else count
    out.simulated = float(pieces.lengths[: out.intervals].sum())
    out.x, out.v = x, v
    out.stepped = log.records(pieces, gains)
    return out


class _Log:
    """What :func:`_fallback` stepped: every window's rows (interval, robot, window number in
    the interval, times and positions) and where a robot resumed exactly inside an interval
    (interval, robot, local time, free response there)."""

    def __init__(self) -> None:
        self.windows: list[tuple[IndexArray, IndexArray, IndexArray, FloatArray, FloatArray]] = []
        self.resumed: list[tuple[IndexArray, IndexArray, FloatArray, FloatArray]] = []
        self.cut: list[tuple[IndexArray, IndexArray]] = []

    def records(self, pieces: _Pieces, gains: _Gains) -> dict[int, list[Stepped]]:
        """One :class:`Stepped` per interval with stepped robots (they share its grid: every
        row enters an interval at its start and steps the same windows)."""
        if not self.windows:
            return {}
        lj, li, lk, lt, lp = (np.concatenate(parts) for parts in zip(*self.windows, strict=True))
        rj = ri = np.zeros(0, dtype=np.intp)
        rh = np.zeros((0, 2, 2))
        if self.resumed:
            rj = np.concatenate([part[0] for part in self.resumed])
            ri = np.concatenate([part[1] for part in self.resumed])
            rh = np.concatenate([part[3] for part in self.resumed])
        cut: set[tuple[int, int]] = set()
        for cj, ci in self.cut:
            cut.update(zip(cj.tolist(), ci.tolist(), strict=True))
        steps = lt.shape[1] - 1
        out: dict[int, list[Stepped]] = {}
        for j in np.unique(lj).tolist():
            sel = np.flatnonzero(lj == j)
            if cut:
                sel = sel[[(j, i) not in cut for i in li[sel].tolist()]]
                if sel.size == 0:
                    continue
            group = np.unique(li[sel])
            col = np.searchsorted(group, li[sel])
            k = lk[sel]
            windows = int(k.max()) + 1
            taus = np.empty(windows * steps + 1)
            first_of = np.full(windows, -1)
            first_of[k[::-1]] = sel[::-1]  # a row of each window number
            taus[0] = 0.0
            for w in range(windows):
                taus[w * steps + 1 : (w + 1) * steps + 1] = lt[first_of[w], 1:]
            path = np.empty((taus.size, group.size, 2))
            at0 = k == 0
            path[0, col[at0]] = lp[sel[at0], 0]
            place = k[:, None] * steps + 1 + np.arange(steps)
            path[place, col[:, None]] = lp[sel, 1:]
            # Each robot stepped to its last window's end; there it resumed exactly (its free
            # response then given) or went on to the next interval.
            last = np.zeros(group.size, dtype=np.intp)
            np.maximum.at(last, col, k)
            ends = taus[(last + 1) * steps]
            mine = np.flatnonzero(rj == j)
            back = np.full(group.size, -1)
            back[np.searchsorted(group, ri[mine])] = mine
            resumed = back >= 0
            length = float(pieces.lengths[j])
            all_resumed = bool(resumed.all())
            until = float(ends.max()) if all_resumed else length
            since = np.where(resumed, ends, until)
            free = np.zeros((2, group.size, 2))
            if resumed.any():
                g = np.flatnonzero(resumed)
                h = rh[back[g]]  # (m, 2, 2): rows h, h' at ``ends``
                later = taus[None, :] > ends[g, None]  # grid times after each one resumed
                tt = np.maximum(taus[None, :] - ends[g, None], 0.0)
                big_e = propagator(tt, gains.kp, gains.kd)  # (m, S+1, 2, 2)
                hx = big_e[..., 0, 0, None] * h[:, None, 0] + big_e[..., 0, 1, None] * h[:, None, 1]
                c = pieces.r[j, group[g]] + pieces.p[j, group[g]]  # (m, 2, deg+1)
                pos = _horner_rows(c, np.broadcast_to(taus, (g.size, taus.size))) + hx
                fill = np.nonzero(later)
                path[fill[1], g[fill[0]]] = pos[fill]
                if all_resumed:
                    big = propagator(until - ends[g], gains.kp, gains.kd)  # (m, 2, 2)
                    free[:, g] = np.einsum("gab,gbc->agc", big, h)
            out.setdefault(j, []).append(Stepped(group, taus, path, until, free, since))
        return out


def _fallback(
    pieces: _Pieces,
    robots: IndexArray,
    x: FloatArray,
    v: FloatArray,
    start: IndexArray,
    gains: _Gains,
    out: Tracking,
    deadline: float | None,
    log: _Log,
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
    pieces: _Pieces,
    js: IndexArray,
    robots: IndexArray,
    tau0: FloatArray,
    x: FloatArray,
    v: FloatArray,
    gains: _Gains,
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
    sig = np.sort(_templates(length, kp), axis=1)  # (R, S)
    big_e = propagator(sig, kp, kd)  # (R, S, 2, 2)

    def sub(c: FloatArray) -> FloatArray:
        return _shift_rows(c[js, robots], tau0)

    r, rd, p, pd, q = sub(pieces.r), sub(pieces.rd), sub(pieces.p), sub(pieces.pd), sub(pieces.q)
    h0 = x - r[..., 0] - p[..., 0]
    h1 = v - rd[..., 0] - pd[..., 0]
    a, b = h0[:, None], h1[:, None]
    he = big_e[..., 0, 0, None] * a + big_e[..., 0, 1, None] * b  # (R, S, 2)
    hd = big_e[..., 1, 0, None] * a + big_e[..., 1, 1, None] * b
    e = _horner_rows(p, sig) + he
    ed = _horner_rows(pd, sig) + hd
    u = _horner_rows(q, sig) - kp * he - kd * hd
    n0, n1 = np.linalg.norm(h0, axis=1), np.linalg.norm(h1, axis=1)
    sup = SUP_MARGIN * np.abs(big_e).max(axis=1)  # (R, 2, 2)
    cmd = kp * big_e[..., 0, :] + kd * big_e[..., 1, :]  # (R, S, 2): rows of -h'' per (h0, h1)
    e_bound = _norm_bounds(p, length) + sup[:, 0, 0] * n0 + sup[:, 0, 1] * n1
    w0 = kp * h0 + kd * h1
    w1 = kp * h1 - kd * w0
    quad, chord, rem = _command_template(sig, big_e, cmd)
    _, free_u = _template_sup(quad, w0, w1, _command_rem(rem, w0, w1))
    u_bound = _norm_bounds(q, length) + free_u
    # The error ``p + h`` on the same template, ``|e''| <= |p''| + |w|``.
    rem_e = chord * (free_u + _norm_bounds(derivative(pd), length))[:, None]
    _, tight = _template_sup(quad, h0, h1, rem_e, _horner_rows(p, sig))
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
        speed = np.linalg.norm(_horner_rows(rd[ok], sig[ok]) + ed[ok], axis=2)
        out.max_speed = max(out.max_speed, float(speed.max()))
        out.max_accel = max(out.max_accel, float(un[ok].max()))
    x_end = _horner_rows(r, sig[:, -1:])[:, 0] + e[:, -1]
    v_end = _horner_rows(rd, sig[:, -1:])[:, 0] + ed[:, -1]
    return flagged, x_end, v_end, np.stack([h0, h1], axis=1)


def _step_rows(
    pieces: _Pieces,
    js: IndexArray,
    robots: IndexArray,
    tau0: FloatArray,
    span: FloatArray,
    x: FloatArray,
    v: FloatArray,
    gains: _Gains,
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
    ref = _horner_rows(pieces.r[js, robots], taus)  # (R, S+1, 2)
    ref_v = _horner_rows(pieces.rd[js, robots], taus)
    vff = _horner_rows(pieces.vff[js, robots], taus)
    aff = _horner_rows(pieces.aff[js, robots], taus)
    hh = h[:, None]
    sat = np.zeros(robots.size)
    path = np.empty((robots.size, steps + 1, 2))
    vel = np.empty_like(path)
    acc = np.empty((robots.size, steps))
    path[:, 0], vel[:, 0] = x, v
    switch = gains.switch
    for s in range(steps):
        err = ref[:, s] - x
        # The position term: position_correction, its linear part inline (the common case).
        size = np.sqrt(err[:, 0] * err[:, 0] + err[:, 1] * err[:, 1])
        if (size > switch).any():
            corr = position_correction(err, kp, kd, a_lim)
        else:
            corr = kp * err
        a = aff[:, s] + corr + kd * (vff[:, s] - v)
        norm = np.sqrt(a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1])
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
