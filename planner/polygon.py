"""Obstacle polygons: validation of a simple polygon and its split into convex pieces.

An obstacle may be any simple polygon, convex or not. :func:`simple_polygon` refuses what is not
one (self-intersecting, fewer than 3 distinct vertices, zero area), using shapely's validity test,
and returns the vertices counter-clockwise. :func:`convex_pieces` splits it into convex polygons
whose union is exactly the polygon: the optimising planners linearise "keep R from a convex set"
with one separating line, which is valid only for convex sets. The certificate never uses the
pieces; it measures the true polygon (``planner.geometry``).
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
import shapely

from planner._types import FloatArray
from planner.errors import InvalidInputError

log = logging.getLogger(__name__)

#: Relative tolerance (to the polygon's extent) for repeated vertices, zero area and convexity.
REL_TOL = 1e-12


def _signed_area(v: FloatArray) -> float:
    w = np.roll(v, -1, axis=0)
    return 0.5 * float(np.sum(v[:, 0] * w[:, 1] - w[:, 0] * v[:, 1]))


def simple_polygon(points: Any, field: str) -> FloatArray:
    """The vertices (M, 2), M >= 3, of a simple polygon, counter-clockwise, without repeated
    consecutive vertices (a closing vertex equal to the first is dropped).

    Raises InvalidInputError naming ``field`` if the polygon is not simple: a boundary that
    crosses or touches itself, fewer than 3 distinct vertices, or zero area."""
    try:
        v = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(field, f"not an array of numbers ({exc})") from None
    if v.ndim != 2 or v.shape[1] != 2:
        raise InvalidInputError(field, f"vertices must have shape (M, 2), got {v.shape}")
    if not np.isfinite(v).all():
        raise InvalidInputError(field, "vertex coordinates must be finite")
    if v.shape[0] == 0:
        raise InvalidInputError(field, "degenerate polygon: no vertices")
    scale = max(float(np.ptp(v, axis=0).max()), float(np.abs(v).max()), 1e-300)
    same = np.linalg.norm(v - np.roll(v, -1, axis=0), axis=1) <= REL_TOL * scale
    if same.all():
        v = v[:1]
    else:
        v = v[~same]
    distinct = np.unique(v[:, 0] + 1j * v[:, 1]).shape[0]
    if distinct < 3:
        raise InvalidInputError(
            field, f"degenerate polygon: {distinct} distinct vertices, at least 3 are needed"
        )
    rel = v - v[0]
    far = rel[int(np.argmax(np.einsum("ij,ij->i", rel, rel)))]
    if np.abs(rel[:, 0] * far[1] - rel[:, 1] * far[0]).max() <= REL_TOL * float(far @ far):
        raise InvalidInputError(field, "degenerate polygon: zero area (the vertices are collinear)")
    poly = shapely.Polygon(v)
    if not shapely.is_valid(poly):
        why = str(shapely.is_valid_reason(poly))
        if "self-intersection" in why.lower():
            reason = f"the boundary self-intersects ({why}); give a simple polygon"
        else:
            reason = f"not a simple polygon ({why})"
        raise InvalidInputError(field, reason)
    area = _signed_area(v)
    extent = float(np.ptp(v, axis=0).max())
    if abs(area) <= REL_TOL * extent * extent:
        raise InvalidInputError(field, "degenerate polygon: zero area")
    if area < 0:
        v = v[::-1]
    return np.ascontiguousarray(v)


def is_convex(v: FloatArray) -> bool:
    """Whether the counter-clockwise polygon (M, 2) is convex (straight angles allowed)."""
    e = np.roll(v, -1, axis=0) - v
    f = np.roll(e, -1, axis=0)
    cross = e[:, 0] * f[:, 1] - e[:, 1] * f[:, 0]
    return bool(np.all(cross >= -1e-9 * max(float(np.abs(cross).max()), 1e-300)))


def _triangles(v: FloatArray) -> FloatArray:
    """Triangles (T, 3, 2), counter-clockwise, whose union is the simple CCW polygon ``v``:
    shapely's constrained Delaunay triangulation (GEOS, no new vertices), read out at once."""
    cdt = getattr(shapely, "constrained_delaunay_triangles", None)
    if cdt is None:  # shapely < 2.1
        return np.asarray(ear_clip(v), dtype=float).reshape(-1, 3, 2)
    tris = shapely.get_coordinates(cdt(shapely.Polygon(v))).reshape(-1, 4, 2)[:, :3]
    backwards = _signed_areas(tris) < 0
    tris[backwards] = tris[backwards, ::-1]
    return np.ascontiguousarray(tris)


def _signed_areas(polys: FloatArray) -> FloatArray:
    """Signed areas (P,) of polygons (P, k, 2) with k vertices each."""
    x, y = polys[..., 0], polys[..., 1]
    return 0.5 * np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)


def ear_clip(v: FloatArray) -> list[FloatArray]:
    """Triangulate the simple CCW polygon ``v`` (M, 2) by ear clipping, O(M^3) at worst."""
    idx = list(range(v.shape[0]))
    tris: list[FloatArray] = []

    def cross(o: FloatArray, a: FloatArray, b: FloatArray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    while len(idx) > 3:
        m = len(idx)
        for k in range(m):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % m]
            a, b, c = v[i0], v[i1], v[i2]
            if cross(a, b, c) <= 0:  # reflex or straight: not an ear
                continue
            others = [j for j in idx if j not in (i0, i1, i2)]
            p = v[others]
            inside = (
                ((b[0] - a[0]) * (p[:, 1] - a[1]) - (b[1] - a[1]) * (p[:, 0] - a[0]) >= 0)
                & ((c[0] - b[0]) * (p[:, 1] - b[1]) - (c[1] - b[1]) * (p[:, 0] - b[0]) >= 0)
                & ((a[0] - c[0]) * (p[:, 1] - c[1]) - (a[1] - c[1]) * (p[:, 0] - c[0]) >= 0)
            )
            if not inside.any():
                tris.append(np.stack([a, b, c]))
                del idx[k]
                break
        else:
            # Only straight angles left (collinear runs): drop one straight vertex.
            for k in range(m):
                if abs(cross(v[idx[k - 1]], v[idx[k]], v[idx[(k + 1) % m]])) <= 0:
                    del idx[k]
                    break
            else:
                raise ValueError("ear clipping found no ear; the polygon is not simple")
    tris.append(v[idx])
    return tris


def _pair_into_quads(tris: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Triangles (T, 3, 2) of a triangulation, each merged with at most one neighbour across a
    shared edge where the two make a convex quadrilateral (about half as many pieces, all
    convex). Vectorised but for the greedy matching, which is one pass over the candidates.
    Returns the quadrilaterals (Q, 4, 2) and the triangles left (T', 3, 2)."""
    m = tris.shape[0]
    if m < 2:
        return np.zeros((0, 4, 2)), tris
    # Vertex ids by exact coordinates: the triangulation adds no vertices.
    flat = tris.reshape(-1, 2)
    _, ids = np.unique(flat[:, 0] + 1j * flat[:, 1], return_inverse=True)
    ids = ids.reshape(m, 3)
    a, b = ids, np.roll(ids, -1, axis=1)  # edge k of triangle t: a[t, k] -> b[t, k]
    key = np.minimum(a, b).astype(np.int64) * (ids.max() + 1) + np.maximum(a, b)
    key = key.reshape(-1)
    order = np.argsort(key, kind="stable")
    shared = np.flatnonzero(key[order][1:] == key[order][:-1])
    e1, e2 = order[shared], order[shared + 1]  # the same edge in two triangles
    t1, k1 = np.divmod(e1, 3)
    t2, k2 = np.divmod(e2, 3)
    # t1 runs p -> q -> c1 from edge k1, t2 runs q -> p -> c2: the quad is q, c1, p, c2.
    quad = np.stack(
        [
            tris[t1, (k1 + 1) % 3],
            tris[t1, (k1 + 2) % 3],
            tris[t1, k1],
            tris[t2, (k2 + 2) % 3],
        ],
        axis=1,
    )
    e = np.roll(quad, -1, axis=1) - quad
    f = np.roll(e, -1, axis=1)
    cross = e[..., 0] * f[..., 1] - e[..., 1] * f[..., 0]
    scale = np.abs(cross).max(axis=1, initial=0.0)
    convex = np.flatnonzero(np.all(cross > 1e-9 * scale[:, None], axis=1))
    used = np.zeros(m, dtype=bool)
    chosen = []
    for c, i, j in zip(convex.tolist(), t1[convex].tolist(), t2[convex].tolist(), strict=True):
        if not (used[i] or used[j]):
            used[i] = used[j] = True
            chosen.append(c)
    return quad[chosen], tris[~used]


def convex_pieces(v: FloatArray) -> tuple[FloatArray, ...]:
    """Convex CCW polygons whose union is the simple CCW polygon ``v`` (M, 2): ``(v,)`` itself
    if it is convex, else shapely's constrained Delaunay triangulation with neighbouring
    triangles paired into convex quadrilaterals where they make one (a few milliseconds for
    1,000 vertices; the consumers take any convex pieces).

    Should the split not cover the polygon exactly (a numerical failure), the polygon itself is
    returned: a planner that separates a robot from the convex hull of a piece is then merely
    conservative, and the certificate checks the true polygon regardless."""
    if is_convex(v):
        return (v,)
    quads, tris = _pair_into_quads(_triangles(v))
    areas = np.concatenate([_signed_areas(quads), _signed_areas(tris)])
    area = _signed_area(v)
    if abs(float(areas.sum()) - area) > 1e-9 * area or bool(np.any(areas <= 0)):
        log.warning("convex split of a %d-vertex polygon failed; using the polygon", len(v))
        return (v,)
    return (*quads, *tris)
