"""The dense (N x N) solvers: the reference and the fallback of the sparse ones.

Exact up to floating point and quadratic in memory; ``linear_sum_assignment`` is the Hungarian
(LSAP) solver. They are what the sparse solvers fall back to when their certificate fails.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from planner._types import FloatArray

# Pairs within ``limit * (1 + LIMIT_SLACK)`` count as within a bottleneck limit ``limit``, so the
# pair that defines the limit is never lost to rounding.
LIMIT_SLACK = 1e-12


def lsap(cost: NDArray[np.float64]) -> NDArray[np.intp]:
    """Column per row of the minimum-cost perfect matching of a square cost matrix, (N,)."""
    rows, cols = linear_sum_assignment(cost)
    out = np.empty(len(cost), dtype=np.intp)
    out[rows] = cols
    return out


def min_sum_dense(starts: FloatArray, goals: FloatArray) -> NDArray[np.intp]:
    """Dense LSAP on the (N, N) squared distances; goal index per robot, (N,)."""
    return lsap(cdist(starts, goals, "sqeuclidean"))


def _has_perfect_matching(mask: NDArray[np.bool_]) -> bool:
    """Whether the allowed pairs ``mask`` (N, N) admit a perfect matching: an assignment of
    cost 1 per forbidden pair has cost zero exactly then."""
    forbidden = ~mask
    cols = lsap(forbidden.astype(np.float64))
    return not bool(forbidden[np.arange(len(mask)), cols].any())


def min_sum_within(dist: NDArray[np.float64], limit: float) -> NDArray[np.intp]:
    """Least sum of squares among the assignments whose pairs are all within ``limit`` (a
    perfect matching within it must exist): pairs beyond it cost more than any such one."""
    allowed = dist <= limit * (1 + LIMIT_SLACK)
    return lsap(np.where(allowed, dist**2, 1e6 * (1.0 + float(dist.max()) ** 2)))


def bottleneck_dense(starts: FloatArray, goals: FloatArray) -> NDArray[np.intp]:
    """Binary search over the sorted distinct distances with a perfect-matching test, then the
    least sum of squares among the pairs within the smallest feasible limit."""
    dist = cdist(starts, goals)
    values = np.unique(dist)
    lo, hi = 0, len(values) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if _has_perfect_matching(dist <= values[mid]):
            hi = mid
        else:
            lo = mid + 1
    return min_sum_within(dist, float(values[lo]))
