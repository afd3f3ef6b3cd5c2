"""The robot as an ellipsoid in three dimensions (docs/model.md section 6.1, "Three dimensions").

A robot is an ellipsoid of horizontal radius R and vertical semi-axis H; two of them are apart
when ``(dx^2 + dy^2) / (2R)^2 + dz^2 / (2H)^2 >= 1``. Multiplying every z coordinate by R / H
turns that into ``|d'| >= 2R`` for the scaled offset ``d'``: the ellipsoid metric is the Euclidean
one on scaled coordinates, exactly, and since the scaling is linear a straight segment or a
polynomial stays one. So every separation check (the certificates, the integrator, the planners'
own pair tests) measures :func:`metric_points` of the positions against 2R, unchanged, while
speeds and accelerations stay on the true coordinates. Planar points (two columns) are returned
as they are: a 2D plan is measured exactly as before.
"""

from __future__ import annotations

from planner._types import FloatArray

#: Coordinates per point that carry a vertical axis (the last one).
SPATIAL = 3


def vertical_scale(radius: float, height: float) -> float:
    """The factor R / H applied to z so the ellipsoid metric becomes Euclidean."""
    return float(radius) / float(height)


def metric_points(points: FloatArray, radius: float, height: float) -> FloatArray:
    """``points`` (..., 3) with z times R / H (a copy); planar points (..., 2) themselves."""
    if points.shape[-1] != SPATIAL:
        return points
    out = points.astype(float, copy=True)
    out[..., 2] *= vertical_scale(radius, height)
    return out


def metric_axes(coefficients: FloatArray, radius: float, height: float) -> FloatArray:
    """Polynomial coefficients (..., 3, d+1) (one row per axis) with the z row times R / H (a
    copy); planar ones (..., 2, d+1) themselves. The scaled polynomial is the scaled curve."""
    if coefficients.shape[-2] != SPATIAL:
        return coefficients
    out = coefficients.astype(float, copy=True)
    out[..., 2, :] *= vertical_scale(radius, height)
    return out


def error_gain(radius: float, height: float, dim: int) -> float:
    """How much the scaling can stretch a true displacement: ``|S e| <= gain |e|`` with ``S =
    diag(1, 1, R / H)``, so a tracking error of ``e`` m moves a scaled distance by at most
    ``gain * e``: ``max(1, R / H)`` in 3D, 1 in the plane."""
    if dim != SPATIAL:
        return 1.0
    return max(1.0, vertical_scale(radius, height))


__all__ = ["SPATIAL", "error_gain", "metric_axes", "metric_points", "vertical_scale"]
