"""The closed form of the exact tracking (docs/model.md section 7.1): on an interval where the
reference and its feedforward are polynomials and the command is unsaturated, the error ``e = x -
r`` solves ``e'' + kd e' + kp e = f`` exactly as ``e = p + h``, the polynomial particular solution
``p`` (:func:`particular`) plus the free response ``h`` carried by ``exp(A tau)``
(:func:`propagator`).

:class:`PolyReference` is the input (reference and feedforward on consecutive intervals),
:class:`Pieces` every interval's polynomials, propagator and bounds for all robots at once
(:func:`build_pieces`), computed before any robot is tracked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray, IndexArray
from sim.integrator.bounds import SUP_MARGIN, command_template, norm_bounds

#: Template times per interval: fine geometric times ``GEOMETRIC / sqrt(kp)`` (clipped to the
#: interval) plus ``UNIFORM`` uniform fractions of the interval.
GEOMETRIC = np.concatenate([[0.0], np.geomspace(0.02, 40.0, 40), [1.0, 2.0, 3.0]])


UNIFORM = np.linspace(0.0, 1.0, 17)


#: Template rows (interval-robot pairs times template times) evaluated at once.
ROW_CHUNK = 1_000_000


@dataclass(frozen=True)
class PolyReference:
    """Reference and feedforward of N robots on J consecutive intervals.

    ``durations`` (J,) s; ``position``, ``velocity`` (the velocity feedforward) and ``accel``
    (the acceleration feedforward) (J, N, D, m+1), D = 2 or 3 axes, ascending monomials in
    each interval's local time; ``segment`` (J,) the reference segment each interval belongs to
    (the unit of the separation and clearance checks), non-decreasing, in ``0..segments-1``."""

    durations: FloatArray
    position: FloatArray
    velocity: FloatArray
    accel: FloatArray
    segment: IndexArray
    segments: int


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


class Gains:
    def __init__(self, kp: float, kd: float, a_lim: float) -> None:
        self.kp, self.kd, self.a_lim = kp, kd, a_lim
        self.omega = math.sqrt(kp)
        gain = kp / kd if kd > 0 else math.inf
        # Beyond this error the position term leaves its linear part (position_correction).
        self.switch = a_lim / gain**2 if kd > 0 and a_lim > 0 else math.inf


@dataclass(frozen=True)
class Pieces:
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
    #: Computed on first use (:func:`sharp_templates`): each interval's sorted template times
    #: (J, S), :func:`command_template` of it, and ``sup |p''|`` (J, N).
    sharp: dict[str, FloatArray] = field(default_factory=dict)


def values_at(c: FloatArray, tau: FloatArray) -> FloatArray:
    """Values (J, ...) of coefficients (J, ..., m+1) at one time per interval ``tau`` (J,)."""
    t = tau.reshape(tau.shape + (1,) * (c.ndim - 2))
    out = np.zeros(c.shape[:-1])
    for k in range(c.shape[-1] - 1, -1, -1):
        out = out * t + c[..., k]
    return out


def build_pieces(
    ref: PolyReference,
    gains: Gains,
    ref_maxima: tuple[FloatArray, FloatArray] | None = None,
) -> Pieces:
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
        start = np.stack(
            [values_at(r, zero) + values_at(p, zero), values_at(rd, zero) + values_at(pd, zero)],
            axis=1,
        )
        end = np.stack(
            [
                values_at(r, lengths) + values_at(p, lengths),
                values_at(rd, lengths) + values_at(pd, lengths),
            ],
            1,
        )
        p_bound = norm_bounds(p, lengths)
    else:  # the feedforward is the reference's own (a smooth plan): p = 0 exactly
        p = pd = np.zeros(r.shape)
        q = np.asarray(rdd, dtype=np.float64)
        start = np.stack([values_at(r, zero), values_at(rd, zero)], axis=1)
        end = np.stack([values_at(r, lengths), values_at(rd, lengths)], axis=1)
        p_bound = np.zeros(r.shape[:2])
    gap = np.zeros_like(end)
    gap[:-1] = end[:-1] - start[1:]
    # Sups of the propagator's entries over each interval, on its template.
    big_e = propagator(templates(lengths, kp), kp, kd)  # (J, S, 2, 2)
    sup = SUP_MARGIN * np.abs(big_e).max(axis=1)
    cmd = kp * big_e[:, :, 0, :] + kd * big_e[:, :, 1, :]
    sup_u = SUP_MARGIN * np.abs(cmd).max(axis=1)
    quiet = ref_speed = ref_accel = None
    if ref_maxima is not None:
        ref_speed, ref_accel = (np.asarray(m, dtype=float) for m in ref_maxima)
        quiet = np.asarray(~p.any(axis=(2, 3)), dtype=bool)
    return Pieces(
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
        norm_bounds(q, lengths),
        norm_bounds(rd + pd, lengths),
        quiet,
        ref_speed,
        ref_accel,
    )


def sharp_templates(pieces: Pieces, gains: Gains) -> dict[str, FloatArray]:
    """``pieces.sharp``, computed on first use: the sorted templates ``sig``, their
    :func:`command_template` ``quad``, ``chord``, ``rem``, and ``pdd`` = sup ``|p''|``."""
    if not pieces.sharp:
        kp, kd = gains.kp, gains.kd
        sig = np.sort(templates(pieces.lengths, kp), axis=1)
        big_e = propagator(sig, kp, kd)
        cmd = kp * big_e[..., 0, :] + kd * big_e[..., 1, :]
        quad, chord, rem = command_template(sig, big_e, cmd)
        pdd = norm_bounds(derivative(pieces.pd), pieces.lengths)
        pieces.sharp.update(sig=sig, quad=quad, chord=chord, rem=rem, pdd=pdd)
    return pieces.sharp


def templates(lengths: FloatArray, kp: float) -> FloatArray:
    """:func:`template` of each length (R,) as rows (R, S), unsorted, repeats allowed."""
    fine = np.minimum(GEOMETRIC[None] / math.sqrt(kp), lengths[:, None])
    return np.concatenate([fine, UNIFORM[None] * lengths[:, None]], axis=1)


def horner_rows(c: FloatArray, tau: FloatArray) -> FloatArray:
    """Values (R, S, D) of coefficients (R, D, m+1) at each row's times ``tau`` (R, S)."""
    out = np.zeros(tau.shape + (c.shape[-2],))
    t = tau[..., None]
    for k in range(c.shape[-1] - 1, -1, -1):
        out = out * t + c[:, None, :, k]
    return out


__all__ = [
    "GEOMETRIC",
    "ROW_CHUNK",
    "UNIFORM",
    "Gains",
    "Pieces",
    "PolyReference",
    "build_pieces",
    "derivative",
    "horner_rows",
    "particular",
    "propagator",
    "sharp_templates",
    "templates",
    "values_at",
]
