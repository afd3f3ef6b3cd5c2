"""``min_sum``: the assignment of least sum of squared distances, exact and certified.

Solved on a sparse graph of candidate pairs, grown until an LP-duality certificate over ALL
pairs holds (:func:`certified_min_sum`); the dense solver is the fallback whenever it does not.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from planner._types import FloatArray
from planner.assignment.dense import min_sum_dense
from planner.assignment.graph import Graph, graph_of, pair_keys, solve_sparse
from planner.assignment.lifted import cheapest_goals
from planner.assignment.normalise import normalise
from planner.assignment.potentials import goal_prices

NEIGHBOURS = 14  # candidate goals per robot and per query
MAX_ROUNDS = 12  # graph growth rounds before the dense fallback
MAX_EDGES_PER_ROBOT = 64  # beyond this the graph is no longer sparse: dense fallback
DENSE_BELOW = 100  # the dense solver is faster than the sparse machinery below this size
TOL = 1e-12  # certificate tolerance per pair, relative to the largest candidate cost


def _axis_matching(starts: NDArray[np.float64], goals: NDArray[np.float64]) -> NDArray[np.intp]:
    """A perfect matching by rank along the principal axis of all points: it keeps every
    candidate graph feasible and is the optimum's shape when the goals lie on a line."""
    pts = np.vstack([starts, goals])
    _, _, vt = np.linalg.svd(pts - pts.mean(axis=0), full_matrices=False)
    out = np.empty(len(starts), dtype=np.intp)
    out[np.argsort(starts @ vt[0], kind="stable")] = np.argsort(goals @ vt[0], kind="stable")
    return out


def _sq_cost(s: NDArray[np.float64], g: NDArray[np.float64], keys: NDArray[np.int64]) -> Graph:
    """The graph of the pair ``keys`` (unique, sorted) with squared-distance costs."""
    n = len(s)
    r, c = keys // n, keys % n
    return graph_of(n, keys, np.sum((s[r] - g[c]) ** 2, axis=1))


def _pairs(rows: NDArray[np.intp], cols: NDArray[np.intp], n: int) -> NDArray[np.int64]:
    """Pair keys of the robots ``rows`` and goals ``cols`` (same shapes), flattened."""
    return pair_keys(n, rows.ravel(), cols.ravel())


def certify(
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    graph: Graph,
    match: NDArray[np.intp],
    prices: NDArray[np.float64],
    tol: float,
) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.intp]]:
    """Which robots break the certificate, and every robot's cheapest goals after prices.

    Robot i is fine when no goal is cheaper after prices than its own by more than ``tol``:
    ``|s_i - g_j|^2 - v_j >= |s_i - g_m(i)|^2 - v_m(i) - tol`` for all j (over all pairs)."""
    own = np.empty(graph.n)
    mine = graph.cols == match[graph.rows]
    own[graph.rows[mine]] = graph.cost[mine]
    u = own - prices[match]
    values, idx = cheapest_goals(s, g, prices, NEIGHBOURS)
    return values[:, 0] < u - tol, values, idx


def certified_min_sum(
    starts: NDArray[np.float64], goals: NDArray[np.float64]
) -> NDArray[np.intp] | None:
    """An optimal assignment with its certificate checked, or None (then use the dense solver).

    Candidates: each robot's nearest goals, a principal-axis matching (so a perfect matching
    exists), then the goals nearest to each robot's first sparse match. Each round solves the
    sparse problem exactly, computes goal prices ``v`` proving it optimal on the graph, and
    checks over all pairs that no robot prefers another goal after prices; the robots that do
    get their cheapest goals after prices as new candidates. When the check passes, every
    perfect matching ``m'`` costs ``sum_i c_i,m'(i) >= sum_i (u_i + v_m'(i) - tol) =
    cost(m) - n tol``: the returned matching is optimal to within ``n tol``."""
    n = len(starts)
    k = min(NEIGHBOURS, n)
    tree = cKDTree(goals)
    near = tree.query(starts, k=k)[1].reshape(n, k)
    robots = np.repeat(np.arange(n), k)
    keys = np.union1d(
        _pairs(robots, near, n), _pairs(np.arange(n), _axis_matching(starts, goals), n)
    )
    first = solve_sparse(_sq_cost(starts, goals, keys))
    if first is None:
        return None
    keys = np.union1d(keys, _pairs(robots, tree.query(goals[first], k=k)[1], n))
    prices = np.zeros(n)
    for _ in range(MAX_ROUNDS):
        graph = _sq_cost(starts, goals, keys)
        tol = TOL * max(1.0, float(graph.cost.max()))
        match = solve_sparse(graph)
        if match is None:
            return None
        found = goal_prices(graph, match, prices, tol)
        if found is None:
            return None
        prices = found
        broken, _, idx = certify(starts, goals, graph, match, prices, tol)
        if not broken.any():
            return match
        bad = np.flatnonzero(broken)
        keys = np.union1d(keys, _pairs(np.repeat(bad, idx.shape[1]), idx[bad], n))
        if len(keys) > MAX_EDGES_PER_ROBOT * n:
            return None
    return None


def assign_min_sum(starts: FloatArray, goals: FloatArray) -> NDArray[np.intp]:
    """Minimise the sum of squared distances; returns goal index per robot, shape (N,).

    On normalised coordinates (:mod:`planner.assignment.normalise`, same minimisers): the
    certified sparse solver, and the dense Hungarian solver when it cannot certify its answer
    or the problem is small."""
    s, g = normalise(starts), normalise(goals)
    if len(s) >= DENSE_BELOW:
        match = certified_min_sum(s, g)
        if match is not None:
            return match
    return min_sum_dense(s, g)
