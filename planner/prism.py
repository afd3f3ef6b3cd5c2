"""Obstacles in 3D: a polygon with an optional floor and top, ``z_min`` and ``z_max``, is a
vertical prism (a pillar, a wall, a table); without them it is infinitely tall.

A robot (horizontal radius R, vertical semi-axis H) clears a prism when its centre is at least R
from the polygon horizontally, or at least H above ``z_max``, or at least H below ``z_min``. So
only while its centre is inside the open band ``z_min - H < z < z_max + H`` does the horizontal
distance count, and the clearance of a position is that distance there and infinite elsewhere.

- A straight segment's z is linear, so the band holds on one sub-segment, found exactly; its
  horizontal projection is a straight segment, whose distance to the polygon is exact
  (:func:`planner.geometry.segment_polygon_distance`): :func:`segments_clearance` is exact.
- A Bézier piece lies in the hull of its control points: if their z are all on one side of the
  band the piece is clear, else the distance from their horizontal hull to the polygon bounds
  its horizontal distance from below (:func:`hull_clearance`, refined by halving where it is
  below R, like any obstacle bound of the curve certificate).

``widen`` (m) widens the band on both sides, for a tracked robot up to that far off its reference.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from planner._types import FloatArray
from planner.geometry import points_polygon_distance, segment_polygon_distance


def band(z_min: float, z_max: float, height: float, widen: float = 0.0) -> tuple[float, float]:
    """The open interval of centre heights where a prism's horizontal distance counts."""
    return z_min - height - widen, z_max + height + widen


def points_clearance(
    points: FloatArray, vertices: FloatArray, z_range: tuple[float, float]
) -> FloatArray:
    """Clearance (M,) of points (M, 3) from the prism over ``vertices`` (V, 2) whose band is
    ``z_range``: the horizontal distance inside the band, inf outside it."""
    lo, hi = z_range
    inside = (points[:, 2] > lo) & (points[:, 2] < hi)
    out = np.full(points.shape[0], np.inf)
    if inside.any():
        out[inside] = points_polygon_distance(points[inside, :2], vertices)
    return out


def segments_clearance(
    a: FloatArray, b: FloatArray, vertices: FloatArray, z_range: tuple[float, float]
) -> FloatArray:
    """Exact clearance (M,) of straight segments ``a``-``b`` ((M, 3) each) from the prism: the
    horizontal distance of the sub-segment inside the band, inf when none is."""
    lo, hi = z_range
    za, dz = a[:, 2], b[:, 2] - a[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s_lo = np.where(dz != 0, (lo - za) / dz, np.where(za > lo, -np.inf, np.inf))
        s_hi = np.where(dz != 0, (hi - za) / dz, np.where(za < hi, np.inf, -np.inf))
    enter = np.clip(np.minimum(s_lo, s_hi), 0.0, 1.0)
    leave = np.clip(np.maximum(s_lo, s_hi), 0.0, 1.0)
    # The band is open: a sub-segment that only touches its edge (enter == leave at a bound)
    # holds no point inside it, unless the whole segment is strictly inside.
    strictly = (np.minimum(za, za + dz) > lo) & (np.maximum(za, za + dz) < hi)
    some = strictly | (leave > enter)
    out = np.full(a.shape[0], np.inf)
    if some.any():
        p, q = a[some, :2], b[some, :2]
        e, f = enter[some, None], leave[some, None]
        out[some] = segment_polygon_distance(p + e * (q - p), p + f * (q - p), vertices)
    return out


def hull_clearance(
    points: FloatArray,
    vertices: FloatArray,
    z_range: tuple[float, float],
    hull_distance: Callable[[FloatArray, FloatArray], FloatArray],
) -> FloatArray:
    """A lower bound (M,) on the clearance of Bézier curves with control points (M, k, 3): inf
    where every control point's z is on one side of the band, else ``hull_distance(points_xy,
    vertices)`` (the distance from the horizontal hull to the polygon)."""
    lo, hi = z_range
    z = points[..., 2]
    clear = (z.min(axis=1) >= hi) | (z.max(axis=1) <= lo)
    out = np.full(points.shape[0], np.inf)
    near = ~clear
    if near.any():
        out[near] = hull_distance(np.ascontiguousarray(points[near, :, :2]), vertices)
    return out


__all__ = ["band", "hull_clearance", "points_clearance", "segments_clearance"]
