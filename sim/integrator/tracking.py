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
) -> tuple[FloatArray, FloatArray]:
    """Semi-implicit Euler with the saturated law for robots ``idx`` over ``length`` s."""
    kp, kd, a_lim = gains.kp, gains.kd, gains.a_lim
    count = max(MIN_WINDOW_STEPS, math.ceil(length * gains.omega / FALLBACK_STEP))
    h = length / count
    r, vff, aff = piece.r[idx], piece.vff[idx], piece.aff[idx]
    err = np.zeros(len(idx))
    sat = 0
    x, v = x.copy(), v.copy()
    for s in range(count):
        tau = np.array([tau0 + s * h])
        ref = horner(r, tau)[0]
        a = (
            horner(aff, tau)[0]
            + position_correction(ref - x, kp, kd, a_lim)
            + kd * (horner(vff, tau)[0] - v)
        )
        norm = np.linalg.norm(a, axis=1)
        over = norm > a_lim
        if over.any():
            sat += int(over.sum())
            a[over] *= (a_lim / norm[over])[:, None]
            norm = np.minimum(norm, a_lim)
        out.max_accel = max(out.max_accel, float(norm.max()))
        v = v + h * a
        x = x + h * v
        tau_next = np.array([tau0 + (s + 1) * h])
        err = np.maximum(err, np.linalg.norm(x - horner(r, tau_next)[0], axis=1))
        out.max_speed = max(out.max_speed, float(np.linalg.norm(v, axis=1).max()))
    # Between steps the error moves by at most h |e'|; the step is a tenth of the loop's time.
    out.error_bound[seg, idx] = np.maximum(out.error_bound[seg, idx], err)
    out.tracking_error = max(out.tracking_error, float(err.max()))
    out.saturated_time += sat * h
    out.fallback_steps += count
    out.fallback_robot_steps += count * len(idx)
    return x, v


def track(
    ref: PolyReference,
    x0: FloatArray,
    v0: FloatArray,
    *,
    kp: float,
    kd: float,
    a_lim: float,
    deadline: float | None = None,
) -> Tracking:
    """Track ``ref`` from state ``x0``, ``v0`` (N, 2) at the start of its first interval."""
    gains = _Gains(kp, kd, a_lim)
    n = x0.shape[0]
    out = Tracking(error_bound=np.zeros((ref.segments, n)))
    x = np.array(x0, dtype=float)
    v = np.array(v0, dtype=float)
    everyone = np.arange(n)
    window = WINDOW / gains.omega
    for j in range(ref.durations.shape[0]):
        if deadline is not None and time.monotonic() > deadline:
            out.timed_out = True
            break
        length = float(ref.durations[j])
        seg = int(ref.segment[j])
        piece = _interval(ref, j, gains)
        idx, tau0 = everyone, 0.0
        xs, vs = x, v
        while idx.size:
            x_end, v_end, flagged = _exact(piece, idx, tau0, length - tau0, xs, vs, gains, out, seg)
            keep = np.ones(idx.size, dtype=bool)
            keep[flagged] = False
            x[idx[keep]], v[idx[keep]] = x_end[keep], v_end[keep]
            if not flagged.size:
                break
            if out.fallback_robot_steps > MAX_FALLBACK_ROBOT_STEPS:
                out.exhausted = True
                x[idx[flagged]], v[idx[flagged]] = x_end[flagged], v_end[flagged]
                break
            idx = idx[flagged]
            span = min(window, length - tau0)
            xs, vs = _step(piece, idx, tau0, span, xs[flagged], vs[flagged], gains, out, seg)
            tau0 += span
            if tau0 >= length * (1.0 - 1e-12):
                x[idx], v[idx] = xs, vs
                break
        out.intervals += 1
        out.simulated += length
    out.x, out.v = x, v
    return out
