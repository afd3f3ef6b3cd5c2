"""Sound bounds of the exact tracking (:mod:`sim.integrator.tracking`): a planar polynomial's
norm over an interval from its Bézier control points, and a free response's sup over an interval
from its exact values on a template of times plus a chord remainder (docs/model.md section 7.1).

A polynomial lies in the hull of its Bézier control points, so its norm is at most the largest
control point's (:func:`norm_bounds`). Between two template times a function is within
``width^2 / 8`` times the sup of its second derivative of its chord, whose norm is at most the
larger end's (:func:`template_sup`); :func:`command_template` gives those windows for the
propagator's rows.
"""

from __future__ import annotations

import numpy as np

from planner._types import FloatArray
from planner.smooth.bezier import monomial_to_bernstein
from sim.integrator.report import REF_TOL

#: Margin on the propagator's sampled sups (exact on the template for critical damping).
SUP_MARGIN = 1.05


#: A command within this fraction above ``a_lim`` counts as unsaturated (round-off of a plan
#: that demands exactly the limit: the clip it ignores is below ``REF_TOL * a_lim``).
SAT_TOL = REF_TOL


def norm_bounds(c: FloatArray, lengths: FloatArray) -> FloatArray:
    """Upper bounds (...,) on ``|q(sigma)|`` over sigma in [0, length] for planar polynomials
    ``c`` (..., 2, m+1), one length per leading index (``lengths`` of the leading shape of
    ``c``): the largest Bézier control point (the curve lies in their hull)."""
    m = c.shape[-1] - 1
    scale = lengths.reshape(lengths.shape + (1,) * (c.ndim - lengths.ndim))
    a = c * scale ** np.arange(m + 1)
    b = np.einsum("jk,...k->...j", monomial_to_bernstein(m), a)
    return np.sqrt((b**2).sum(axis=-2)).max(axis=-1)


def command_template(
    sig: FloatArray, big_e: FloatArray, cmd: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """For rows of sorted template times ``sig`` (R, S), the propagator there ``big_e``
    (R, S, 2, 2) and ``cmd`` (R, S, 2) = ``-(E11'', E12'')`` = ``kp E1j + kd E2j``: the
    weights ``(E11, E12)`` (R, S, 2) at those times, each window's ``width^2 / 8`` (R, S-1) and
    that times the window sups of ``|E11''|``, ``|E12''|`` (R, S-1, 2), for
    :func:`template_sup`.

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


def template_sup(
    quad: FloatArray,
    x0: FloatArray,
    x1: FloatArray,
    rem: FloatArray,
    extra: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """For a free response ``y(tau) = E11(tau) x0 + E12(tau) x1`` ((R, D) each, D = 2 or 3 axes) on
    rows of templates (:func:`command_template`'s ``quad``): its exact largest norm on the template,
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
    if x0.shape[-1] == 2:  # the plane, axis by axis (the common case)
        yx = quad[..., 0] * x0[:, None, 0] + quad[..., 1] * x1[:, None, 0]  # (R, S)
        yy = quad[..., 0] * x0[:, None, 1] + quad[..., 1] * x1[:, None, 1]
        if extra is not None:
            yx = yx + extra[..., 0]
            yy = yy + extra[..., 1]
        vals = np.sqrt(yx * yx + yy * yy)
    else:
        y = quad[..., 0, None] * x0[:, None, :] + quad[..., 1, None] * x1[:, None, :]  # (R, S, D)
        if extra is not None:
            y = y + extra
        vals = np.sqrt((y * y).sum(axis=-1))
    ends = np.maximum(vals[:, :-1], vals[:, 1:])
    bound = (ends + rem).max(axis=1)
    # Overflowed remainders (inf times 0) bound nothing: no bound rather than a wrong one.
    return vals.max(axis=1), np.where(np.isnan(bound), np.inf, bound)


def command_rem(rem: FloatArray, w0: FloatArray, w1: FloatArray) -> FloatArray:
    """:func:`template_sup`'s ``rem`` (R, S-1) for the command's free response from ``w0``,
    ``w1`` (R, 2), given :func:`command_template`'s ``rem`` (R, S-1, 2)."""
    g0, g1 = np.sqrt((w0 * w0).sum(-1)), np.sqrt((w1 * w1).sum(-1))
    return rem[..., 0] * g0[:, None] + rem[..., 1] * g1[:, None]


__all__ = [
    "SAT_TOL",
    "SUP_MARGIN",
    "command_rem",
    "command_template",
    "norm_bounds",
    "template_sup",
]
