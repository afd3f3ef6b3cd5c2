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

The tracked bounds (:func:`tracked_separation`, :func:`tracked_clearances`,
:func:`tracked_box_margins`) work on D = 2 or 3 axes: pairs are Euclidean (a 3D run comes in the
ellipsoid metric, :func:`sim.integrator.record.scaled`), obstacles are measured by a
:data:`ChordClearance` (a planar polygon, or a vertical prism whose band is widened by the
vertical part of what a robot may be off its chord). The planar formulas are kept to the bit.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray, IndexArray
from planner.geometry import closest_approach, segment_polygon_distance
from planner.prism import band, segments_clearance
from planner.problem import Obstacle
from sim.integrator.bounds import SUP_MARGIN
from sim.integrator.propagation import propagator
from sim.integrator.record import Tracking

#: Swarms up to this size check every pair of every segment directly.
ALL_PAIRS_MAX_N = 60
#: Segment-robot rows measured at once against one obstacle.
CLEARANCE_CHUNK = 50_000


def box_pairs(lo: FloatArray, hi: FloatArray) -> IndexArray:
    """Pairs (M, 2), i < j not guaranteed, of boxes ``lo``-``hi`` (N, D) that overlap: sorted
    and swept along the widest axis, then tested on the others."""
    n = lo.shape[0]
    ext = hi.max(axis=0) - lo.min(axis=0)
    ax = int(np.argmax(ext))
    other = [a for a in range(lo.shape[1]) if a != ax]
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
    keep = np.all(
        (lo[i][:, other] <= hi[j][:, other]) & (lo[j][:, other] <= hi[i][:, other]), axis=1
    )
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
        dim = d0.shape[-1]
        d = closest_approach(d0.reshape(-1, dim), dv.reshape(-1, dim)).reshape(d0.shape[:2])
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
    """Smallest reference distance and tracked lower bound over segments ``a``-``b`` (K, N, D)
    with error bounds ``err`` (K, N): (reference, tracked, (segment, i, j), timed_out). Euclidean:
    a 3D plan comes in the ellipsoid metric, its errors times ``RobotLimits.error_gain``.

    Where ``d - err_i - err_j`` is below ``refine_below`` the tracked bound is sharpened with
    ``pair_bound`` (a bound on ``|e_i - e_j|``)."""
    if a.shape[1] < 2:
        return math.inf, math.inf, None, False
    if a.shape[1] <= ALL_PAIRS_MAX_N:
        return (*_all_pairs(a, b, err, pair_bound, refine_below), False)
    ref_min, tracked_min, worst = math.inf, math.inf, None
    span = float(np.ptp(np.concatenate([a, b]).reshape(-1, a.shape[-1]), axis=0).max())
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


# --- the tracked pair offset, exactly per interval ---------------------------------------------

#: Window ends of the pairwise free-response bound, in ``1 / sqrt(kp)`` from where the free
#: response starts (clipped to the interval, whose end closes the last window, the tail
#: ``[48, inf)``); fine where the free response is large, and ``1`` among them, where the
#: critically damped propagator's off-diagonal entry peaks, so that every entry is monotone on
#: every window for the default gains.
PAIR_WINDOWS = np.array(
    [0.0, 0.125, 0.25, 0.375, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0]
    + [10.0, 12.0, 16.0, 24.0, 48.0]
)
#: Propagator samples per window (both ends included) for its sups; ``SUP_MARGIN`` on top.
WINDOW_SAMPLES = 9
#: Pair-interval rows measured at once.
TRACK_ROWS = 100_000


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a . b`` along the last (spatial) axis, summed x, y (, z) in that order."""
    out = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
    for k in range(2, a.shape[-1]):
        out = out + a[..., k] * b[..., k]
    return out


def _approach(a: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Min over s in [0, 1] of |a + s v| and the s where it is reached, for offsets ``a`` and
    motions ``v`` (..., D) (D = 2: the planar formula, to the last bit)."""
    vv = _dot(v, v)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(vv > 0.0, -_dot(a, v) / vv, 0.0)
    s = np.clip(s, 0.0, 1.0)
    p = a + s[..., None] * v
    if p.shape[-1] == 2:
        return np.hypot(p[..., 0], p[..., 1]), s
    return np.sqrt(_dot(p, p)), s


def window_sups(kp: float, kd: float) -> FloatArray:
    """Sups (W, 4) on each window of :data:`PAIR_WINDOWS` (the last, ``[48, inf)``, sampled to
    ``4 * 48``) of ``|E11|``, ``|E12|`` of ``exp(A tau)`` (the free response's position rows)
    and of ``|kp E11 + kd E21|``, ``|kp E12 + kd E22|`` (its acceleration's rows), times
    ``SUP_MARGIN``. A window clipped by an interval's end is a subset of its own, so these bound
    it too."""
    ends = np.concatenate([PAIR_WINDOWS, [4.0 * PAIR_WINDOWS[-1]]]) / math.sqrt(kp)
    frac = np.linspace(0.0, 1.0, WINDOW_SAMPLES)
    tau = ends[:-1, None] + np.diff(ends)[:, None] * frac  # (W, S)
    big_e = propagator(tau, kp, kd)  # (W, S, 2, 2)
    acc = kp * big_e[..., 0, :] + kd * big_e[..., 1, :]
    rows = np.concatenate([np.abs(big_e[..., 0, :]), np.abs(acc)], axis=-1)  # (W, S, 4)
    return SUP_MARGIN * rows.max(axis=1)


def _bend(h: FloatArray, wsup: FloatArray, kp: float, kd: float) -> FloatArray:
    """Bounds (M, W) on the free response's acceleration ``|h''|`` on every window of
    :func:`window_sups` for free responses starting at ``(h, h')`` = ``h`` (M, 2, D): the better
    of ``sup|kp E11 + kd E21| |h0| + ...`` and, since ``w = -h''`` solves the same equation
    (``w = E11 w0 + E12 w1``, ``w0 = kp h0 + kd h0'``, ``w1 = kp h0' - kd w0``), of
    ``sup|E11| |w0| + sup|E12| |w1|``, which keeps the cancellation between ``h0`` and ``h0'``."""
    w0 = kp * h[:, 0] + kd * h[:, 1]
    w1 = kp * h[:, 1] - kd * w0
    g = np.sqrt((h * h).sum(axis=2))  # (M, 2)
    g0 = np.sqrt((w0 * w0).sum(axis=1))[:, None]
    g1 = np.sqrt((w1 * w1).sum(axis=1))[:, None]
    old = wsup[None, :, 2] * g[:, 0, None] + wsup[None, :, 3] * g[:, 1, None]
    return np.minimum(old, wsup[None, :, 0] * g0 + wsup[None, :, 1] * g1)


def _closed_rows(
    d0: FloatArray,
    d1: FloatArray,
    start: FloatArray,
    stop: FloatArray,
    h: FloatArray,
    wsup: FloatArray,
    kp: float,
    kd: float,
    refine_below: float,
) -> tuple[FloatArray, FloatArray]:
    """Lower bounds (M,) on ``|d0 + d1 tau + h(tau)|`` for tau in [start, stop] (M,), where
    ``h`` is a free response from ``start`` with ``(h, h')(start)`` = ``h`` (M, 2, D), and the
    local time where each is reached.

    Coarse first: the closest approach of the polynomial part minus the free response's sup.
    Where that is below ``refine_below``, window by window the better of that bound on the
    window and the chord bound: the offset's exact values at the window's ends, their closest
    approach, minus ``width^2 / 8`` times the sup of the free response's acceleration (the
    polynomial part is linear), which keeps the direction of a large early free response."""
    omega = math.sqrt(kp)
    g = np.linalg.norm(h, axis=2)  # (M, 2)
    span = stop - start
    dist, s = _approach(d0 + d1 * start[:, None], d1 * span[:, None])
    total = wsup.max(axis=0)
    floor = dist - (total[0] * g[:, 0] + total[1] * g[:, 1])
    at = start + s * span
    low = np.flatnonzero(floor < refine_below)
    if low.size:
        rel = np.minimum(PAIR_WINDOWS[None] / omega, span[low, None])
        rel = np.concatenate([rel, span[low, None]], axis=1)  # (L, W+1) from ``start``
        ends = start[low, None] + rel
        pos = d0[low, None] + d1[low, None] * ends[..., None]  # (L, W+1, D)
        gl = g[low]
        # Triangle bound per window.
        wd, ws = _approach(pos[:, :-1], np.diff(pos, axis=1))
        tri = wd - (wsup[None, :, 0] * gl[:, 0, None] + wsup[None, :, 1] * gl[:, 1, None])
        # Chord bound per window: exact ends, curvature from the free response only.
        big_e = propagator(rel, kp, kd)  # (L, W+1, 2, 2)
        hl = h[low]  # (L, 2, D): rows h, h'
        q = pos + big_e[..., 0, 0, None] * hl[:, None, 0] + big_e[..., 0, 1, None] * hl[:, None, 1]
        cd, cs = _approach(q[:, :-1], np.diff(q, axis=1))
        width = np.diff(rel, axis=1)
        bend = _bend(hl, wsup, kp, kd)
        with np.errstate(over="ignore", invalid="ignore"):  # NaN (inf times 0): not used
            chord = cd - 0.125 * width * width * bend
        use_chord = chord > tri
        wfloor = np.where(use_chord, chord, tri)
        wpos = np.where(use_chord, cs, ws)
        w = np.argmin(wfloor, axis=1)
        r = np.arange(low.size)
        pick = wfloor[r, w]
        better = pick > floor[low]
        floor[low[better]] = pick[better]
        t = ends[r, w] + wpos[r, w] * (ends[r, w + 1] - ends[r, w])
        at[low[better]] = t[better]
    return floor, at


def _sampled_rows(
    path: FloatArray, taus: FloatArray, a: IndexArray, b: IndexArray, slack: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Smallest distance (M,) between the polygonal paths ``path[:, a]`` and ``path[:, b]``
    ((S+1, n, D) at ``taus``), minus ``slack`` (M,), and the local time of each."""
    rel = path[:, a] - path[:, b]  # (S+1, M, D)
    d, s = _approach(rel[:-1], np.diff(rel, axis=0))  # (S, M)
    k = np.argmin(d, axis=0)
    m = np.arange(a.size)
    at = taus[k] + s[k, m] * (taus[k + 1] - taus[k])
    return d[k, m] - slack, at


def _interval_state(
    tracked: Tracking, k: int, kp: float, kd: float
) -> tuple[
    float, FloatArray | None, FloatArray | None, NDArray[np.bool_], FloatArray, NDArray[np.bool_]
]:
    """For interval ``k`` with stepped robots: the time T from which every robot with a
    representation is exact, the grid times (S+1,) on [0, T] and every such robot's positions
    there (S+1, N, D), which robots have one (N,), every robot's free response at T
    (2, N, D), and which robots are exact somewhere on [0, T] (N,) (the others move on the
    grid's polygon). (T = 0 and no grid when nothing was stepped.)"""
    pieces = tracked.pieces
    assert pieces is not None
    n, dim = pieces.r.shape[1:3]
    exact = tracked.exact[k]
    records = tracked.stepped.get(k, [])
    free0 = tracked.free[k]  # (2, N, D)
    if not records:
        return 0.0, None, None, exact.copy(), free0, exact.copy()
    longest = max(records, key=lambda rec: rec.taus.size)
    taus = longest.taus
    until = max(rec.until for rec in records)
    known = exact.copy()
    curved = np.ones(n, dtype=bool)
    path = np.zeros((taus.size, n, dim))
    r, p = pieces.r[k], pieces.p[k]

    def centre(idx: IndexArray, t: FloatArray) -> FloatArray:
        tt = t[:, None, None]
        return r[idx, :, 0] + p[idx, :, 0] + (r[idx, :, 1] + p[idx, :, 1]) * tt

    def free_at(h: FloatArray, t: FloatArray) -> FloatArray:
        big_e = propagator(t, kp, kd)  # (S, 2, 2)
        return big_e[:, 0, 0, None, None] * h[0] + big_e[:, 0, 1, None, None] * h[1]

    e_idx = np.flatnonzero(exact)
    if e_idx.size:
        path[:, e_idx] = centre(e_idx, taus) + free_at(free0[:, e_idx], taus)
    state = np.zeros((2, n, dim))
    big_e = propagator(np.array([until]), kp, kd)[0]
    state[:, e_idx] = np.einsum("ab,bnc->anc", big_e, free0[:, e_idx])
    for rec in records:
        if not np.array_equal(rec.taus, taus[: rec.taus.size]):
            continue  # a grid of its own: these robots keep their error bounds
        m = rec.taus.size
        if m < taus.size and rec.until >= pieces.lengths[k]:
            continue  # cut short (out of budget): no representation
        path[:m, rec.idx] = rec.path
        if m < taus.size:  # resumed exactly at rec.until
            rest = taus[m:] - rec.until
            path[m:, rec.idx] = centre(rec.idx, taus[m:]) + free_at(rec.free, rest)
        big = propagator(np.array([until - rec.until]), kp, kd)[0]
        state[:, rec.idx] = np.einsum("ab,bnc->anc", big, rec.free)
        known[rec.idx] = True
        curved[rec.idx] = rec.since < until
    return until, taus, path, known, state, curved


def tracked_separation(
    tracked: Tracking,
    kp: float,
    kd: float,
    reach: float,
    *,
    accel_bound: float,
    refine_below: float = math.inf,
    deadline: float | None = None,
) -> tuple[float, tuple[int, int, int] | None, float, bool]:
    """A sound lower bound on the smallest distance between tracked robots over every interval
    of a degree-1 reference tracked by :func:`sim.integrator.tracking.track`: (bound, (interval,
    i, j) where it is reached, local time there, timed_out).

    Where robots i and j were solved exactly from the start of interval J, each tracked
    position is ``c + h`` with ``c = r + p`` (reference plus particular solution, degree 1) and
    ``h`` the free response. By linearity the pair offset is ``c_i - c_j + h_ij`` with ``h_ij``
    the free response of the difference of their starting states, so on any window
    ``|x_i - x_j| >= min |c_i - c_j| - sup |h_ij|``, the minimum exact (a closest approach) and
    ``sup |h_ij| <= sup|E11| |h_ij(0)| + sup|E12| |h_ij'(0)|``: robots that deviate alike cost
    nothing. The bound is taken over the whole interval and, on the rows where that is below
    ``refine_below`` and could still hold the minimum (smallest first, until the next row's is
    above the best bound found), as the smallest over the windows of :data:`PAIR_WINDOWS` (the
    free response decays while the offset moves): the minimum is the one every row refined
    would give.

    On an interval where some robots were stepped (the fallback), every robot is exact again
    from the time T its group left the fallback: pairs with a stepped robot are measured on the
    fallback's grid on [0, T] (polygonal paths; the exact robots' own chords deviate from their
    path by at most ``h^2 accel_bound / 8``, taken off twice) and by the closed form from T.
    A robot with no representation (a run cut short) keeps its segment's error bound around
    its reference. Pairs whose tracked boxes stay ``reach`` apart count at ``reach`` (all pairs
    are measured for ``N <= ALL_PAIRS_MAX_N``)."""
    pieces = tracked.pieces
    assert pieces is not None and pieces.r.shape[-1] <= 2, "a degree-1 reference is expected"
    count, n = pieces.r.shape[:2]
    if n < 2:
        return math.inf, None, 0.0, False
    pad = [(0, 0)] * 3 + [(0, 2 - pieces.r.shape[-1])]
    centre = np.pad(pieces.r, pad) + np.pad(pieces.p, pad)  # (J, N, 2, 2)
    lengths = pieces.lengths
    wsup = window_sups(kp, kd)
    total = wsup.max(axis=0)
    exact = tracked.exact
    h = tracked.free  # (J, 2, N, 2)
    norms = np.linalg.norm(h, axis=3)  # (J, 2, N)
    own = total[0] * norms[:, 0] + total[1] * norms[:, 1]
    seg_err = tracked.error_bound[pieces.segment]  # (J, N)
    best, where, when = math.inf, None, 0.0

    def consider(floor: FloatArray, at: FloatArray, k: IndexArray, a: IndexArray, b: IndexArray):
        nonlocal best, where, when
        if floor.size:
            m = int(np.argmin(floor))
            if floor[m] < best:
                best, where, when = float(floor[m]), (int(k[m]), int(a[m]), int(b[m])), float(at[m])

    # Rows of exact robots on whole intervals, all intervals at once.
    a0 = centre[..., 0]
    a1 = a0 + centre[..., 1] * lengths[:, None, None]
    rho = np.where(exact, own, seg_err)
    lo, hi = np.minimum(a0, a1) - rho[..., None], np.maximum(a0, a1) + rho[..., None]
    if n <= ALL_PAIRS_MAX_N:
        pi, pj = np.triu_indices(n, 1)
        kk, ii, jj = np.repeat(np.arange(count), pi.size), np.tile(pi, count), np.tile(pj, count)
    else:
        found = [box_pairs(lo[k] - 0.5 * reach, hi[k] + 0.5 * reach) for k in range(count)]
        both_ = np.concatenate(found) if found else np.zeros((0, 2), dtype=np.intp)
        kk = np.repeat(np.arange(count), [len(f) for f in found])
        ii, jj = both_[:, 0], both_[:, 1]
    if kk.size == 0:
        return reach, None, 0.0, False
    both = exact[kk, ii] & exact[kk, jj]
    ek, ei, ej = kk[both], ii[both], jj[both]

    def closed(rows: IndexArray, below: float) -> tuple[FloatArray, FloatArray]:
        k, a, b = ek[rows], ei[rows], ej[rows]
        d0 = centre[k, a, :, 0] - centre[k, b, :, 0]
        d1 = centre[k, a, :, 1] - centre[k, b, :, 1]
        hij = h[k, :, a] - h[k, :, b]  # (M, 2, D)
        return _closed_rows(d0, d1, np.zeros(k.size), lengths[k], hij, wsup, kp, kd, below)

    # Every row's coarse bound, then the windows on the rows of the smallest first, as long as
    # one could still be the smallest (below ``refine_below`` and below the best refined).
    coarse, coarse_at = np.empty(ek.size), np.empty(ek.size)
    for s0 in range(0, ek.size, TRACK_ROWS):
        if deadline is not None and time.monotonic() > deadline:
            return best, where, when, True
        rows = np.arange(s0, min(s0 + TRACK_ROWS, ek.size))
        coarse[rows], coarse_at[rows] = closed(rows, -math.inf)
    order = np.argsort(coarse, kind="stable")
    done, take = 0, 16
    while done < order.size:
        if deadline is not None and time.monotonic() > deadline:
            return best, where, when, True
        rows = order[done : done + take]
        rows = rows[: int(np.searchsorted(coarse[rows], min(refine_below, best)))]
        if rows.size == 0:
            break
        floor, at = closed(rows, math.inf)
        consider(floor, at, ek[rows], ei[rows], ej[rows])
        done += rows.size
        take = min(4 * take, TRACK_ROWS)
    rest = order[done:]
    consider(coarse[rest], coarse_at[rest], ek[rest], ei[rest], ej[rest])
    # Rows with a stepped robot, interval by interval.
    mixed = ~both
    for k in np.unique(kk[mixed]):
        if deadline is not None and time.monotonic() > deadline:
            return best, where, when, True
        rows = np.flatnonzero(mixed & (kk == k))
        a, b = ii[rows], jj[rows]
        until, taus, path, known, state, curved = _interval_state(tracked, int(k), kp, kd)
        ok = known[a] & known[b]
        kr = np.full(a.size, k)
        # No representation: the reference's closest approach minus both error bounds.
        if (~ok).any():
            u, w = a[~ok], b[~ok]
            d0 = a0[k, u] - a0[k, w]
            dv = a1[k, u] - a1[k, w] - d0
            dist, s = _approach(d0, dv)
            consider(dist - seg_err[k, u] - seg_err[k, w], s * lengths[k], kr[~ok], u, w)
        a, b = a[ok], b[ok]
        if a.size == 0:
            continue
        if taus is not None and path is not None and taus.size > 1:
            # An exact robot's path leaves its chord by at most step^2 / 8 * |x''|; a stepped
            # one moves on the polygon.
            step = float(np.diff(taus).max())
            bow = 0.125 * step * step * accel_bound
            slack = bow * (curved[a].astype(float) + curved[b].astype(float))
            floor, at = _sampled_rows(path, taus, a, b, slack)
            consider(floor, at, kr[: a.size], a, b)
        if until < lengths[k]:
            d0 = centre[k, a, :, 0] - centre[k, b, :, 0]
            d1 = centre[k, a, :, 1] - centre[k, b, :, 1]
            hij = (state[:, a] - state[:, b]).transpose(1, 0, 2)  # (M, 2, D)
            floor, at = _closed_rows(
                d0,
                d1,
                np.full(a.size, until),
                np.full(a.size, lengths[k]),
                hij,
                wsup,
                kp,
                kd,
                refine_below,
            )
            consider(floor, at, kr[: a.size], a, b)
    if n > ALL_PAIRS_MAX_N:
        best = min(best, reach)
    return best, where, when, False


#: The clearance (M,) of chords ``a``-``b`` ((M, D) each) from one obstacle, for robots up to
#: ``widen`` m off them (a prism's band widens by it; a planar polygon ignores it).
ChordClearance = Callable[[FloatArray, FloatArray, Obstacle, float], FloatArray]


def planar_clearance(a: FloatArray, b: FloatArray, obstacle: Obstacle, widen: float) -> FloatArray:
    """The exact distance of planar chords from a simple polygon (``widen`` plays no part)."""
    del widen
    return segment_polygon_distance(a, b, obstacle.vertices)


def prism_distance(height: float) -> ChordClearance:
    """The exact clearance of 3D chords from a vertical prism (:mod:`planner.prism`) for robots
    of vertical semi-axis ``height``: the horizontal distance of the part of the chord inside
    the prism's band, the band widened by ``widen`` (a robot within ``widen`` of the chord and
    inside the band has its chord point inside the widened one)."""

    def clearance(a: FloatArray, b: FloatArray, obstacle: Obstacle, widen: float) -> FloatArray:
        z_range = band(obstacle.z_min, obstacle.z_max, height, widen)
        return segments_clearance(a, b, obstacle.vertices, z_range)

    return clearance


def _tracked_at(centre: FloatArray, t: FloatArray, big_e: FloatArray, h: FloatArray) -> FloatArray:
    """Tracked positions (M, W+1, D) at local times ``t`` (M or 1, W+1): the reference's line
    ``centre[:, :, 0] + centre[:, :, 1] t`` (centre (M, D, 2)) plus the free response of the
    error state ``h`` (M, 2, D: error and its rate) through the propagator ``big_e`` (M or 1,
    W+1, 2, 2) at those times."""
    return (
        centre[:, None, :, 0]
        + centre[:, None, :, 1] * t[..., None]
        + big_e[..., 0, 0, None] * h[:, None, 0]
        + big_e[..., 0, 1, None] * h[:, None, 1]
    )


def _bends(
    h: FloatArray, width: FloatArray, wsup: FloatArray, kp: float, kd: float
) -> tuple[FloatArray, FloatArray | None]:
    """How far a tracked robot may leave its chord on each window of width ``width``, its free
    response starting at ``h`` (M, 2, D): horizontally (M, W), ``width^2 / 8`` times the bound
    of :func:`_bend` on the first two axes' part, and vertically (M, W) the same on the z part
    (None in the plane); the linear rest of the motion bends no axis."""
    with np.errstate(invalid="ignore"):  # NaN (inf times 0): an overflowed bound, not used
        side = 0.125 * width * width * _bend(h[..., :2], wsup, kp, kd)
        up = 0.125 * width * width * _bend(h[..., 2:], wsup, kp, kd) if h.shape[-1] > 2 else None
    return side, up


def _bows(
    h: FloatArray, width: FloatArray, wsup: FloatArray, kp: float, kd: float
) -> tuple[FloatArray, float]:
    """:func:`_bends`, the vertical part as its largest value (0 in the plane)."""
    side, up = _bends(h, width, wsup, kp, kd)
    return side, (0.0 if up is None else _widest(up))


def _widest(bow: FloatArray) -> float:
    """The largest of the offsets ``bow`` (a NaN, an overflowed bound, counts as infinite)."""
    if bow.size == 0:
        return 0.0
    return float(np.where(np.isnan(bow), np.inf, bow).max())


def tracked_clearances(
    tracked: Tracking,
    kp: float,
    kd: float,
    obstacles: tuple[Obstacle, ...],
    refine_below: float,
    accel_bound: float,
    distance: ChordClearance = planar_clearance,
) -> float:
    """A sound lower bound on the tracked robots' clearance from ``obstacles`` over every
    interval of a degree-1 reference tracked by :func:`sim.integrator.tracking.track`.

    Every row (interval, robot) starts at the reference segment's exact distance minus the
    segment's error bound. A row below ``refine_below`` whose robot was exact on the whole
    interval is then bounded window by window (:data:`PAIR_WINDOWS`): the tracked position's
    exact values at the window's ends make a chord, whose distance to the polygon, minus
    ``width^2 / 8`` times the sup of the free response's acceleration (the rest of the motion,
    ``r + p``, is linear), bounds the window; the better of the two bounds counts.

    ``distance`` measures a chord against one obstacle (:data:`ChordClearance`): a planar
    polygon by default, a prism (:func:`prism_distance`) in 3D, whose band is then widened by
    the most the robot may be off it vertically in that call: the largest error bound, the
    largest vertical bow of a window's chord (:func:`_bows`: a robot flying level has none),
    or a stepped polygon's bow; what is taken off the distance is the horizontal part."""
    if not obstacles:
        return math.inf
    pieces = tracked.pieces
    assert pieces is not None and pieces.r.shape[-1] <= 2, "a degree-1 reference is expected"
    count, n, dim = pieces.r.shape[:3]
    pad = [(0, 0)] * 3 + [(0, 2 - pieces.r.shape[-1])]
    ref = np.pad(pieces.r, pad)
    lengths = pieces.lengths
    a = ref[..., 0].reshape(-1, dim)
    b = (ref[..., 0] + ref[..., 1] * lengths[:, None, None]).reshape(-1, dim)
    err = tracked.error_bound[pieces.segment].reshape(-1)
    exact = tracked.exact.reshape(-1)
    centre = (ref + np.pad(pieces.p, pad)).reshape(-1, dim, 2)
    free = tracked.free.transpose(0, 2, 1, 3).reshape(-1, 2, dim)  # (J*N, 2 (h, h'), D)
    rows_len = np.repeat(lengths, n)
    wsup = window_sups(kp, kd)
    best = math.inf
    for obstacle in obstacles:
        bound = distance(a, b, obstacle, _widest(err)) - err
        low = np.flatnonzero(exact & (bound < refine_below))
        for s0 in range(0, low.size, CLEARANCE_CHUNK):
            rows = low[s0 : s0 + CLEARANCE_CHUNK]
            rel = np.minimum(PAIR_WINDOWS[None] / math.sqrt(kp), rows_len[rows, None])
            rel = np.concatenate([rel, rows_len[rows, None]], axis=1)  # (M, W+1)
            big_e = propagator(rel, kp, kd)  # (M, W+1, 2, 2)
            h = free[rows]
            q = _tracked_at(centre[rows], rel, big_e, h)  # (M, W+1, D)
            bow, lift = _bows(h, np.diff(rel, axis=1), wsup, kp, kd)
            d = distance(
                q[:, :-1].reshape(-1, dim), q[:, 1:].reshape(-1, dim), obstacle, lift
            ).reshape(rows.size, -1)
            window = (d - bow).min(axis=1)
            bound[rows] = np.maximum(bound[rows], window)
        # Rows with a stepped robot: its polygon on the fallback's grid (an exact robot's chord
        # bowed by at most step^2 / 8 * |x''|), then the windows from where all are exact.
        for k in sorted(tracked.stepped):
            base = k * n
            robots = np.flatnonzero(
                ~exact[base : base + n] & (bound[base : base + n] < refine_below)
            )
            if robots.size == 0:
                continue
            until, taus, path, known, state, curved = _interval_state(tracked, k, kp, kd)
            robots = robots[known[robots]]
            if robots.size == 0 or taus is None or path is None:
                continue
            window = np.full(robots.size, math.inf)
            if taus.size > 1:
                step = float(np.diff(taus).max())
                seg_a = path[:-1, robots].reshape(-1, dim)
                seg_b = path[1:, robots].reshape(-1, dim)
                sag = 0.125 * step * step * accel_bound * curved[robots]
                d = distance(seg_a, seg_b, obstacle, _widest(sag))
                d = d.reshape(taus.size - 1, robots.size).min(axis=0)
                window = d - sag
            if until < lengths[k]:
                span = lengths[k] - until
                rel = np.concatenate([np.minimum(PAIR_WINDOWS / math.sqrt(kp), span), [span]])
                big_e = propagator(rel, kp, kd)  # (W+1, 2, 2)
                c = centre[base + robots]
                h = state[:, robots].transpose(1, 0, 2)  # (m, 2, D)
                q = _tracked_at(c, (until + rel)[None], big_e[None], h)
                bow, lift = _bows(h, np.diff(rel), wsup, kp, kd)
                d = distance(
                    q[:, :-1].reshape(-1, dim), q[:, 1:].reshape(-1, dim), obstacle, lift
                ).reshape(robots.size, -1)
                window = np.minimum(window, (d - bow).min(axis=1))
            bound[base + robots] = np.maximum(bound[base + robots], window)
        best = min(best, float(bound.min()))
    return best


def tracked_box_margins(
    tracked: Tracking,
    kp: float,
    kd: float,
    lo: FloatArray,
    hi: FloatArray,
    accel_bound: float,
) -> FloatArray:
    """Sound lower bounds (J, N) on how far inside the box ``lo``-``hi`` (D,) every tracked
    robot stays on every interval of a degree-1 reference (negative: it may leave by that much).

    The box is convex and its margin ``min_k min(x_k - lo_k, hi_k - x_k)`` concave, so on a
    chord it is at least the smaller of its ends'. Every row starts at the reference chord's ends
    minus the segment's error bound; a row below zero whose robot was exact on the whole interval
    is then bounded window by window (:data:`PAIR_WINDOWS`): the margins of the tracked
    position's exact values at the window's ends, axis by axis, minus how far the robot may
    leave that chord on the axis (:func:`_bends`: the horizontal bow on x and y, the vertical on
    z). A row with a stepped robot is bounded on the fallback's grid (its polygon, an exact
    robot's chords bowed by at most ``step^2 / 8`` times ``accel_bound``) and by the windows from
    where it is exact again, as in :func:`tracked_clearances`."""
    pieces = tracked.pieces
    assert pieces is not None and pieces.r.shape[-1] <= 2, "a degree-1 reference is expected"
    count, n, dim = pieces.r.shape[:3]
    pad = [(0, 0)] * 3 + [(0, 2 - pieces.r.shape[-1])]
    ref = np.pad(pieces.r, pad)
    lengths = pieces.lengths
    ends = np.stack([ref[..., 0], ref[..., 0] + ref[..., 1] * lengths[:, None, None]], axis=2)
    inside = np.minimum(ends - lo, hi - ends).min(axis=(2, 3))  # (J, N)
    bound = (inside - tracked.error_bound[pieces.segment]).reshape(-1)
    low = np.flatnonzero(tracked.exact.reshape(-1) & (bound < 0.0))
    centre = (ref + np.pad(pieces.p, pad)).reshape(-1, dim, 2)
    free = tracked.free.transpose(0, 2, 1, 3).reshape(-1, 2, dim)
    rows_len = np.repeat(lengths, n)
    wsup = window_sups(kp, kd)
    for s0 in range(0, low.size, CLEARANCE_CHUNK):
        rows = low[s0 : s0 + CLEARANCE_CHUNK]
        rel = np.minimum(PAIR_WINDOWS[None] / math.sqrt(kp), rows_len[rows, None])
        rel = np.concatenate([rel, rows_len[rows, None]], axis=1)  # (M, W+1)
        big_e = propagator(rel, kp, kd)
        h = free[rows]
        q = _tracked_at(centre[rows], rel, big_e, h)  # (M, W+1, D)
        margin = np.minimum(q - lo, hi - q)
        both = np.minimum(margin[:, :-1], margin[:, 1:])  # (M, W, D): each window's chord
        side, up = _bends(h, np.diff(rel, axis=1), wsup, kp, kd)
        window = both[..., :2].min(axis=2) - side
        if up is not None:
            window = np.minimum(window, both[..., 2:].min(axis=2) - up)
        bound[rows] = np.maximum(bound[rows], window.min(axis=1))
    exact = tracked.exact.reshape(-1)
    for k in sorted(tracked.stepped):
        base = k * n
        robots = np.flatnonzero(~exact[base : base + n] & (bound[base : base + n] < 0.0))
        if robots.size == 0:
            continue
        until, taus, path, known, state, curved = _interval_state(tracked, k, kp, kd)
        robots = robots[known[robots]]
        if robots.size == 0 or taus is None or path is None:
            continue
        at = path[:, robots]  # (S+1, m, D)
        sag = 0.0
        if taus.size > 1:
            step = float(np.diff(taus).max())
            sag = 0.125 * step * step * accel_bound
        polygon = np.minimum(at - lo, hi - at).min(axis=(0, 2)) - sag * curved[robots]
        if until < lengths[k]:
            span = lengths[k] - until
            rel = np.concatenate([np.minimum(PAIR_WINDOWS / math.sqrt(kp), span), [span]])
            big_e = propagator(rel, kp, kd)  # (W+1, 2, 2)
            c = centre[base + robots]
            h = state[:, robots].transpose(1, 0, 2)  # (m, 2, D)
            q = _tracked_at(c, (until + rel)[None], big_e[None], h)
            margin = np.minimum(q - lo, hi - q)
            both = np.minimum(margin[:, :-1], margin[:, 1:])
            side, up = _bends(h, np.diff(rel), wsup, kp, kd)
            window = both[..., :2].min(axis=2) - side
            if up is not None:
                window = np.minimum(window, both[..., 2:].min(axis=2) - up)
            polygon = np.minimum(polygon, window.min(axis=1))
        bound[base + robots] = np.maximum(bound[base + robots], polygon)
    return bound.reshape(count, n)
