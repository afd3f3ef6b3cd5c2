"""``bottleneck``: minimise the longest distance, then the sum of squares among the assignments
that achieve it; exact and certified at run time, without the N x N pair list.

Phase 1, the longest distance ``b*``. A sparse candidate graph ``E`` (each robot's nearest goals,
each goal's nearest robots, a principal-axis perfect matching) gives by binary search over its
distinct lengths, with the exact augmenting-path test (:mod:`~planner.assignment.augment`), the
least limit ``b_E`` at which ``E`` has a perfect matching. ``b_E`` is achievable, so
``b* <= b_E``; it is proved optimal over ALL pairs when ``b_E`` equals the lower bound
``L = max(max_i min_j d_ij, max_j min_i d_ij)``, or when the pairs shorter than ``b_E`` admit no
perfect matching. That is decided exactly on the complete graph (:func:`augment_full`):
augmenting-path searches whose neighbours are k-d tree ball queries, from both sides at once,
starting from a maximum matching of ``E`` below ``b_E``. A search that exhausts either side
without reaching a free vertex proves the matching maximum (Berge); if the searches instead
complete a perfect matching below ``b_E``, its pairs join ``E`` and phase 1 repeats.

Phase 2, the least sum of squares among the assignments within ``b*``: a sparse assignment on a
growing subgraph of the allowed pairs (length within ``b*``), proved optimal by goal prices whose
condition is checked over EVERY allowed pair by the lifted k-d tree query
(:mod:`~planner.assignment.lifted`), skipping the forbidden pairs. Any failed proof, too much
work, or too many rounds, and the dense solvers answer instead.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from planner._types import FloatArray
from planner.assignment.augment import maximise_matching
from planner.assignment.dense import LIMIT_SLACK, bottleneck_dense
from planner.assignment.graph import Graph, graph_of, pair_keys, solve_sparse
from planner.assignment.min_sum import _axis_matching
from planner.assignment.normalise import normalise
from planner.assignment.potentials import goal_prices

DENSE_BELOW = 100  # the dense solvers are faster than the sparse machinery below this size
NEIGHBOURS = 14  # candidate pairs per robot (and per goal) and per query
MAX_ROUNDS = 12  # phase 1 repeats / phase 2 growth rounds before the dense fallback
MAX_DEPTH = 512  # deepest lifted query per robot in phase 2 before the dense fallback
MAX_PAIRS_PER_ROBOT = 64  # all pairs within the seed's longest are listed when at most this many
REPAIR = 1.5  # the seed's pairs beyond this many lower bounds are first re-routed if possible
MAX_WORK_PER_ROBOT = 2000  # ball-query results per robot in one complete-graph search
TOL = 1e-12  # certificate tolerance per pair, relative to the largest squared distance
_BALL = 1e-9  # ball queries use a slightly larger radius; exact lengths then decide


def _lengths(
    s: NDArray[np.float64], g: NDArray[np.float64], rows: NDArray[np.intp], cols: NDArray[np.intp]
) -> NDArray[np.float64]:
    """Pair lengths, always by this one formula, so every comparison sees the same numbers."""
    return np.sqrt(np.sum((s[rows] - g[cols]) ** 2, axis=1))


class _Budget:
    """Ball-query results allowed for the complete-graph searches of one call."""

    def __init__(self, total: int) -> None:
        self.left = total

    def spend(self, count: int) -> bool:
        self.left -= count
        return self.left >= 0


def _ball(
    tree: cKDTree,
    centres: NDArray[np.float64],
    pts: NDArray[np.float64],
    radius: float,
    budget: _Budget,
) -> tuple[NDArray[np.intp], NDArray[np.intp]] | None:
    """Pairs (centre index, point index) with exact length below ``radius``; None when over
    budget."""
    hits = tree.query_ball_point(centres, radius * (1 + _BALL), return_sorted=False)
    sizes = np.fromiter((len(h) for h in hits), dtype=np.intp, count=len(hits))
    if not budget.spend(int(sizes.sum())):
        return None
    if sizes.sum() == 0:
        return np.empty(0, np.intp), np.empty(0, np.intp)
    who = np.repeat(np.arange(len(centres)), sizes)
    what = np.concatenate([np.asarray(h, dtype=np.intp) for h in hits if h])
    keep = np.sqrt(np.sum((centres[who] - pts[what]) ** 2, axis=1)) < radius
    return who[keep], what[keep]


def _augment_once(
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    s_tree: cKDTree,
    g_tree: cKDTree,
    t: float,
    goal_of: NDArray[np.intp],
    budget: _Budget,
) -> bool | None:
    """One augmenting path on the complete graph of the pairs shorter than ``t``, applied to
    ``goal_of`` in place: True if found, False if none exists (the matching is maximum), None
    when over budget.

    Two alternating breadth-first searches: from the free robots (robot -> goals in its ball
    -> their owners) and from the free goals (goal -> robots in its ball -> their goals); the
    side with the smaller frontier grows. A side that runs out without reaching a free vertex of
    the other side or the other search has explored every alternating path from its free
    vertices: no augmenting path exists."""
    n = len(s)
    owner = np.full(n, -1, dtype=np.intp)
    held = np.flatnonzero(goal_of >= 0)
    owner[goal_of[held]] = held
    # robot side: parent robot of each reached robot (-2 unreached, -1 a free root)
    parent = np.full(n, -2, dtype=np.intp)
    r_front = np.flatnonzero(goal_of < 0)
    parent[r_front] = -1
    seen_rg = np.zeros(n, dtype=bool)  # goals reached by the robot side
    # goal side: for each reached robot, the goal it moves to (-1 unreached)
    nxt = np.full(n, -1, dtype=np.intp)
    g_front = np.flatnonzero(owner < 0)
    seen_gg = np.zeros(n, dtype=bool)
    seen_gg[g_front] = True

    while len(r_front) and len(g_front):
        if len(r_front) <= len(g_front):
            found = _ball(g_tree, s[r_front], g, t, budget)
            if found is None:
                return None
            who, goals = found
            robots = r_front[who]
            fresh = ~seen_rg[goals]
            robots, goals = robots[fresh], goals[fresh]
            goals, first = np.unique(goals, return_index=True)
            robots = robots[first]
            seen_rg[goals] = True
            # a free goal, or a goal whose owner the goal side reached: a path
            hit = (owner[goals] < 0) | (nxt[owner[goals]] >= 0)
            if hit.any():
                k = int(np.flatnonzero(hit)[0])
                _take(int(robots[k]), int(goals[k]), parent, owner, nxt, goal_of)
                return True
            nexts = owner[goals]
            parent[nexts] = robots
            r_front = nexts
        else:
            found = _ball(s_tree, g[g_front], s, t, budget)
            if found is None:
                return None
            who, robots = found
            goals = g_front[who]
            fresh = nxt[robots] < 0
            robots, goals = robots[fresh], goals[fresh]
            robots, first = np.unique(robots, return_index=True)
            goals = goals[first]
            nxt[robots] = goals
            hit = parent[robots] != -2
            if hit.any():
                r = int(robots[np.flatnonzero(hit)[0]])
                _take(r, int(nxt[r]), parent, owner, nxt, goal_of)
                return True
            mine = goal_of[robots]
            mine = mine[~seen_gg[mine]]
            seen_gg[mine] = True
            g_front = mine
    return False


def _take(
    r: int,
    j: int,
    parent: NDArray[np.intp],
    owner: NDArray[np.intp],
    nxt: NDArray[np.intp],
    goal_of: NDArray[np.intp],
) -> None:
    """Augment along the path through robot ``r`` (reached from a free robot by ``parent``),
    which takes goal ``j`` (free, or owned by a robot the goal side reached, which moves on
    along ``nxt``)."""
    moves = []
    x, goal = r, j
    while True:
        moves.append((x, goal))
        if parent[x] < 0:
            break
        goal, x = int(goal_of[x]), int(parent[x])
    y = int(owner[j])
    while y >= 0:
        moves.append((y, int(nxt[y])))
        y = int(owner[nxt[y]])
    for robot, gl in moves:
        goal_of[robot] = gl


def augment_full(
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    trees: tuple[cKDTree, cKDTree],
    t: float,
    goal_of: NDArray[np.intp],
    budget: _Budget,
) -> bool | None:
    """Grow ``goal_of`` in place to a maximum matching of the complete graph of the pairs
    shorter than ``t``: True when it is perfect, False when it is maximum but not perfect (the
    proof that no assignment has all its pairs shorter than ``t``), None when over budget."""
    while (goal_of < 0).any():
        found = _augment_once(s, g, trees[0], trees[1], t, goal_of, budget)
        if not found:
            return found
    return True


def _lower_bound(
    s: NDArray[np.float64], g: NDArray[np.float64], trees: tuple[cKDTree, cKDTree]
) -> float:
    """Every robot and every goal needs a partner: the farthest nearest neighbour either way."""
    n = len(s)
    to_goal = trees[1].query(s)[1].astype(np.intp)
    to_robot = trees[0].query(g)[1].astype(np.intp)
    return max(
        float(_lengths(s, g, np.arange(n), to_goal).max()),
        float(_lengths(s, g, to_robot, np.arange(n)).max()),
    )


def _candidates(
    s: NDArray[np.float64], g: NDArray[np.float64], trees: tuple[cKDTree, cKDTree]
) -> tuple[NDArray[np.int64], NDArray[np.intp]]:
    """Candidate pair keys (each robot's and each goal's nearest, and a principal-axis perfect
    matching, so the graph has one) and that matching."""
    n = len(s)
    k = min(NEIGHBOURS, n)
    near_g = trees[1].query(s, k=k)[1].reshape(n, k)
    near_s = trees[0].query(g, k=k)[1].reshape(n, k)
    axis = _axis_matching(s, g)
    robots = np.repeat(np.arange(n), k)
    keys = np.concatenate(
        [
            pair_keys(n, robots, near_g.ravel()),
            pair_keys(n, near_s.ravel(), robots),
            pair_keys(n, np.arange(n), axis),
        ]
    )
    return np.unique(keys), axis


def _by_length(s: NDArray[np.float64], g: NDArray[np.float64], keys: NDArray[np.int64]) -> Graph:
    """The pairs ``keys`` sorted by length (the cost)."""
    n = len(s)
    rows, cols = (keys // n).astype(np.intp), (keys % n).astype(np.intp)
    length = _lengths(s, g, rows, cols)
    order = np.argsort(length, kind="stable")
    return Graph(n, rows[order], cols[order], length[order])


def _without_beyond(
    s: NDArray[np.float64], g: NDArray[np.float64], match: NDArray[np.intp], t: float, strict: bool
) -> NDArray[np.intp]:
    """``match`` without its pairs longer than ``t`` (or not shorter, when ``strict``)."""
    out = match.copy()
    length = _lengths(s, g, np.arange(len(s)), match)
    out[length >= t if strict else length > t] = -1
    return out


def _least_limit(
    s: NDArray[np.float64], g: NDArray[np.float64], pairs: Graph, low: float, seed: NDArray[np.intp]
) -> tuple[float, NDArray[np.intp]]:
    """The least distinct pair length of ``pairs`` admitting a perfect matching on them, and one
    such matching.

    ``pairs`` (cost: the length) is sorted by length and contains the perfect matching ``seed``,
    so its longest pair is feasible; the candidates are the lengths from ``low`` on (up to the
    seed's longest), and each probe starts from the best matching so far without its pairs
    longer than the probe."""
    n = len(s)
    top = float(_lengths(s, g, np.arange(n), seed).max())
    span = pairs.cost[(pairs.cost >= low * (1 - LIMIT_SLACK)) & (pairs.cost <= top)]
    values = np.unique(np.r_[span, top])
    lo, hi, best = 0, len(values) - 1, seed
    while lo < hi:
        mid = (lo + hi) // 2
        count = int(np.searchsorted(pairs.cost, values[mid], side="right"))
        goal_of = _without_beyond(s, g, best, float(values[mid]), strict=False)
        if maximise_matching(n, pairs.rows[:count], pairs.cols[:count], goal_of):
            hi, best = mid, goal_of
        else:
            lo = mid + 1
    return float(values[lo]), best


def _all_within(
    s: NDArray[np.float64], g: NDArray[np.float64], trees: tuple[cKDTree, cKDTree], limit: float
) -> NDArray[np.int64] | None:
    """Keys of every pair within ``limit``, or None when there are too many for a sparse graph."""
    n = len(s)
    radius = limit * (1 + _BALL)
    if int(trees[0].count_neighbors(trees[1], radius)) > MAX_PAIRS_PER_ROBOT * n:
        return None
    found = trees[0].sparse_distance_matrix(trees[1], radius, output_type="ndarray")
    rows, cols = found["i"].astype(np.intp), found["j"].astype(np.intp)
    keep = _lengths(s, g, rows, cols) <= limit
    return np.unique(pair_keys(n, rows[keep], cols[keep]))


def _bottleneck_value(
    s: NDArray[np.float64], g: NDArray[np.float64], trees: tuple[cKDTree, cKDTree]
) -> tuple[float, NDArray[np.intp], NDArray[np.int64], bool] | None:
    """Phase 1: the least longest distance ``b*``, an assignment achieving it, candidate pair
    keys and whether those hold every pair within ``b*``; None when not proved in budget.

    The seed is the least sum of squares on the candidate graph, its pairs beyond
    ``REPAIR * L`` re-routed on the complete graph when possible. When the pairs within its
    longest are few, they are all listed and the binary search over them is the whole answer
    (every assignment within the seed's longest uses only them); otherwise the candidate graph's
    answer is proved (or improved) on the complete graph."""
    n = len(s)
    low = _lower_bound(s, g, trees)
    keys, axis = _candidates(s, g, trees)
    ns, ng = normalise(s), normalise(g)
    first = solve_sparse(graph_of(n, keys, np.sum((ns[keys // n] - ng[keys % n]) ** 2, axis=1)))
    seed = axis if first is None else first
    top = float(_lengths(s, g, np.arange(n), seed).max())
    if top <= low * (1 + LIMIT_SLACK):
        return top, seed, keys, False  # the lower bound is reached
    if REPAIR * low < top:  # the few long pairs forced by the candidates, shortened if possible
        goal_of = _without_beyond(s, g, seed, REPAIR * low, strict=True)
        if augment_full(s, g, trees, REPAIR * low, goal_of, _Budget(MAX_WORK_PER_ROBOT * n)):
            seed = goal_of
    every = _all_within(s, g, trees, float(_lengths(s, g, np.arange(n), seed).max()))
    if every is not None:
        limit, best = _least_limit(s, g, _by_length(s, g, every), low, seed)
        return limit, best, every, True
    budget = _Budget(MAX_WORK_PER_ROBOT * n)
    for _ in range(MAX_ROUNDS):
        pairs = _by_length(s, g, keys)
        limit, best = _least_limit(s, g, pairs, low, seed)
        if limit <= low * (1 + LIMIT_SLACK):
            return limit, best, keys, False  # the lower bound is reached
        count = int(np.searchsorted(pairs.cost, limit, side="left"))
        goal_of = _without_beyond(s, g, best, limit, strict=True)
        maximise_matching(n, pairs.rows[:count], pairs.cols[:count], goal_of)
        full = augment_full(s, g, trees, limit, goal_of, budget)
        if full is None:
            return None
        if not full:
            return limit, best, keys, False  # no assignment has all pairs shorter than limit
        keys, seed = np.union1d(keys, pair_keys(n, np.arange(n), goal_of)), goal_of
    return None


def _least_squares_within(
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    trees: tuple[cKDTree, cKDTree],
    limit: float,
    keys: NDArray[np.int64],
    feasible: NDArray[np.intp],
    complete: bool,
) -> NDArray[np.intp] | None:
    """Phase 2: the least sum of squares over the assignments whose pairs are all within
    ``limit`` (``feasible`` is one), proved optimal over every such pair; None when not proved.

    On normalised coordinates (same minimisers, see ``min_sum``), on a growing graph of allowed
    pairs: the allowed candidates and ``feasible``, then (as in ``min_sum``) the goals near each
    robot's first match. When the allowed candidates are all the allowed pairs, goal prices on
    them are the whole proof. Otherwise each round solves the sparse assignment, computes goal
    prices ``v`` proving it optimal on the graph, and checks over every allowed pair that no
    robot prefers another goal after prices (:func:`_broken_pairs`); the robots that do bring
    new pairs."""
    n = len(s)
    cap = limit * (1 + LIMIT_SLACK)
    ns, ng = normalise(s), normalise(g)

    def allowed(k: NDArray[np.int64]) -> NDArray[np.int64]:
        return k[_lengths(s, g, k // n, k % n) <= cap]

    def sq_graph(k: NDArray[np.int64]) -> Graph:
        return graph_of(n, k, np.sum((ns[k // n] - ng[k % n]) ** 2, axis=1))

    keys = np.union1d(allowed(keys), pair_keys(n, np.arange(n), feasible))
    first = solve_sparse(sq_graph(keys))
    if first is None:
        return None
    if complete:  # ``keys`` are all the allowed pairs: the prices on them are the proof
        graph = sq_graph(keys)
        tol = TOL * max(1.0, float(graph.cost.max()))
        return None if goal_prices(graph, first, np.zeros(n), tol) is None else first
    near = trees[1].query(g[first], k=min(NEIGHBOURS, n))[1].reshape(n, -1)
    robots = np.repeat(np.arange(n), near.shape[1])
    keys = np.union1d(keys, allowed(pair_keys(n, robots, near.ravel())))
    prices = np.zeros(n)
    for _ in range(MAX_ROUNDS):
        graph = sq_graph(keys)
        tol = TOL * max(1.0, float(graph.cost.max()))
        match = solve_sparse(graph)
        found = None if match is None else goal_prices(graph, match, prices, tol)
        if match is None or found is None:
            return None
        prices = found
        own = np.sum((ns - ng[match]) ** 2, axis=1) - prices[match]
        broken = _broken_pairs(s, g, ns, ng, prices, own, cap, tol)
        if broken is None:
            return None
        if len(broken) == 0:
            return match
        fresh = np.setdiff1d(broken, keys, assume_unique=True)
        if len(fresh) == 0:
            return None  # what breaks the prices is on the graph already: rounding trouble
        keys = np.union1d(keys, fresh)
    return None


def _broken_pairs(
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    ns: NDArray[np.float64],
    ng: NDArray[np.float64],
    prices: NDArray[np.float64],
    own: NDArray[np.float64],
    cap: float,
    tol: float,
) -> NDArray[np.int64] | None:
    """Keys of allowed pairs (raw length within ``cap``) for the robots that break the prices:
    some allowed goal has ``|s_i - g_j|^2 - v_j < own_i - tol`` (normalised coordinates). Each
    robot's cheapest goals after prices are searched, deeper while they are all forbidden and
    still cheaper than its own; a broken robot gives all its allowed ones. Empty when the
    certificate holds over every allowed pair; None when a robot needs more than ``MAX_DEPTH``
    of them."""
    n = len(s)
    top = float(prices.max())
    tree = cKDTree(np.column_stack([ng, np.sqrt(np.maximum(top - prices, 0.0))]))
    lifted = np.column_stack([ns, np.zeros(n)])
    margin = TOL * (1.0 + abs(top) + float(np.abs(own).max()))
    robots, k, out = np.arange(n), min(NEIGHBOURS, n), []
    while len(robots):
        dist, idx = tree.query(lifted[robots], k=k)
        dist, idx = dist.reshape(len(robots), k), idx.reshape(len(robots), k).astype(np.intp)
        who = np.repeat(robots, k).reshape(len(robots), k)
        allowed = _lengths(s, g, who.ravel(), idx.ravel()).reshape(who.shape) <= cap
        exact = np.sum((ns[who] - ng[idx]) ** 2, axis=2) - prices[idx]
        bad = allowed & (exact < own[who] - tol)
        broken = bad.any(axis=1)
        take = allowed & broken[:, None]
        out.append(pair_keys(n, who[take], idx[take]))
        deeper = ~broken & (dist[:, -1] ** 2 - top < own[robots] - tol + margin)
        if k == n or not deeper.any():
            break
        if k >= MAX_DEPTH:
            return None
        robots, k = robots[deeper], min(4 * k, n)
    return np.unique(np.concatenate(out))


def sparse_bottleneck(s: NDArray[np.float64], g: NDArray[np.float64]) -> NDArray[np.intp] | None:
    """The bottleneck assignment from sparse graphs, or None (then use the dense solvers)."""
    trees = (cKDTree(s), cKDTree(g))
    found = _bottleneck_value(s, g, trees)
    if found is None:
        return None
    limit, feasible, keys, complete = found
    return _least_squares_within(s, g, trees, limit, keys, feasible, complete)


def assign_bottleneck(starts: FloatArray, goals: FloatArray) -> NDArray[np.intp]:
    """Minimise the longest distance, then the sum of squares among the assignments that
    achieve it; goal index per robot, (N,). Sparse and certified, dense otherwise."""
    s, g = np.asarray(starts, dtype=np.float64), np.asarray(goals, dtype=np.float64)
    if len(s) >= DENSE_BELOW:
        match = sparse_bottleneck(s, g)
        if match is not None:
            return match
    return bottleneck_dense(s, g)
