"""A planar pattern placed in space: the map from the pattern's own plane to 3D points.

The formation model and the methods (docs/model.md sections 1 to 5) are planar; a polygon start
may be placed in space, and then every target acts in the pattern's own plane and the result is
placed the same way. Two placements:

- ``altitude z``: the horizontal plane at height z, ``(x, y) -> (x, y, z)``;
- ``vertical`` through the pattern's centroid ``(cx, cy)``, facing heading ``h`` (its normal
  ``(cos h, sin h, 0)``), the pattern's local x horizontal and y up:
  ``(x, y) -> (cx, cy, z_c) + (x - cx) e + (y - cy) (0, 0, 1)`` with ``e = (-sin h, cos h, 0)``,
  the right-hand direction of someone facing the plane from in front of it, and ``z_c`` the
  centroid's height.

Explicit points in space that lie in one horizontal or vertical plane are a pattern placed so
(:func:`fit_placement`); targets then act in that plane too. Both are rigid (distances within
the plane are kept), so the case of a transformation is the
same in the plane and in space; separation is not, in the ellipsoid metric, once the plane is
vertical (spacing along y must be 2H, not 2R), which the problem's own checks measure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner._types import FloatArray


@dataclass(frozen=True)
class Placement:
    """``altitude`` (m) for a horizontal plane, or, with ``vertical``, the plane through
    ``centroid`` (cx, cy) at height ``altitude`` facing ``heading`` (rad)."""

    altitude: float
    vertical: bool = False
    centroid: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0

    def lift(self, points: FloatArray) -> FloatArray:
        """Points (N, 2) of the pattern's plane as points (N, 3) in space."""
        p = np.asarray(points, dtype=float)
        if not self.vertical:
            return np.column_stack([p, np.full(len(p), float(self.altitude))])
        cx, cy = self.centroid
        u, v = p[:, 0] - cx, p[:, 1] - cy
        ex, ey = -math.sin(self.heading), math.cos(self.heading)
        return np.column_stack([cx + u * ex, cy + u * ey, self.altitude + v])


#: Points within this distance (m, relative to their spread, at least this in m) of one plane
#: are in it.
PLANE_TOLERANCE = 1e-9


def fit_placement(points: FloatArray) -> tuple[Placement, FloatArray] | None:
    """The placement of explicit points in space (N, 3) that lie in one horizontal or one
    vertical plane, and the points in the pattern's own plane (N, 2), so that
    ``placement.lift(pattern)`` gives them back (to round-off); None if they lie in neither.

    Horizontal when every z is the same (the pattern is their x, y). Vertical when their
    horizontal positions lie on one line: the plane through their centroid (the mean) facing
    the heading h of the normal ``(cos h, sin h, 0)`` with ``cos h > 0`` (or ``sin h > 0`` when
    it faces y), so the pattern's x runs along ``e = (-sin h, cos h, 0)`` and its y up, as in a
    ``vertical`` placement. A vertical line of points is a vertical plane facing x."""
    p = np.asarray(points, dtype=float)
    spread = float(np.ptp(p, axis=0).max()) if len(p) else 0.0
    tol = PLANE_TOLERANCE * max(1.0, spread)
    if float(np.ptp(p[:, 2])) <= tol:
        altitude = float(p[0, 2])
        return Placement(altitude), p[:, :2].copy()
    centre = p.mean(axis=0)
    xy = p[:, :2] - centre[:2]
    _, sv, vt = np.linalg.svd(xy, full_matrices=False)
    e = vt[0] if sv[0] > tol else np.array([0.0, 1.0])
    if np.abs(xy @ np.array([-e[1], e[0]])).max() > tol:
        return None  # neither horizontal nor vertical (a tilted plane, or not a plane)
    cos_h, sin_h = e[1], -e[0]
    if cos_h < 0 or (cos_h == 0 and sin_h < 0):
        e, cos_h, sin_h = -e, -cos_h, -sin_h
    heading = math.atan2(sin_h, cos_h)
    cx, cy, zc = (float(c) for c in centre)
    pattern = np.column_stack([cx + xy @ e, cy + (p[:, 2] - zc)])
    return Placement(zc, True, (cx, cy), heading), pattern


__all__ = ["PLANE_TOLERANCE", "Placement", "fit_placement"]
