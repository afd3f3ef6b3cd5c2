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
#: Polygons with more vertices than this are not merged into larger convex pieces (the greedy
#: merge is cheap, but triangles are already correct).
MAX_MERGE_VERTICES = 5000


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
    distinct = np.unique(v, axis=0).shape[0]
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


def _triangles(v: FloatArray) -> list[FloatArray]:
    """Triangles (3, 2), counter-clockwise, whose union is the simple CCW polygon ``v``."""
    cdt = getattr(shapely, "constrained_delaunay_triangles", None)
    if cdt is None:  # shapely < 2.1
        return ear_clip(v)
    out = []
    for tri in shapely.get_parts(cdt(shapely.Polygon(v))):
        t = np.asarray(tri.exterior.coords)[:3]
        out.append(t if _signed_area(t) > 0 else t[::-1].copy())
    return out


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


def _merge(pieces: list[list[tuple[float, float]]]) -> list[list[tuple[float, float]]]:
    """Hertel-Mehlhorn: remove each shared edge whose removal leaves a convex piece."""
    alive: dict[int, list[tuple[float, float]]] = dict(enumerate(pieces))
    owner: dict[tuple[tuple[float, float], tuple[float, float]], int] = {}
    for idx, p in alive.items():
        for k in range(len(p)):
            owner[(p[k], p[(k + 1) % len(p)])] = idx
    for a, b in list(owner):
        i, j = owner.get((a, b)), owner.get((b, a))
        if i is None or j is None or i == j:
            continue
        pa, pb = alive[i], alive[j]
        ka = pa.index(b)  # pa has a -> b; start at b, end at a
        rot_a = pa[ka:] + pa[:ka]
        kb = pb.index(a)  # pb has b -> a; after a, before b
        rot_b = pb[kb:] + pb[:kb]
        merged = rot_a + rot_b[1:-1]
        if not is_convex(np.asarray(merged)):
            continue
        del alive[j]
        del owner[(a, b)], owner[(b, a)]
        alive[i] = merged
        for k in range(len(merged)):
            owner[(merged[k], merged[(k + 1) % len(merged)])] = i
    return list(alive.values())


def convex_pieces(v: FloatArray) -> tuple[FloatArray, ...]:
    """Convex CCW polygons whose union is the simple CCW polygon ``v`` (M, 2): ``(v,)`` itself
    if it is convex, else a triangulation merged greedily into larger convex pieces.

    Should the split not cover the polygon exactly (a numerical failure), the polygon itself is
    returned: a planner that separates a robot from the convex hull of a piece is then merely
    conservative, and the certificate checks the true polygon regardless."""
    if is_convex(v):
        return (v,)
    tris = _triangles(v)
    pieces = [[(float(x), float(y)) for x, y in t] for t in tris]
    if v.shape[0] <= MAX_MERGE_VERTICES:
        pieces = _merge(pieces)
    out = tuple(np.asarray(p, dtype=float) for p in pieces)
    total = sum(_signed_area(p) for p in out)
    area = _signed_area(v)
    if abs(total - area) > 1e-9 * area or any(_signed_area(p) <= 0 for p in out):
        log.warning("convex split of a %d-vertex polygon failed; using the polygon", len(v))
        return (v,)
    return out
