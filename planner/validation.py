"""Input checks shared by every entry point of the core; each raises InvalidInputError naming
the field."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from planner._types import FloatArray
from planner.errors import InvalidInputError
from planner.geometry import pair_indices
from planner.roundoff import coordinate_scale, separation_floor

#: Largest swarm the core accepts; the service may configure a smaller limit.
MAX_ROBOTS = 5000


def as_points(
    value: ArrayLike, field: str, *, min_count: int = 2, dims: tuple[int, ...] = (2,)
) -> FloatArray:
    """Return ``value`` as a finite float array of shape (N, D), D in ``dims``, N >=
    ``min_count``."""
    try:
        points = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(field, f"not an array of numbers ({exc})") from None
    if points.ndim != 2 or points.shape[1] not in dims:
        want = " or ".join(f"(N, {d})" for d in dims)
        raise InvalidInputError(field, f"must have shape {want}, got {points.shape}")
    if points.shape[0] < min_count:
        raise InvalidInputError(field, f"needs at least {min_count} robots, got {points.shape[0]}")
    if points.shape[0] > MAX_ROBOTS:
        raise InvalidInputError(field, f"at most {MAX_ROBOTS} robots, got {points.shape[0]}")
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise InvalidInputError(f"{field}[{int(np.argmax(bad))}]", "coordinates must be finite")
    return points


def positive(value: float, field: str) -> float:
    """Return ``value`` as a float if it is finite and > 0."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(field, f"must be a number, got {value!r}") from None
    if not math.isfinite(x) or x <= 0.0:
        raise InvalidInputError(field, f"must be finite and > 0, got {value!r}")
    return x


def finite(value: float, field: str) -> float:
    """Return ``value`` as a float if it is finite."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(field, f"must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise InvalidInputError(field, f"must be finite, got {value!r}")
    return x


#: Points up to which :func:`closest_pair` compares every pair directly (no k-d tree).
DENSE_POINTS = 64


def closest_pair(points: FloatArray) -> tuple[float, int, int]:
    """Smallest pairwise distance of (N, D) points and the pair (i, j), i < j, that has it."""
    if len(points) <= DENSE_POINTS:
        rows, cols = pair_indices(len(points))
        diff = points[rows] - points[cols]
        d = np.hypot(*diff.T) if points.shape[1] == 2 else np.linalg.norm(diff, axis=1)
        m = int(np.argmin(d))
        return float(d[m]), int(rows[m]), int(cols[m])
    tree = cKDTree(points)
    dist, idx = tree.query(points, k=2)
    i = int(np.argmin(dist[:, 1]))
    # With duplicate points the query may list the point itself second.
    j = int(idx[i, 1]) if int(idx[i, 1]) != i else int(idx[i, 0])
    return float(dist[i, 1]), min(i, j), max(i, j)


#: Row-pairs up to which :func:`smallest_distance` measures every pair at once.
DENSE_ROW_PAIRS = 200_000


def smallest_distance(rows: FloatArray) -> float:
    """Smallest pairwise distance within any row of ``rows`` (K, N, 2), N >= 2: all pairs at
    once for small swarms, else a k-d tree per row."""
    k, n = rows.shape[:2]
    if k * n * (n - 1) // 2 <= DENSE_ROW_PAIRS:
        i, j = pair_indices(n)
        return float(np.sqrt(np.min(np.sum((rows[:, i] - rows[:, j]) ** 2, axis=2))))
    return min(closest_pair(row)[0] for row in rows)


def check_separation(points: FloatArray, radius: float, field: str, margin: float = 0.0) -> None:
    """Raise unless every pair of (N, D) ``points`` is at least ``2 * radius`` apart, to the
    round-off the certificate allows (:func:`planner.roundoff.separation_floor`). ``radius`` is
    the planning radius; ``margin`` (m), the part of it that is ``robot.margin``, is named in
    the error when there is one (what the user can lower). In 3D pass the points in the
    ellipsoid metric (``RobotLimits.metric``)."""
    d, i, j = closest_pair(points)
    if d < separation_floor(radius, coordinate_scale(points, radius=radius)):
        if margin > 0.0:
            bound = (
                f"closer than 2 (R + robot.margin) = 2 ({radius - margin:.6g} + {margin:.6g}) = "
                f"{2 * radius:.6g} m: robot.margin at most {max(0.0, d / 2 - radius + margin):.4g}"
                " m fits"
            )
        else:
            bound = f"closer than 2R = {2 * radius:.6g} m"
        metric = " in the ellipsoid metric (z times R / H)" if points.shape[1] == 3 else ""
        raise InvalidInputError(field, f"robots {i} and {j} are {d:.6g} m apart{metric}, {bound}")
