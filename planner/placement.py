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

Both are rigid (distances within the plane are kept), so the case of a transformation is the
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


__all__ = ["Placement"]
