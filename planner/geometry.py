"""Closed-form geometry of linear motion: pair closest approach and segment-to-polygon distance.

These are the primitives of the certificate; they are exact for motion that is linear in time
between waypoints, and for any simple polygon (convex or not): a point inside the polygon, or a
segment that touches or enters it, is at distance 0.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray


@lru_cache(maxsize=64)
def pair_indices(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``np.triu_indices(n, 1)``: every pair (i, j), i < j, of n points, read-only and cached
    (the certificates ask for the same small n many times a request)."""
    i, j = np.triu_indices(n, 1)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


def closest_approach(d0: FloatArray, dv: FloatArray) -> FloatArray:
    """Min over s in [0, 1] of |d0 + s*dv|, row-wise. ``d0``, ``dv``: (M, D). Returns (M,)."""
    vv = np.einsum("ij,ij->i", dv, dv)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(vv > 0, -np.einsum("ij,ij->i", d0, dv) / vv, 0.0)
    s = np.clip(s, 0.0, 1.0)
    return np.linalg.norm(d0 + s[:, None] * dv, axis=1)


def point_segment_distance(p: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """Distance from points ``p`` (M, D) to segments ``a``-``b`` (M, D) each (broadcasting)."""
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


#: Point-edge pairs evaluated at once by :func:`points_in_polygon` (bounds temporary memory).
CHUNK_PAIRS = 2_000_000


def points_in_polygon(p: FloatArray, vertices: FloatArray) -> NDArray[np.bool_]:
    """Whether points ``p`` (M, 2) lie inside the simple polygon ``vertices`` (V, 2), any
    orientation, convex or not (even-odd rule). Points on the boundary may go either way: every
    caller also measures the distance to the boundary, which is 0 there."""
    x0, y0 = vertices[:, 0], vertices[:, 1]
    v1 = np.roll(vertices, -1, axis=0)
    x1, y1 = v1[:, 0], v1[:, 1]
    out = np.empty(p.shape[0], dtype=bool)
    step = max(1, CHUNK_PAIRS // max(1, vertices.shape[0]))
    for k in range(0, p.shape[0], step):
        px = p[k : k + step, 0:1]
        py = p[k : k + step, 1:2]
        straddle = (y0[None] > py) != (y1[None] > py)  # (m, V); then y1 != y0
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = x0[None] + (py - y0[None]) * (x1 - x0)[None] / (y1 - y0)[None]
        crossings = np.count_nonzero(straddle & (px < x_cross), axis=1)
        out[k : k + step] = (crossings % 2) == 1
    return out


def points_polygon_distance(p: FloatArray, vertices: FloatArray) -> FloatArray:
    """Distance from points ``p`` (M, 2) to the simple polygon ``vertices`` (V, 2); 0 inside.
    Returns (M,). Works in chunks of points so that large polygons stay within bounded memory."""
    v0 = vertices[None, :, :]
    v1 = np.roll(vertices, -1, axis=0)[None, :, :]
    out = np.empty(p.shape[0])
    step = max(1, CHUNK_PAIRS // max(1, vertices.shape[0]))
    for k in range(0, p.shape[0], step):
        q = p[k : k + step]
        d = point_segment_distance(q[:, None, :], v0, v1).min(axis=1)
        out[k : k + step] = np.where(points_in_polygon(q, vertices), 0.0, d)
    return out


def segment_polygon_distance(a: FloatArray, b: FloatArray, vertices: FloatArray) -> FloatArray:
    """Distance from each moving-point segment a-b ((M, 2) each) to a simple polygon (V, 2),
    convex or not.

    Zero when the segment touches or enters the polygon. Exact: a segment that meets no edge
    lies wholly inside or wholly outside, so its endpoints decide; one that meets an edge is at
    distance 0, which the edge tests or the endpoint-edge and vertex-segment distances give.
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
    inside = points_in_polygon(a, vertices) | points_in_polygon(b, vertices)
    return np.where(hit | inside, 0.0, d)


def swept_box_pairs(a: FloatArray, b: FloatArray, reach: float) -> NDArray[np.intp]:
    """Pairs (i, j), i < j, shape (M, 2), of points moving linearly from ``a`` to ``b`` ((N, D)
    each, m) that may come within ``reach`` (m): those whose swept boxes, the bounding boxes of
    ``a_i``-``b_i`` grown by ``reach / 2``, overlap.

    Exact as a filter: a point moving linearly stays in its segment's box, so two points closer
    than ``reach`` at some instant have boxes, each grown by half of it, that overlap on every
    axis; every such pair is returned. Found by sort and sweep on the horizontal axis (x or y)
    where fewer boxes overlap, then every axis tested; the work follows the number of
    overlapping boxes, not N^2. A non-finite ``reach`` returns every pair."""
    n = a.shape[0]
    if n < 2:
        return np.empty((0, 2), dtype=np.intp)
    if not np.isfinite(reach):
        iu = pair_indices(n)
        return np.stack(iu, axis=1).astype(np.intp)
    # A little more than reach / 2, so that rounding in the box corners never drops a pair.
    grow = 0.5 * reach * (1.0 + 1e-9) + 1e-12 * (1.0 + float(np.abs(a).max(initial=0.0)))
    lo = np.minimum(a, b) - grow
    hi = np.maximum(a, b) + grow
    sweeps = []
    for axis in (0, 1):
        order = np.argsort(lo[:, axis], kind="stable")
        # Boxes after position p in this order that start before box p ends overlap it on axis.
        end = np.searchsorted(lo[order, axis], hi[order, axis], side="right")
        sweeps.append((order, np.maximum(end - np.arange(n) - 1, 0)))
    order, count = min(sweeps, key=lambda sweep: int(sweep[1].sum()))
    total = int(count.sum())
    if total == 0:
        return np.empty((0, 2), dtype=np.intp)
    first = np.repeat(np.arange(n), count)
    offset = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
    i = order[first]
    j = order[first + 1 + offset]
    other = np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
    i, j = i[other], j[other]
    return np.stack([np.minimum(i, j), np.maximum(i, j)], axis=1).astype(np.intp)
