"""Elementary transformations (cases 1 and 2): rotation about the centroid or about one robot,
and translation. Angles in radians; positions (N, 2) metres."""

from __future__ import annotations

import numpy as np

from planner._types import FloatArray
from planner.errors import InvalidInputError


def rotation_matrix(angle: float) -> FloatArray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def rotate(points: FloatArray, angle: float, about: FloatArray | None = None) -> FloatArray:
    """Rotate (N, 2) ``points`` by ``angle`` (rad) about ``about`` (2,), default the centroid."""
    centre = points.mean(axis=0) if about is None else np.asarray(about, dtype=float)
    return (points - centre) @ rotation_matrix(angle).T + centre


def rotate_about_robot(points: FloatArray, angle: float, pivot: int) -> FloatArray:
    """Rotate about robot ``pivot``, which stays exactly where it is (case 2)."""
    if not 0 <= pivot < len(points):
        raise InvalidInputError(
            "target.elementary.about", f"robot index {pivot} is not in 0..{len(points) - 1}"
        )
    out = rotate(points, angle, about=points[pivot])
    out[pivot] = points[pivot]
    return out


def translate(points: FloatArray, offset: FloatArray) -> FloatArray:
    """Translate (N, 2) ``points`` by ``offset`` (2,)."""
    return points + np.asarray(offset, dtype=float)
