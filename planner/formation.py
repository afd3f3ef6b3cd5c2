"""The pattern formation model (docs/model.md section 1): primary primitives, placement and the
secondary primitives derived from them.

Robot i sits at angle ``a_i = phi + i*theta`` on the ellipse of shaping radii ``s_x = r*e``,
``s_y = r/e`` around the centroid ``(h, k)``. Note ``s_x / s_y = e**2``: the paper calls ``e`` the
axis ratio, but its own formulas give this, so the axis ratio is reported as its own number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner._types import FloatArray
from planner.errors import InvalidInputError
from planner.validation import MAX_ROBOTS, finite, positive


@dataclass(frozen=True)
class Formation:
    """A polygonal pattern from its primitives.

    n: robots; radius: formation radius r (m); elongation: e (> 0); orientation: phi (rad), the
    angle of robot 0; centroid: (h, k) (m); theta: angular separation (rad), ``2*pi/n`` if None.
    """

    n: int
    radius: float
    elongation: float = 1.0
    orientation: float = 0.0
    centroid: tuple[float, float] = (0.0, 0.0)
    theta: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, int | np.integer):
            raise InvalidInputError("start.polygon.n", f"must be an integer, got {self.n!r}")
        if self.n < 2:
            raise InvalidInputError("start.polygon.n", f"needs at least 2 robots, got {self.n}")
        if self.n > MAX_ROBOTS:
            raise InvalidInputError("start.polygon.n", f"at most {MAX_ROBOTS} robots, got {self.n}")
        positive(self.radius, "start.polygon.radius")
        positive(self.elongation, "start.polygon.elongation")
        finite(self.orientation, "start.polygon.orientation_deg")
        finite(self.centroid[0], "start.polygon.centroid[0]")
        finite(self.centroid[1], "start.polygon.centroid[1]")
        if self.theta is not None:
            positive(self.theta, "start.polygon.theta_deg")
        s_x, s_y = self.shaping_radii
        with np.errstate(over="ignore", invalid="ignore"):
            ok = (
                math.isfinite(s_x) and math.isfinite(s_y) and s_x > 0.0 and s_y > 0.0
                and math.isfinite(s_x / s_y)
                and bool(np.isfinite(neighbour_distances(self.positions())).all())
            )  # fmt: skip
        if not ok:
            raise InvalidInputError(
                "start.polygon.elongation",
                f"shaping radii (r*e, r/e) = ({s_x:g}, {s_y:g}) m overflow or underflow "
                "(the positions or their distances are not finite); choose e nearer 1",
            )

    @property
    def angular_separation(self) -> float:
        """theta (rad)."""
        return self.theta if self.theta is not None else 2.0 * math.pi / self.n

    @property
    def shaping_radii(self) -> tuple[float, float]:
        """(s_x, s_y) = (r*e, r/e) in metres."""
        return self.radius * self.elongation, self.radius / self.elongation

    @property
    def axis_ratio(self) -> float:
        """s_x / s_y, which equals e**2."""
        s_x, s_y = self.shaping_radii
        return s_x / s_y

    @property
    def is_regular(self) -> bool:
        s_x, s_y = self.shaping_radii
        return math.isclose(s_x, s_y, rel_tol=1e-12)

    def angles(self) -> FloatArray:
        """Robot angles a_i = phi + i*theta (rad), shape (n,)."""
        return self.orientation + np.arange(self.n) * self.angular_separation

    def positions(self) -> FloatArray:
        """Robot positions, shape (n, 2) metres."""
        s_x, s_y = self.shaping_radii
        return ellipse_positions(self.angles(), s_x, s_y, self.centroid)

    def secondary(self) -> dict[str, object]:
        """Secondary primitives: shaping radii, axis ratio and neighbour distances d_i (m)."""
        s_x, s_y = self.shaping_radii
        return {
            "shaping_radii": [s_x, s_y],
            "axis_ratio": self.axis_ratio,
            "angular_separation": self.angular_separation,
            "neighbour_distances": neighbour_distances(self.positions()).tolist(),
            "regular": self.is_regular,
        }


def ellipse_positions(
    angles: FloatArray, s_x: float, s_y: float, centroid: tuple[float, float] = (0.0, 0.0)
) -> FloatArray:
    """``(h + s_x*cos(a), k + s_y*sin(a))`` for each angle; shape (len(angles), 2)."""
    return np.column_stack([centroid[0] + s_x * np.cos(angles), centroid[1] + s_y * np.sin(angles)])


def neighbour_distances(points: FloatArray) -> FloatArray:
    """d_i = |p_{i+1} - p_i| around the closed polygon, shape (N,)."""
    return np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1)
