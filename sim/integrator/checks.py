"""Separation and clearance of a linear reference plus a bounded tracking error, per segment.

On segment k every robot's reference moves linearly, ``a[k, i]`` to ``b[k, i]``, and its tracked
position stays within ``err[k, i]`` of it, so for every pair the tracked distance is at least the
reference's exact closest approach (:func:`planner.geometry.closest_approach`) minus
``err[k, i] + err[k, j]``; likewise a robot's tracked clearance from an obstacle is at least the
reference segment's exact distance to the (simple, possibly concave) polygon
(:func:`planner.geometry.segment_polygon_distance`) minus its error. Pairs are found per segment
from swept bounding boxes (sort and sweep along the wider axis): a pair whose boxes, grown by the
errors, stay more than ``reach`` apart cannot come within ``reach``, and ``reach`` doubles until the
smallest distances found lie within it, so the reported minima are the true ones.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from planner._types import FloatArray, IndexArray
from planner.geometry import closest_approach, segment_polygon_distance
from planner.problem import Obstacle

#: Swarms up to this size check every pair of every segment directly.
ALL_PAIRS_MAX_N = 60
#: Segment-robot rows measured at once against one obstacle.
CLEARANCE_CHUNK = 50_000


def box_pairs(lo: FloatArray, hi: FloatArray) -> IndexArray:
    """Pairs (M, 2), i < j not guaranteed, of boxes ``lo``-``hi`` (N, 2) that overlap."""
    n = lo.shape[0]
    ext = hi.max(axis=0) - lo.min(axis=0)
    ax = int(np.argmax(ext))
    other = 1 - ax
    order = np.argsort(lo[:, ax], kind="stable")
    los = lo[order, ax]
    end = np.searchsorted(los, hi[order, ax], side="right")
    counts = np.maximum(end - np.arange(n) - 1, 0)
    total = int(counts.sum())
    if total == 0:
        return np.zeros((0, 2), dtype=np.intp)
    i_pos = np.repeat(np.arange(n), counts)
    first = np.cumsum(counts) - counts
    j_pos = i_pos + 1 + (np.arange(total) - np.repeat(first, counts))
    i, j = order[i_pos], order[j_pos]
    keep = (lo[i, other] <= hi[j, other]) & (lo[j, other] <= hi[i, other])
    return np.stack([i[keep], j[keep]], axis=1)


#: A callback giving sound bounds (M,) on ``|e_i - e_j|`` on segment ``k`` for pairs ``i``,
#: ``j`` (M,): sharper than ``err[k, i] + err[k, j]`` where the errors are correlated.
PairBound = Callable[[int, IndexArray, IndexArray], FloatArray]
#: Pair-segment rows measured at once when every pair is checked.
PAIR_CHUNK = 200_000


def _refined(
    k: int,
    i: IndexArray,
    j: IndexArray,
    d: FloatArray,
    err: FloatArray,
    pair_bound: PairBound | None,
    refine_below: float,
) -> FloatArray:
    """Tracked lower bounds (M,) of pairs ``i``, ``j`` on segment ``k`` at reference distance
    ``d``: ``d - err_i - err_j``, sharpened by ``pair_bound`` where that is below
    ``refine_below``."""
    tracked = d - err[i] - err[j]
    if pair_bound is not None:
        low = np.flatnonzero(tracked < refine_below)
        if low.size:
            tracked[low] = np.maximum(tracked[low], d[low] - pair_bound(k, i[low], j[low]))
    return tracked


def _segment_minima(
    k: int,
    a: FloatArray,
    b: FloatArray,
    err: FloatArray,
    reach: float,
    pair_bound: PairBound | None,
    refine_below: float,
) -> tuple[float, float, tuple[int, int] | None]:
    """(reference min, tracked lower bound, worst reference pair) on one segment among pairs
    that can come within ``reach`` (inf when none)."""
    grow = 0.5 * reach + err[:, None]
    pairs = box_pairs(np.minimum(a, b) - grow, np.maximum(a, b) + grow)
    if len(pairs) == 0:
        return math.inf, math.inf, None
    i, j = pairs[:, 0], pairs[:, 1]
    d0 = a[i] - a[j]
    d = closest_approach(d0, (b[i] - b[j]) - d0)
    tracked = _refined(k, i, j, d, err, pair_bound, refine_below)
    w = int(np.argmin(d))
    return float(d[w]), float(tracked.min()), (int(i[w]), int(j[w]))


def _all_pairs(
    a: FloatArray,
    b: FloatArray,
    err: FloatArray,
    pair_bound: PairBound | None,
    refine_below: float,
) -> tuple[float, float, tuple[int, int, int] | None]:
    """:func:`separations` of a small swarm: every pair on every segment, segments at once."""
    n = a.shape[1]
    i, j = np.triu_indices(n, 1)
    ref_min, tracked_min, worst = math.inf, math.inf, None
    step = max(1, PAIR_CHUNK // i.size)
    for k0 in range(0, a.shape[0], step):
        sa, sb = a[k0 : k0 + step], b[k0 : k0 + step]
        d0 = sa[:, i] - sa[:, j]
        dv = sb[:, i] - sb[:, j] - d0
        d = closest_approach(d0.reshape(-1, 2), dv.reshape(-1, 2)).reshape(d0.shape[:2])
        tracked = d - err[k0 : k0 + step, i] - err[k0 : k0 + step, j]
        if pair_bound is not None:
            for kk in np.unique(np.nonzero(tracked < refine_below)[0]):
                tracked[kk] = _refined(
                    k0 + int(kk), i, j, d[kk], err[k0 + kk], pair_bound, refine_below
                )
        flat = int(np.argmin(d))
        kk, p = divmod(flat, i.size)
        if d[kk, p] < ref_min:
            ref_min, worst = float(d[kk, p]), (k0 + kk, int(i[p]), int(j[p]))
        tracked_min = min(tracked_min, float(tracked.min()))
    return ref_min, tracked_min, worst


def separations(
    a: FloatArray,
    b: FloatArray,
    err: FloatArray,
    reach: float,
    deadline: float | None = None,
    *,
    pair_bound: PairBound | None = None,
    refine_below: float = -math.inf,
) -> tuple[float, float, tuple[int, int, int] | None, bool]:
    """Smallest reference distance and tracked lower bound over segments ``a``-``b`` (K, N, 2)
    with error bounds ``err`` (K, N): (reference, tracked, (segment, i, j), timed_out).

    Where ``d - err_i - err_j`` is below ``refine_below`` the tracked bound is sharpened with
    ``pair_bound`` (a bound on ``|e_i - e_j|``)."""
    if a.shape[1] < 2:
        return math.inf, math.inf, None, False
    if a.shape[1] <= ALL_PAIRS_MAX_N:
        return (*_all_pairs(a, b, err, pair_bound, refine_below), False)
    ref_min, tracked_min, worst = math.inf, math.inf, None
    span = float(np.ptp(np.concatenate([a, b]).reshape(-1, 2), axis=0).max())
    for k in range(a.shape[0]):
        if deadline is not None and time.monotonic() > deadline:
            return ref_min, tracked_min, worst, True
        r = reach
        while True:
            d, t, pair = _segment_minima(k, a[k], b[k], err[k], r, pair_bound, refine_below)
            found = min(ref_min, d) <= r and min(tracked_min, t) <= r
            if found or r > 2.0 * span + 1.0:
                break
            r *= 2.0
        if d < ref_min and pair is not None:
            ref_min, worst = d, (k, *pair)
        tracked_min = min(tracked_min, t)
        # Later segments need only look for pairs that beat what was found.
        reach = max(min(r, max(ref_min, tracked_min)), 1e-12)
    return ref_min, tracked_min, worst, False


def clearances(
    a: FloatArray, b: FloatArray, err: FloatArray, obstacles: tuple[Obstacle, ...]
) -> tuple[float, float]:
    """Smallest reference clearance and tracked lower bound of segments ``a``-``b`` (K, N, 2)
    from simple polygons (convex or not), with error bounds ``err`` (K, N)."""
    if not obstacles:
        return math.inf, math.inf
    pa, pb, e = a.reshape(-1, 2), b.reshape(-1, 2), err.reshape(-1)
    lo, hi = np.minimum(pa, pb), np.maximum(pa, pb)
    e_max = float(e.max()) if e.size else 0.0
    ref_best = tracked_best = math.inf
    for obstacle in obstacles:
        vmin, vmax = obstacle.vertices.min(axis=0), obstacle.vertices.max(axis=0)
        gap = np.maximum(np.maximum(vmin - hi, lo - vmax), 0.0)
        box = np.linalg.norm(gap, axis=1)  # no row's reference clearance is below this
        order = np.argsort(box)
        for c0 in range(0, order.size, CLEARANCE_CHUNK):
            rows = order[c0 : c0 + CLEARANCE_CHUNK]
            nearest = float(box[rows[0]])
            if nearest > ref_best and nearest - e_max > tracked_best:
                break
            d = segment_polygon_distance(pa[rows], pb[rows], obstacle.vertices)
            ref_best = min(ref_best, float(d.min()))
            tracked_best = min(tracked_best, float((d - e[rows]).min()))
    return ref_best, tracked_best
