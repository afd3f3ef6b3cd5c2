"""The curve optimiser's geometry in three dimensions (docs/model.md, "The flown curve,
optimised", and its 3D paragraph): the closest point of a hull in space, and the planes that
keep a robot's control points off a prism.

A robot is an ellipsoid (horizontal radius R, vertical semi-axis H) and an obstacle a vertical
prism, a convex polygon times ``[z_min, z_max]`` (:mod:`planner.prism`). A centre clears the
prism exactly when it lies outside the open set ``K = prism + C``, the Minkowski sum with the
open cylinder ``C`` of radius R and half-height H about the origin: inside K means horizontally
within R of the polygon and strictly between ``z_min - H`` and ``z_max + H``. K is convex, and
its support function is the sum of the two: ``h_K(n) = max_v n . v + R |n_xy| + H |n_z|``, the
maximum over the prism's vertices at ``z_min`` and ``z_max``. So a robot whose control points
all satisfy ``n . c >= h_K(n)`` for some n has its whole piece (inside their hull) in that closed
half-space, which misses the open K: the piece clears the prism. A prism without a top (or a
floor) has ``h_K(n)`` infinite for ``n_z > 0`` (``n_z < 0``): only the other normals serve.
"""

from __future__ import annotations

import math

import numpy as np

from planner._types import FloatArray

#: Tilts (degrees) of the horizontal candidate normals toward the prism's top or floor.
TILTS_DEG = (30.0, 60.0)


def triangle_points(points: FloatArray) -> FloatArray:
    """For point sets (M, K, 3), the point closest to the origin of every triangle of three of
    the points where that point lies inside the triangle (the origin's projection on its
    plane), else the triangle's first vertex: (M, T, 3). With the sets' points and the closest
    points of their segments these hold the point of the hull closest to the origin (it lies on
    a vertex, an edge or a face of the hull, and a face is covered by triangles of its
    vertices)."""
    m, k, _ = points.shape
    if k < 3:
        return points[:, :1]
    a_idx, b_idx, c_idx = (np.asarray(t) for t in _triples(k))
    a, b, c = points[:, a_idx], points[:, b_idx], points[:, c_idx]  # (M, T, 3)
    e1, e2 = b - a, c - a
    d00 = np.einsum("mtd,mtd->mt", e1, e1)
    d01 = np.einsum("mtd,mtd->mt", e1, e2)
    d11 = np.einsum("mtd,mtd->mt", e2, e2)
    d20 = -np.einsum("mtd,mtd->mt", a, e1)
    d21 = -np.einsum("mtd,mtd->mt", a, e2)
    den = d00 * d11 - d01 * d01
    scale = np.maximum(d00 * d11, 1e-300)
    regular = den > 1e-12 * scale
    safe = np.where(regular, den, 1.0)
    u = (d11 * d20 - d01 * d21) / safe
    v = (d00 * d21 - d01 * d20) / safe
    ok = regular & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0)
    q = a + u[..., None] * e1 + v[..., None] * e2
    return np.where(ok[..., None], q, a)


def _triples(k: int) -> tuple[list[int], list[int], list[int]]:
    out: tuple[list[int], list[int], list[int]] = ([], [], [])
    for i in range(k):
        for j in range(i + 1, k):
            for m in range(j + 1, k):
                out[0].append(i)
                out[1].append(j)
                out[2].append(m)
    return out


def perpendicular(span: FloatArray) -> FloatArray:
    """A vector (M, 3) perpendicular to each of ``span`` (M, 3): the horizontal one (span times
    z), zero where the span is vertical or zero."""
    return np.stack([span[:, 1], -span[:, 0], np.zeros(span.shape[0])], axis=1)


def body_support(normals: FloatArray, radius: float, height: float) -> FloatArray:
    """The cylinder's support ``R |n_xy| + H |n_z|`` (M,) for normals (M, 3)."""
    return radius * np.linalg.norm(normals[:, :2], axis=1) + height * np.abs(normals[:, 2])


def prism_support(
    normals: FloatArray, vertices: FloatArray, z_min: float, z_max: float
) -> FloatArray:
    """``max_v n . v`` (..., ) over the prism's vertices at its floor and top for normals
    (..., 3): the polygon's support horizontally plus ``n_z`` times ``z_max`` (``n_z > 0``) or
    ``z_min`` (``n_z < 0``); inf where that bound is infinite."""
    flat = np.einsum("vd,...d->...v", vertices, normals[..., :2]).max(axis=-1)
    nz = normals[..., 2]
    with np.errstate(invalid="ignore"):
        up = np.where(nz > 0.0, nz * z_max, 0.0)
        down = np.where(nz < 0.0, nz * z_min, 0.0)
    return flat + up + down


def prism_planes(
    points: FloatArray,
    horizontal: FloatArray,
    vertices: FloatArray,
    z_min: float,
    z_max: float,
    radius: float,
    height: float,
) -> tuple[FloatArray, FloatArray]:
    """A plane for each point set (M, K, 3) that keeps it off the prism over the convex
    ``vertices`` (V, 2) from ``z_min`` to ``z_max``: unit normals n (M, 3) and the prism's
    support ``max_v n . v`` (M,) (the rows then ask ``n . c >= support + R |n_xy| + H |n_z|``).
    Chosen among the horizontal candidates ``horizontal`` (M, C, 2) (the plane's separating
    lines), straight up or down, and the horizontal ones tilted by :data:`TILTS_DEG` toward the
    top or the floor, as the one that leaves the set farthest beyond the support; a normal
    toward an infinite top or floor is never chosen. Sound for any choice: the rows are
    the support function of the module docstring."""
    m, c, _ = horizontal.shape
    flat = np.concatenate([horizontal, np.zeros((m, c, 1))], axis=2)
    cands = [flat]
    for tilt in TILTS_DEG:
        cos, sin = math.cos(math.radians(tilt)), math.sin(math.radians(tilt))
        for sign in (1.0, -1.0):
            tilted = flat * cos
            tilted[..., 2] = sign * sin
            cands.append(tilted)
    vertical = np.zeros((m, 2, 3))
    vertical[:, 0, 2], vertical[:, 1, 2] = 1.0, -1.0
    cands.append(vertical)
    normals = np.concatenate(cands, axis=1)  # (M, C', 3)
    reach = np.einsum("mkd,mcd->mck", points, normals).min(axis=2)
    top = prism_support(normals, vertices, z_min, z_max)
    body = radius * np.linalg.norm(normals[..., :2], axis=2) + height * np.abs(normals[..., 2])
    score = np.where(np.isfinite(top), reach - top - body, -np.inf)
    best = np.argmax(score, axis=1)
    rows = np.arange(m)
    return normals[rows, best], top[rows, best]


def prism_near(
    lo: FloatArray,
    hi: FloatArray,
    vertices: FloatArray,
    z_min: float,
    z_max: float,
    reach: tuple[float, float],
) -> FloatArray:
    """Which boxes ``lo``/``hi`` (M, 3) may come near the prism: horizontally within
    ``reach[0]`` of the polygon's bounding box and vertically within ``reach[1]`` of
    ``[z_min, z_max]`` (M,) bool. A box that is not near clears it by those margins."""
    plo, phi = vertices.min(axis=0), vertices.max(axis=0)
    gap = np.maximum(0.0, np.maximum(lo[:, :2] - phi, plo - hi[:, :2]))
    gap_z = np.maximum(0.0, np.maximum(lo[:, 2] - z_max, z_min - hi[:, 2]))
    return (np.linalg.norm(gap, axis=1) < reach[0]) & (gap_z < reach[1])


__all__ = [
    "TILTS_DEG",
    "body_support",
    "perpendicular",
    "prism_near",
    "prism_planes",
    "prism_support",
    "triangle_points",
]
