"""Bézier form of polynomial pieces: the fixed linear maps to and from monomials, de Casteljau
subdivision and the control points of derivatives.

A piece of degree d on local time tau in [0, T] is ``p(tau) = sum_k c_k tau**k`` (monomial,
ascending) or ``p = sum_j B_{j,d}(u) b_j`` with u = tau / T (Bernstein). The curve lies in the
convex hull of its control points ``b_j``; that is what the certificate's bounds rest on. Arrays
of control points have shape ``(..., d+1, 2)`` (points last); monomial coefficients have shape
``(..., 2, d+1)`` (coefficients last), as in :class:`planner.smooth.trajectory.Trajectory`.
"""

from __future__ import annotations

from functools import lru_cache
from math import comb

import numpy as np

from planner._types import FloatArray


@lru_cache(maxsize=16)
def monomial_to_bernstein(degree: int) -> FloatArray:
    """(d+1, d+1) matrix M with ``b = M a``, where ``a_k`` are the monomial coefficients in
    u in [0, 1] (``a_k = c_k T**k``): ``M[j, k] = C(j, k) / C(d, k)`` for k <= j."""
    d = degree
    m = np.zeros((d + 1, d + 1))
    for j in range(d + 1):
        for k in range(j + 1):
            m[j, k] = comb(j, k) / comb(d, k)
    m.setflags(write=False)
    return m


@lru_cache(maxsize=16)
def bernstein_to_monomial(degree: int) -> FloatArray:
    """(d+1, d+1) inverse of :func:`monomial_to_bernstein`:
    ``a_k = C(d, k) sum_{j <= k} (-1)**(k-j) C(k, j) b_j``."""
    d = degree
    m = np.zeros((d + 1, d + 1))
    for k in range(d + 1):
        for j in range(k + 1):
            m[k, j] = comb(d, k) * comb(k, j) * (-1.0) ** (k - j)
    m.setflags(write=False)
    return m


def control_points(coefficients: FloatArray, durations: FloatArray) -> FloatArray:
    """Bézier control points of monomial pieces.

    ``coefficients`` (P, ..., 2, d+1) in local time tau, ``durations`` (P,) s. Returns
    (P, ..., d+1, 2) control points (m)."""
    d = coefficients.shape[-1] - 1
    t = np.asarray(durations, dtype=float)
    scale = t.reshape((-1,) + (1,) * (coefficients.ndim - 1)) ** np.arange(d + 1)
    a = coefficients * scale  # monomial in u = tau / T
    b = np.einsum("jk,...k->...j", monomial_to_bernstein(d), a)
    return np.swapaxes(b, -1, -2)


def monomial_coefficients(points: FloatArray, durations: FloatArray) -> FloatArray:
    """Inverse of :func:`control_points`: (P, ..., d+1, 2) control points and (P,) durations to
    (P, ..., 2, d+1) monomial coefficients in local time tau."""
    d = points.shape[-2] - 1
    b = np.swapaxes(points, -1, -2)
    a = np.einsum("kj,...j->...k", bernstein_to_monomial(d), b)
    t = np.asarray(durations, dtype=float)
    scale = t.reshape((-1,) + (1,) * (a.ndim - 1)) ** np.arange(d + 1)
    return a / scale


def split_half(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """de Casteljau at u = 1/2: control points (..., d+1, 2) of the two halves, each a Bézier
    curve of the same degree on its own [0, 1]."""
    d = points.shape[-2] - 1
    work = np.array(points, dtype=float, copy=True)
    left = np.empty_like(work)
    right = np.empty_like(work)
    left[..., 0, :] = work[..., 0, :]
    right[..., d, :] = work[..., d, :]
    for r in range(1, d + 1):
        work = 0.5 * (work[..., :-1, :] + work[..., 1:, :])
        left[..., r, :] = work[..., 0, :]
        right[..., d - r, :] = work[..., -1, :]
    return left, right


def derivative_points(points: FloatArray) -> FloatArray:
    """Control points of d/du of a Bézier curve: (..., d+1, 2) to (..., d, 2),
    ``d (b_{j+1} - b_j)``. Divide by the piece's duration for d/dtau."""
    d = points.shape[-2] - 1
    return d * np.diff(points, axis=-2)
