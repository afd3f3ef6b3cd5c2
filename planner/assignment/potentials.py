"""Dual prices that prove a matching optimal on a sparse graph (LP duality for assignment).

A perfect matching ``m`` is optimal on a graph exactly when goal prices ``v`` exist with
``c_ij - v_j >= c_i,m(i) - v_m(i)`` on every edge: each robot's own goal is its cheapest after
prices. These are difference constraints ``v_j <= v_m(i) + (c_ij - c_i,m(i))``, solved by
Bellman-Ford label correcting (vectorised, Jacobi passes); a negative cycle (the matching is not
optimal) shows up as no convergence within the pass limit. A warm start from earlier prices
converges in a few passes when only a few constraints changed.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner.assignment.graph import Graph


def goal_prices(
    graph: Graph, match: NDArray[np.intp], start: NDArray[np.float64], tol: float
) -> NDArray[np.float64] | None:
    """Prices ``v`` (n,) with ``c_ij - v_j >= c_i,match(i) - v_match(i) - tol`` on every edge of
    ``graph``, from the labels ``start``; None when they do not settle within n + 1 passes."""
    own = np.empty(graph.n)
    mine = graph.cols == match[graph.rows]
    own[graph.rows[mine]] = graph.cost[mine]
    src = match[graph.rows]
    weight = graph.cost - own[graph.rows]
    order = np.argsort(graph.cols, kind="stable")
    src, dst, weight = src[order], graph.cols[order], weight[order]
    heads = np.flatnonzero(np.r_[True, dst[1:] != dst[:-1]])
    targets = dst[heads]
    v = start.copy()
    for _ in range(graph.n + 1):
        best = np.minimum.reduceat(v[src] + weight, heads)
        lower = best < v[targets] - tol
        if not lower.any():
            return v
        v[targets[lower]] = best[lower]
    return None
