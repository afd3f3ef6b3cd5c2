"""Which robot takes which goal (docs/model.md section 5): ``keep``, ``min_sum`` (the assignment
problem on squared distances; with synchronised straight lines this is CAPT) and ``bottleneck``
(minimise the longest distance, then the sum of squares among those).

Both optimising assignments are exact and dense (N x N); ``min_sum`` works on normalised
coordinates, which keeps the optimum and makes the solver much faster on far or rescaled goals.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from planner._types import FloatArray
from planner.errors import InvalidInputError

AssignmentName = Literal["keep", "min_sum", "bottleneck"]
Assigner = Callable[[FloatArray, FloatArray], NDArray[np.intp]]


def assign_keep(starts: FloatArray, goals: FloatArray) -> NDArray[np.intp]:
    """Robot i takes goal i."""
    return np.arange(len(starts))


def _min_sum_dense(starts: FloatArray, goals: FloatArray) -> NDArray[np.intp]:
    """Dense Hungarian (LSAP) on the (N, N) squared distances; goal index per robot, (N,)."""
    cost = cdist(starts, goals, "sqeuclidean")
    rows, cols = linear_sum_assignment(cost)
    out = np.empty(len(starts), dtype=np.intp)
    out[rows] = cols
    return out


def _normalise(points: FloatArray) -> NDArray[np.float64]:
    """Centred at the centroid and scaled to unit RMS radius (a single point stays at 0)."""
    p = np.asarray(points, dtype=np.float64)
    p = p - p.mean(axis=0)
    rms = float(np.sqrt(np.mean(np.sum(p * p, axis=1))))
    return p / rms if rms > 0 else p


def assign_min_sum(starts: FloatArray, goals: FloatArray) -> NDArray[np.intp]:
    """Minimise the sum of squared distances; returns goal index per robot, shape (N,).

    Exact: the dense Hungarian solver (LSAP), on normalised coordinates (each point set centred
    and scaled to unit RMS radius). Over perfect matchings
    ``sum |s_i - g_m(i)|^2 = const - 2 sum s_i . g_m(i)``, so translating or scaling either set
    changes the cost by a constant and a positive factor only and the minimisers are the same;
    the solver is several times faster when goals lie far from the starts or at another scale
    (a circle to a distant line), because the costs then no longer share one dominant term."""
    return _min_sum_dense(_normalise(starts), _normalise(goals))


def _has_perfect_matching(mask: NDArray[np.bool_]) -> bool:
    """Whether the bipartite graph of allowed pairs ``mask`` (N, N) has a perfect matching.

    Solved as an assignment of cost 1 per forbidden pair (zero cost <=> perfect matching): the
    LSAP solver's time barely depends on the threshold, where Hopcroft-Karp slows down sharply
    near the critical one that a bottleneck search keeps probing."""
    forbidden = ~mask
    rows, cols = linear_sum_assignment(forbidden.astype(np.float64))
    return not bool(forbidden[rows, cols].any())


def assign_bottleneck(starts: FloatArray, goals: FloatArray) -> NDArray[np.intp]:
    """Minimise the longest distance (binary search over the sorted distances with a bipartite
    matching test), then the sum of squares among assignments that achieve it."""
    dist = cdist(starts, goals)
    values = np.unique(dist)
    lo, hi = 0, len(values) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if _has_perfect_matching(dist <= values[mid]):
            hi = mid
        else:
            lo = mid + 1
    limit = values[lo] * (1 + 1e-12)
    cost = np.where(dist <= limit, dist**2, 1e6 * (1.0 + dist.max() ** 2))
    rows, cols = linear_sum_assignment(cost)
    out = np.empty(len(starts), dtype=np.intp)
    out[rows] = cols
    return out


ASSIGNERS: dict[str, Assigner] = {
    "keep": assign_keep,
    "min_sum": assign_min_sum,
    "bottleneck": assign_bottleneck,
}


def assign_goals(starts: FloatArray, goals: FloatArray, method: str) -> NDArray[np.intp]:
    """Goal index for each robot, shape (N,): robot i goes to ``goals[result[i]]``."""
    if method not in ASSIGNERS:
        raise InvalidInputError(
            "planner.assignment",
            f"unknown assignment {method!r}; choose one of {sorted(ASSIGNERS)}",
        )
    if len(starts) != len(goals):
        raise InvalidInputError("target", f"{len(goals)} goals for {len(starts)} robots")
    return ASSIGNERS[method](starts, goals)
