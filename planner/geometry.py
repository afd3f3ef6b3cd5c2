"""Closed-form geometry of linear motion: pair closest approach and segment-to-polygon distance.

These are the primitives of the certificate; they are exact for motion that is linear in time
between waypoints.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray


def closest_approach(d0: FloatArray, dv: FloatArray) -> FloatArray:
    """Min over s in [0, 1] of |d0 + s*dv|, row-wise. ``d0``, ``dv``: (M, 2). Returns (M,)."""
    vv = np.einsum("ij,ij->i", dv, dv)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(vv > 0, -np.einsum("ij,ij->i", d0, dv) / vv, 0.0)
    s = np.clip(s, 0.0, 1.0)
    return np.linalg.norm(d0 + s[:, None] * dv, axis=1)


def point_segment_distance(p: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """Distance from points ``p`` (M, 2) to segments ``a``-``b`` (M, 2) each (broadcasting)."""
    ab = b - a
    ap = p - a
    vv = np.sum(ab * ab, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(vv > 0, np.sum(ap * ab, axis=-1) / vv, 0.0)
    s = np.clip(s, 0.0, 1.0)
    return np.linalg.norm(ap - s[..., None] * ab, axis=-1)


def _cross(u: FloatArray, v: FloatArray) -> FloatArray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def segments_intersect(
    a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray
) -> NDArray[np.bool_]:
    """Whether segments a-b and c-d cross (broadcasting over leading axes)."""
    d1 = _cross(b - a, c - a)
    d2 = _cross(b - a, d - a)
    d3 = _cross(d - c, a - c)
    d4 = _cross(d - c, b - c)
    return (d1 * d2 < 0) & (d3 * d4 < 0)


def points_in_convex(p: FloatArray, vertices: FloatArray) -> NDArray[np.bool_]:
    """Whether points ``p`` (M, 2) lie inside the counter-clockwise convex polygon (V, 2)."""
    e = np.roll(vertices, -1, axis=0) - vertices  # (V, 2)
    rel = p[:, None, :] - vertices[None, :, :]  # (M, V, 2)
    return np.all(_cross(e[None, :, :], rel) >= 0, axis=1)


def segment_polygon_distance(a: FloatArray, b: FloatArray, vertices: FloatArray) -> FloatArray:
    """Distance from each moving-point segment a-b ((M, 2) each) to a convex polygon (V, 2).

    Zero when the segment touches or enters the polygon.
    """
    v0 = vertices
    v1 = np.roll(vertices, -1, axis=0)
    A = a[:, None, :]
    B = b[:, None, :]
    d = np.minimum.reduce(
        [
            point_segment_distance(A, v0[None], v1[None]),
            point_segment_distance(B, v0[None], v1[None]),
            point_segment_distance(v0[None], A, B),
        ]
    ).min(axis=1)
    hit = segments_intersect(A, B, v0[None], v1[None]).any(axis=1)
    inside = points_in_convex(a, vertices) | points_in_convex(b, vertices)
    return np.where(hit | inside, 0.0, d)
