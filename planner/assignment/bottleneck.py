"""``bottleneck``: minimise the longest distance, then the sum of squares among the assignments
that achieve it; exact, on the sparse graph of the pairs that can matter.

Bounds first: no assignment is shorter than ``L = max(max_i min_j d_ij, max_j min_i d_ij)``
(every robot and every goal needs some partner), and the ``min_sum`` assignment's longest pair
``U`` is achievable. Only the pairs within ``U`` can be used, found by a k-d tree; the longest
distance is then a binary search over their distinct lengths in ``[L, U]`` with the exact
augmenting-path test (:mod:`~planner.assignment.augment`), each probe repairing the last
perfect matching. The sum of squares among the pairs within the limit is a sparse assignment,
proved optimal by goal prices on that (complete) graph. Too many pairs, or a failed proof, and
the dense solvers answer instead.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from planner._types import FloatArray
from planner.assignment.augment import maximise_matching
from planner.assignment.dense import LIMIT_SLACK, bottleneck_dense
from planner.assignment.graph import Graph, graph_of, pair_keys, solve_sparse
from planner.assignment.min_sum import assign_min_sum
from planner.assignment.normalise import normalise
from planner.assignment.potentials import goal_prices

MAX_PAIRS_PER_ROBOT = 400  # beyond this the pair graph is no longer sparse: dense solvers
DENSE_BELOW = 100  # the dense solvers are faster than the sparse machinery below this size
NEIGHBOURS = 14  # pairs per robot added to the subgraph per round
MAX_ROUNDS = 6  # subgraph growth rounds, the last on all pairs
TOL = 1e-12  # certificate tolerance per pair, relative to the largest squared distance


def _lower_bound(s_tree: cKDTree, g_tree: cKDTree) -> float:
    """Every robot and every goal needs a partner: the farthest nearest neighbour either way."""
    return max(float(g_tree.query(s_tree.data)[0].max()), float(s_tree.query(g_tree.data)[0].max()))


def _least_limit(
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    pairs: Graph,
    low: float,
    seed: NDArray[np.intp],
) -> tuple[float, NDArray[np.intp]]:
    """The least distinct pair length admitting a perfect matching, and one such matching.

    ``pairs`` (cost: the length) is sorted by length and holds every pair within the seed
    matching's longest, so the last length is feasible; the candidates are the lengths from
    ``low`` on, and each probe starts from the best matching so far without its pairs longer
    than the probe."""
    n = len(s)
    values = np.unique(pairs.cost[pairs.cost >= low])
    lo, hi, best = 0, len(values) - 1, seed
    while lo < hi:
        mid = (lo + hi) // 2
        count = int(np.searchsorted(pairs.cost, values[mid], side="right"))
        goal_of = best.copy()
        goal_of[np.linalg.norm(s - g[best], axis=1) > values[mid]] = -1
        if maximise_matching(n, pairs.rows[:count], pairs.cols[:count], goal_of):
            hi, best = mid, goal_of
        else:
            lo = mid + 1
    return float(values[lo]), best


def _pairs_within(s_tree: cKDTree, g_tree: cKDTree, limit: float) -> Graph | None:
    """Every pair within ``limit`` sorted by length (the cost), or None when there are too
    many for a sparse graph."""
    n = s_tree.n
    if int(s_tree.count_neighbors(g_tree, limit)) > MAX_PAIRS_PER_ROBOT * n:
        return None
    found = s_tree.sparse_distance_matrix(g_tree, limit, output_type="ndarray")
    order = np.argsort(found["v"], kind="stable")
    rows, cols = found["i"][order].astype(np.intp), found["j"][order].astype(np.intp)
    return Graph(n, rows, cols, found["v"][order].astype(np.float64))


def _first_per_robot(pairs: Graph, score: NDArray[np.float64], k: int) -> NDArray[np.int64]:
    """Keys of each robot's ``k`` pairs of least ``score``."""
    order = np.lexsort((score, pairs.rows))
    rows = pairs.rows[order]
    rank = np.arange(len(rows)) - np.searchsorted(rows, rows)
    pick = order[rank < k]
    return pair_keys(pairs.n, pairs.rows[pick], pairs.cols[pick])


def _least_squares_within(
    s: NDArray[np.float64], g: NDArray[np.float64], pairs: Graph, feasible: NDArray[np.intp]
) -> NDArray[np.intp] | None:
    """The least sum of squares over perfect matchings on ``pairs`` (which contain
    ``feasible``), proved optimal by goal prices checked on every pair; None when not proved.

    On normalised coordinates (same minimisers, see ``min_sum``) and, like ``min_sum``, on a
    growing subgraph: each robot's cheapest pairs first, then the pairs that break the
    certificate, checked explicitly over the whole pair list; the last round takes them all."""
    n = len(s)
    s, g = normalise(s), normalise(g)
    sq = np.sum((s[pairs.rows] - g[pairs.cols]) ** 2, axis=1)
    tol = TOL * max(1.0, float(sq.max()))
    keys = np.union1d(_first_per_robot(pairs, sq, NEIGHBOURS), pair_keys(n, np.arange(n), feasible))
    prices = np.zeros(n)
    for rnd in range(MAX_ROUNDS):
        if rnd == MAX_ROUNDS - 1:
            keys = np.sort(pair_keys(n, pairs.rows, pairs.cols))
        r, c = keys // n, keys % n
        graph = graph_of(n, keys, np.sum((s[r] - g[c]) ** 2, axis=1))
        match = solve_sparse(graph)
        found = None if match is None else goal_prices(graph, match, prices, tol)
        if match is None or found is None:
            return None
        prices = found
        own = np.sum((s - g[match]) ** 2, axis=1) - prices[match]
        reduced = sq - prices[pairs.cols] - own[pairs.rows]
        if reduced.min() >= -tol:
            return match
        keys = np.union1d(keys, _first_per_robot(pairs, reduced, NEIGHBOURS))
    return None


def sparse_bottleneck(s: NDArray[np.float64], g: NDArray[np.float64]) -> NDArray[np.intp] | None:
    """The bottleneck assignment on sparse graphs, or None (then use the dense solvers)."""
    seed = assign_min_sum(s, g)
    upper = float(np.linalg.norm(s - g[seed], axis=1).max())
    s_tree, g_tree = cKDTree(s), cKDTree(g)
    pairs = _pairs_within(s_tree, g_tree, upper * (1 + LIMIT_SLACK))
    if pairs is None:
        return None
    limit, feasible = _least_limit(s, g, pairs, _lower_bound(s_tree, g_tree), seed)
    count = int(np.searchsorted(pairs.cost, limit * (1 + LIMIT_SLACK), side="right"))
    within = Graph(len(s), pairs.rows[:count], pairs.cols[:count], pairs.cost[:count])
    return _least_squares_within(s, g, within, feasible)


def assign_bottleneck(starts: FloatArray, goals: FloatArray) -> NDArray[np.intp]:
    """Minimise the longest distance, then the sum of squares among the assignments that
    achieve it; goal index per robot, (N,). Sparse and certified, dense otherwise."""
    s, g = np.asarray(starts, dtype=np.float64), np.asarray(goals, dtype=np.float64)
    if len(s) >= DENSE_BELOW:
        match = sparse_bottleneck(s, g)
        if match is not None:
            return match
    return bottleneck_dense(s, g)
