"""The workspace: a box every robot's body stays in (a room with walls, a floor and a ceiling).

The request gives the room, ``min`` and ``max`` corners (D coordinates, as its points); a robot's
body stays inside when its centre stays in the room shrunk by R on the horizontal axes and by H
(the vertical semi-axis, 3D) on z. :class:`Workspace` holds that box of centres. A box is convex,
so a robot moving on a straight segment stays in it when both ends do, and a polynomial piece
stays in it when its Bézier control points do (the curve lies in their hull): the certificates
test exactly that, and the integrator the same with each robot's tracking error on top.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner._types import FloatArray
from planner.errors import InvalidInputError
from planner.roundoff import roundoff


@dataclass(frozen=True)
class Workspace:
    """The box of allowed centres: ``lo``, ``hi`` (D,) m, ``lo < hi`` on every axis."""

    lo: FloatArray
    hi: FloatArray

    @staticmethod
    def of_room(
        low: Any, high: Any, radius: float, height: float, field: str = "workspace"
    ) -> Workspace:
        """The centres' box of a room from ``low`` to ``high`` (D,) for robots of horizontal
        radius ``radius`` and vertical semi-axis ``height`` (3D); InvalidInputError names
        ``field`` when the room is not a box or too small for one robot."""
        lo, hi = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        if lo.shape != hi.shape or lo.ndim != 1 or lo.shape[0] not in (2, 3):
            raise InvalidInputError(field, "min and max need the same 2 or 3 coordinates")
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise InvalidInputError(field, "min and max must be finite")
        shrink = np.full(lo.shape, float(radius))
        if lo.shape[0] == 3:
            shrink[2] = float(height)
        box_lo, box_hi = lo + shrink, hi - shrink
        if not np.all(box_lo <= box_hi):
            axis = "xyz"[int(np.argmax(box_lo > box_hi))]
            raise InvalidInputError(
                f"{field}.max",
                f"the room is narrower on {axis} than one robot (min + R (H on z) must be at "
                "most max - R (H))",
            )
        box_lo.setflags(write=False)
        box_hi.setflags(write=False)
        return Workspace(box_lo, box_hi)

    @property
    def dim(self) -> int:
        return int(self.lo.shape[0])

    def margin(self, points: FloatArray) -> float:
        """The smallest distance (m) from any of ``points`` (..., D) to the box's faces, from
        inside (negative: that far outside); inf for no points."""
        if points.size == 0:
            return float("inf")
        flat = points.reshape(-1, self.dim)
        return float(min((flat - self.lo).min(), (self.hi - flat).min()))

    def floor(self, *arrays: FloatArray) -> float:
        """The smallest :meth:`margin` accepted as inside: the round-off of the coordinates."""
        top = max([float(np.abs(a).max(initial=0.0)) for a in arrays] + [1.0])
        return -roundoff(max(top, float(np.abs(self.lo).max()), float(np.abs(self.hi).max())))

    def outside(self, points: FloatArray, label: str) -> str | None:
        """Why ``points`` (N, D) are not all in the box, in words, or None."""
        m = self.margin(points)
        if m >= self.floor(points):
            return None
        out = np.minimum(points - self.lo, self.hi - points).min(axis=1)
        i = int(np.argmin(out))
        return f"the {label} of robot {i} is {-float(out[i]):.4g} m outside the workspace"


__all__ = ["Workspace"]
