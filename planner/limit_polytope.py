"""Polytopes inscribed in a ball: speed and acceleration limits as linear rows in 3D (docs/model.md
section 6.1, "Three dimensions").

A limit ``|u| <= b`` on a vector ``u`` is not linear. The planar QPs keep ``u`` inside a regular
polygon inscribed in the disc of radius ``b``; in space the same rule needs a polytope whose
vertices lie on the sphere of radius ``b``: every point of it is then within the limit. Its facet
``f`` gives the row ``n_f . u <= b c_f``, with ``n_f`` the facet's unit normal and ``c_f`` its
distance from the centre (for the unit sphere).

The vertices: a ring of :data:`SIDES` points on the equator, one ring of as many at each latitude
of :data:`LATITUDES_DEG` (same longitudes), and the two poles. The equator ring is the planar
polygon, so horizontal motion loses what it loses in the plane; the rings make moderate climbs
cheap (a robot climbing at a fifth of its limit keeps 98 % of it horizontally, in the direction
a vertex points; the worst direction of all keeps 89 %, :func:`inscribed_fraction`, where the
plane's octagon keeps 92 %). 48 rows per vector. :func:`turned_rows` turns the polytope so that
one vertex of the equator points along the expected direction (the previous iterate's), where it
loses nothing.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.spatial import ConvexHull

from planner._types import FloatArray

#: Points per ring (the planar QPs' polygon has as many sides).
SIDES = 8
#: Latitudes of the rings besides the equator (both hemispheres), degrees.
LATITUDES_DEG = (12.0, 40.0)


@lru_cache(maxsize=1)
def unit_polytope() -> tuple[FloatArray, FloatArray]:
    """Facets of the polytope inscribed in the unit sphere, with a vertex at (1, 0, 0): unit
    normals (F, 3) and distances from the centre (F,). Coplanar triangles of the hull are one
    facet (one row)."""
    lon = 2.0 * np.pi * np.arange(SIDES) / SIDES
    rings = [np.zeros(1)] + [np.radians([lat, -lat]) for lat in LATITUDES_DEG]
    lat = np.concatenate(rings)
    vertices = [
        np.column_stack(
            [np.cos(a) * np.cos(lon), np.cos(a) * np.sin(lon), np.full(SIDES, np.sin(a))]
        )
        for a in lat
    ]
    points = np.vstack([*vertices, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
    hull = ConvexHull(points)
    normals, offsets = hull.equations[:, :3], -hull.equations[:, 3]
    keys = np.round(np.column_stack([normals, offsets]), 9)
    _, first = np.unique(keys, axis=0, return_index=True)
    first = np.sort(first)
    return normals[first].copy(), offsets[first].copy()


def inscribed_fraction() -> float:
    """The worst case: the smallest share of the limit any direction keeps (the inradius)."""
    return float(unit_polytope()[1].min())


def turned_rows(directions: FloatArray) -> tuple[FloatArray, FloatArray]:
    """For each expected direction (M, 3) (any length; a zero one keeps the polytope as it is),
    the polytope's rows turned so that its vertex (1, 0, 0) points along it: normals (M, F, 3)
    and distances (F,), the rows ``normals[m] . u <= b * distances``. The turn is the
    reflection that swaps (1, 0, 0) and the direction: orthogonal, so the turned polytope is
    still inscribed in the sphere."""
    normals, offsets = unit_polytope()
    d = np.asarray(directions, dtype=float).reshape(-1, 3)
    length = np.linalg.norm(d, axis=1, keepdims=True)
    u = np.where(length > 1e-12, d / np.maximum(length, 1e-300), [[1.0, 0.0, 0.0]])
    w = np.array([1.0, 0.0, 0.0]) - u
    w_len = np.linalg.norm(w, axis=1, keepdims=True)
    w = np.where(w_len > 1e-12, w / np.maximum(w_len, 1e-300), 0.0)
    turned = normals[None] - 2.0 * (normals @ w.T).T[:, :, None] * w[:, None, :]
    return turned, offsets


__all__ = ["LATITUDES_DEG", "SIDES", "inscribed_fraction", "turned_rows", "unit_polytope"]
