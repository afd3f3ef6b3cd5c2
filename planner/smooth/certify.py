"""The certificate of a smooth plan: an independent continuous-time check of a
:class:`~planner.smooth.trajectory.Trajectory`, without sampling.

It trusts nothing about how the trajectory was made. ``ok`` only if every check passes:

1. **Shape, ends and joints.** N robots; first position within ``POS_TOL`` of the starts and last
   of the goals; at rest (speed within ``REL_TOL * v_max``) at both ends; and C1 at every joint:
   position jumps within ``POS_TOL``, velocity jumps within ``REL_TOL * v_max``.
2. **Separation, exact.** On a piece, ``d(u) = p_i - p_j`` is a polynomial in u = tau / T and
   ``|d(u)|^2`` one of degree 2d; its minimum on [0, 1] is at u = 0, u = 1 or a real root of its
   derivative in (0, 1). The roots come from batched companion matrices (leading coefficients
   below ``ROOT_TRIM`` of the row's largest are dropped, near-real roots are kept, each root is
   also Newton-polished), and ``|d|^2`` is evaluated at every candidate: every candidate value is
   a true distance, so the reported minimum is never above the true one by more than the root's
   round-off (second order, the derivative vanishes there). Pairs are pruned per piece by the
   bounding boxes of their Bézier control points (the curve lies in their hull), so the cost
   follows the pairs that can come within 2R. Must be at least 2R less the round-off of the
   control points' coordinates (:func:`planner.roundoff.separation_floor`).
3. **Obstacles, sound.** A piece lies in the convex hull of its control points. The distance from
   that hull to a simple polygon (convex or not) is measured exactly: 0 if the polygon's first
   vertex lies inside the hull (fan triangles), else the smallest distance from the segments
   between control points (which include the hull's edges) to the polygon
   (:func:`planner.geometry.segment_polygon_distance`). Where that is below R the piece is split
   at u = 1/2 (de Casteljau) and both halves retried, ``OBSTACLE_DEPTH`` times. For a piece that
   moves on a straight segment (the baseline construction) the hull is that segment, so the
   bound is the exact clearance. ``min_clearance`` is this lower bound; it must be at least R
   less the round-off of the coordinates (:func:`planner.roundoff.clearance_floor`).
4. **Speed and acceleration, sound.** The derivative of a Bézier piece is a Bézier curve with
   control points ``d (b_{k+1} - b_k) / T``, and the norm is convex, so the largest control-point
   norm bounds the speed; likewise the acceleration. Where the bound exceeds the limit the
   (derivative) curve is split in halves, up to ``LIMIT_DEPTH`` levels, keeping only the halves
   still over; a half whose end values (true values of the curve) are over is a violation.
   ``max_speed`` and ``max_accel`` are these upper bounds.

In 3D (three axes, z up) the robots are ellipsoids: check 2 runs on the trajectory in the
ellipsoid metric (:func:`metric_trajectory`: z times R / H, still polynomials of the same degree,
where the separation is Euclidean), check 4 on the true curve; check 3 measures each prism
(:mod:`planner.prism`) from the pieces' control points: clear where their z are all above or all
below its band, else the horizontal hull's distance, halved where that is below R.
With a workspace (:mod:`planner.workspace`) every control point must lie in its box of centres:
the curve lies in their hull, the box is convex.

Past ``deadline`` (``time.monotonic()``) it raises :class:`planner.errors.TimeLimitError`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from planner._types import FloatArray, IndexArray
from planner.certificate import POS_TOL, REL_TOL, Certificate
from planner.errors import TimeLimitError
from planner.geometry import pair_indices, points_polygon_distance, segment_polygon_distance
from planner.prism import band, hull_clearance, points_clearance
from planner.problem import Problem
from planner.roundoff import clearance_floor, coordinate_scale, separation_floor
from planner.smooth.bezier import derivative_points, monomial_to_bernstein, split_half
from planner.smooth.trajectory import Trajectory
from planner.validation import smallest_distance

#: Coefficients below this fraction of a row's largest are treated as zero when finding roots.
ROOT_TRIM = 1e-12
#: Roots whose imaginary part is below this are candidates too (near-double roots).
IMAG_TOL = 1e-3
#: Halvings tried on a speed or acceleration bound (2**-24 of a piece) and on an obstacle bound.
LIMIT_DEPTH = 24
OBSTACLE_DEPTH = 12
#: Leaves kept at once while refining a bound; beyond this the bound stays as it is.
MAX_LEAVES = 200_000
#: Pairs with more robots than this are found with a k-d tree rather than all at once.
ALL_PAIRS_MAX = 60
#: Segment-edge pairs measured at once in the obstacle check (bounds temporary memory).
CHUNK_PAIRS = 1_000_000


def _check_deadline(deadline: float | None) -> None:
    if deadline is not None and time.monotonic() > deadline:
        raise TimeLimitError("the time limit ran out while certifying the trajectory")


# --- polynomials -----------------------------------------------------------------------------


def _horner(c: FloatArray, u: FloatArray) -> FloatArray:
    """Rows of ascending coefficients ``c`` (M, n) at points ``u`` (M, q): (M, q)."""
    out = np.zeros_like(u)
    for k in range(c.shape[1] - 1, -1, -1):
        out = out * u + c[:, k : k + 1]
    return out


def _squared_norm(d: FloatArray) -> FloatArray:
    """|d(u)|^2 for rows of polynomials ``d`` (M, D, k), D = 2 or 3 axes: ascending (M, 2k-1)."""
    m, dim, k = d.shape
    f = np.zeros((m, 2 * k - 1))
    for a in range(k):
        for axis in range(dim):
            f[:, a : a + k] += d[:, axis, a : a + 1] * d[:, axis, :]
    return f


def _critical_points(g: FloatArray) -> FloatArray:
    """Candidate roots in [0, 1] of each row of ``g`` (M, n) ascending; (M, n-1), nan-padded."""
    m, n = g.shape
    out = np.full((m, max(n - 1, 1)), np.nan)
    if n < 2 or m == 0:
        return out
    scale = np.abs(g).max(axis=1)
    significant = np.abs(g) > ROOT_TRIM * scale[:, None]
    degree = np.where(significant.any(axis=1), n - 1 - np.argmax(significant[:, ::-1], axis=1), 0)
    for e in np.unique(degree):
        if e < 1:
            continue
        rows = np.flatnonzero(degree == e)
        monic = g[rows, :e] / g[rows, e][:, None]
        companion = np.zeros((rows.size, e, e))
        companion[:, np.arange(1, e), np.arange(e - 1)] = 1.0
        companion[:, :, -1] = -monic
        roots = np.linalg.eigvals(companion)
        near = (np.abs(roots.imag) <= IMAG_TOL) & (roots.real > -0.01) & (roots.real < 1.01)
        out[rows, :e] = np.where(near, np.clip(roots.real, 0.0, 1.0), np.nan)
    return out


def min_squared_distance(d: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Min over u in [0, 1] of |d(u)|^2 for rows ``d`` (M, D, k) ascending in u; returns the
    minima (M,) and where (M,) they are."""
    f = _squared_norm(d)
    g = f[:, 1:] * np.arange(1, f.shape[1])
    roots = _critical_points(g)
    g2 = g[:, 1:] * np.arange(1, g.shape[1])
    polished = roots
    for _ in range(3):  # Newton on f' = 0
        with np.errstate(divide="ignore", invalid="ignore"):
            step = _horner(g, np.nan_to_num(polished)) / _horner(g2, np.nan_to_num(polished))
        polished = np.clip(polished - np.where(np.isfinite(step), step, 0.0), 0.0, 1.0)
    m = d.shape[0]
    u = np.concatenate([np.zeros((m, 1)), np.ones((m, 1)), roots, polished], axis=1)
    # Each candidate measured on d(u) itself, not on |d|^2's expanded coefficients: the
    # expansion cancels to the square of the motion, the direct value rounds by a few ulps of
    # the coordinates (planner.roundoff).
    uu = np.nan_to_num(u, nan=0.0)
    values = sum(_horner(d[:, axis], uu) ** 2 for axis in range(d.shape[1]))
    values = np.where(np.isnan(u), np.inf, values)
    at = np.argmin(values, axis=1)
    rows = np.arange(m)
    return values[rows, at], np.nan_to_num(u, nan=0.0)[rows, at]


# --- separation ------------------------------------------------------------------------------


def _candidate_pairs(lo: FloatArray, hi: FloatArray, reach: float) -> IndexArray:
    """Pairs (M, 2), i < j, whose control-point boxes (N, D) come within ``reach``."""
    n = lo.shape[0]
    if n <= ALL_PAIRS_MAX:
        pairs = np.stack(pair_indices(n), axis=1)
    else:
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        radius = reach + 2.0 * float(np.linalg.norm(half, axis=1).max())
        pairs = cKDTree(centre).query_pairs(radius, output_type="ndarray")
        if len(pairs) == 0:
            return np.zeros((0, 2), dtype=np.intp)
    i, j = pairs[:, 0], pairs[:, 1]
    gap = np.maximum(0.0, np.maximum(lo[i] - hi[j], lo[j] - hi[i]))
    return pairs[np.linalg.norm(gap, axis=1) < reach]


def _piece_candidates(lo: FloatArray, hi: FloatArray, reach: float) -> IndexArray:
    """Triples (piece, i, j), (M, 3), of pairs whose control-point boxes ``lo``/``hi``
    (P, N, D) come within ``reach`` on that piece: for a small swarm all pieces at once."""
    pieces, n = lo.shape[:2]
    if n <= ALL_PAIRS_MAX:
        i, j = pair_indices(n)
        gap = np.maximum(0.0, np.maximum(lo[:, i] - hi[:, j], lo[:, j] - hi[:, i]))
        at, m = np.nonzero(np.linalg.norm(gap, axis=2) < reach)
        return np.stack([at, i[m], j[m]], axis=1).astype(np.intp)
    found = [np.zeros((0, 3), dtype=np.intp)]
    for p in range(pieces):
        pairs = _candidate_pairs(lo[p], hi[p], reach)
        found.append(np.column_stack([np.full(len(pairs), p), pairs]).astype(np.intp))
    return np.concatenate(found)


def _pair_minima(
    trajectory: Trajectory, reach: float, deadline: float | None
) -> tuple[FloatArray, list[tuple[int, int]], FloatArray]:
    """Per piece (P,): the smallest distance among pairs whose boxes come within ``reach``
    (inf if none), that pair, and the local parameter u where it is reached. The candidate
    pairs of all pieces are measured together, in chunks of :data:`CHUNK_PAIRS` coefficients.

    Exact, with the roots found only where they can matter: a pair's squared distance on a
    piece is at least its smallest Bernstein coefficient and at most its value at either end,
    so a pair whose lower bound is above the smallest end value of its piece cannot hold that
    piece's minimum and is skipped."""
    cp = trajectory.control_points()  # (P, N, d+1, D)
    triples = _piece_candidates(cp.min(axis=2), cp.max(axis=2), reach)
    powers = np.arange(trajectory.degree + 1)
    scale = trajectory.durations[:, None] ** powers  # (P, d+1): monomial in local u
    to_bernstein = monomial_to_bernstein(2 * trajectory.degree).T
    step = max(1, CHUNK_PAIRS // (2 * (trajectory.degree + 1)))

    def diffs(rows: IndexArray) -> FloatArray:
        p, i, j = triples[rows].T
        return (trajectory.coefficients[p, i] - trajectory.coefficients[p, j]) * scale[p, None]

    lower = np.empty(len(triples))
    upper = np.empty(len(triples))
    for k in range(0, len(triples), step):
        _check_deadline(deadline)
        f = _squared_norm(diffs(np.arange(k, min(k + step, len(triples)))))
        lower[k : k + step] = (f @ to_bernstein).min(axis=1)
        upper[k : k + step] = np.minimum(f[:, 0], f.sum(axis=1))
    piece_upper = np.full(trajectory.pieces, np.inf)
    np.minimum.at(piece_upper, triples[:, 0], upper)
    need = np.flatnonzero(lower <= piece_upper[triples[:, 0]] * (1.0 + 1e-9) + 1e-300)
    d2 = np.full(len(triples), np.inf)
    u = np.zeros(len(triples))
    for k in range(0, len(need), step):
        _check_deadline(deadline)
        rows = need[k : k + step]
        d2[rows], u[rows] = min_squared_distance(diffs(rows))
    best = np.full(trajectory.pieces, np.inf)
    pair: list[tuple[int, int]] = [(-1, -1)] * trajectory.pieces
    at = np.zeros(trajectory.pieces)
    if len(triples):
        order = np.lexsort((d2, triples[:, 0]))  # by piece, then distance
        first = order[np.r_[True, np.diff(triples[order, 0]) != 0]]
        for m in first:
            p = int(triples[m, 0])
            best[p], pair[p], at[p] = np.sqrt(d2[m]), (int(triples[m, 1]), int(triples[m, 2])), u[m]
    return best, pair, at


def piece_separations(
    trajectory: Trajectory, reach: float, deadline: float | None = None
) -> FloatArray:
    """Smallest pair distance on each piece (P,) among pairs that can come within ``reach``
    (inf on a piece where none can). Euclidean: a 3D trajectory comes in the ellipsoid metric
    (:func:`metric_trajectory`)."""
    return _pair_minima(trajectory, reach, deadline)[0]


def pair_min_distance(
    trajectory: Trajectory, reach: float, deadline: float | None = None
) -> tuple[float, tuple[int, int, int] | None, float]:
    """Smallest pair distance over the trajectory among pairs whose boxes come within ``reach``:
    (distance, (piece, i, j), time in s) or (inf, None, nan)."""
    best, pair, at = _pair_minima(trajectory, reach, deadline)
    p = int(np.argmin(best))
    if not np.isfinite(best[p]):
        return float("inf"), None, float("nan")
    when = float(trajectory.times[p] + at[p] * trajectory.durations[p])
    return float(best[p]), (p, *pair[p]), when


# --- obstacles -------------------------------------------------------------------------------


def hull_polygon_distance(points: FloatArray, vertices: FloatArray) -> FloatArray:
    """Distance from the convex hull of each row of ``points`` (M, k, 2) to the simple polygon
    ``vertices`` (V, 2); (M,), 0 where they meet."""
    m, k, _ = points.shape
    i, j = np.triu_indices(k, 1) if k > 1 else (np.array([0]), np.array([0]))
    out = np.empty(m)
    step = max(1, CHUNK_PAIRS // max(1, len(i) * vertices.shape[0]))
    for s in range(0, m, step):
        pts = points[s : s + step]
        a = pts[:, i].reshape(-1, 2)
        b = pts[:, j].reshape(-1, 2)
        out[s : s + step] = segment_polygon_distance(a, b, vertices).reshape(len(pts), -1).min(1)
    # A polygon wholly inside a hull touches no segment: its first vertex is inside a fan
    # triangle (b_0, b_a, b_b). Strict signs; on an edge the segment distance is already 0.
    if k >= 3:
        q = vertices[0]
        fa, fb = np.triu_indices(k - 1, 1)
        p0 = points[:, None, 0, :]
        pa, pb = points[:, 1 + fa, :], points[:, 1 + fb, :]

        def side(u: FloatArray, v: FloatArray) -> FloatArray:
            return (v[..., 0] - u[..., 0]) * (q[1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (
                q[0] - u[..., 0]
            )

        s1, s2, s3 = side(p0, pa), side(pa, pb), side(pb, p0)
        inside = ((s1 > 0) & (s2 > 0) & (s3 > 0)) | ((s1 < 0) & (s2 < 0) & (s3 < 0))
        out[inside.any(axis=1)] = 0.0
    return out


def _refine(
    points: FloatArray,
    measure: Callable[[FloatArray], FloatArray],
    at_ends: Callable[[FloatArray], FloatArray],
    limit: float,
    upper: bool,
    depth: int,
    deadline: float | None,
) -> FloatArray:
    """Bounds (M,) on a quantity of Bézier curves (M, k, 2), refined by halving.

    ``measure`` bounds it over a curve from its control points (an upper bound of a maximum if
    ``upper``, else a lower bound of a minimum); ``at_ends`` gives its true values at the two ends
    (M, 2). A curve whose bound is past ``limit`` is halved (de Casteljau) and its bound becomes the
    worst over its halves, ``depth`` times, keeping only the halves still past; a curve with a true
    end value past the limit is a real violation and is left as it is."""
    sign = 1.0 if upper else -1.0  # work with "upper" throughout: flip a lower bound's sign

    def past(x: FloatArray) -> NDArray[np.bool_]:
        return sign * x > sign * limit

    bound = measure(points)
    active = np.flatnonzero(past(bound))
    leaves, owner = points[active], active
    done = np.full(bound.shape, -np.inf)  # worst (signed) bound of the halves already within
    for _ in range(depth):
        if leaves.shape[0] == 0 or 2 * leaves.shape[0] > MAX_LEAVES:
            break
        _check_deadline(deadline)
        violated = np.unique(owner[past(at_ends(leaves)).any(axis=1)])
        keep = ~np.isin(owner, violated)
        left, right = split_half(leaves[keep])
        leaves = np.concatenate([left, right])
        owner = np.concatenate([owner[keep], owner[keep]])
        value = sign * measure(leaves)
        refined = np.unique(owner)
        worst = done.copy()
        np.maximum.at(worst, owner, value)
        bound[refined] = sign * worst[refined]
        within = ~past(sign * value)
        np.maximum.at(done, owner[within], value[within])
        leaves, owner = leaves[~within], owner[~within]
    return bound


def piece_clearances(
    problem: Problem, trajectory: Trajectory, deadline: float | None = None, widen: float = 0.0
) -> FloatArray:
    """Lower bounds (P,) on the smallest robot-to-obstacle distance on each piece (inf if there
    are no obstacles). In 3D the distance to a prism is the horizontal one while in its band
    (:mod:`planner.prism`), the band ``widen`` m wider on both sides (a tracked robot's error)."""
    best = np.full(trajectory.pieces, np.inf)
    if not problem.obstacles:
        return best
    dim = trajectory.dim
    cp = trajectory.control_points().reshape(-1, trajectory.degree + 1, dim)
    for o in problem.obstacles:
        _check_deadline(deadline)
        if dim == 2:
            measure = partial(hull_polygon_distance, vertices=o.vertices)
            at_ends = partial(_end_distances, vertices=o.vertices)
        else:
            z_range = band(o.z_min, o.z_max, problem.robot.vertical, widen)
            measure = partial(
                hull_clearance,
                vertices=o.vertices,
                z_range=z_range,
                hull_distance=hull_polygon_distance,
            )
            at_ends = partial(_end_clearances, vertices=o.vertices, z_range=z_range)
        bound = _refine(
            cp,
            measure,
            at_ends,
            clearance_floor(
                problem.robot.radius,
                coordinate_scale(cp, o.vertices, radius=problem.robot.radius),
            ),
            False,
            OBSTACLE_DEPTH,
            deadline,
        )
        best = np.minimum(best, bound.reshape(trajectory.pieces, -1).min(axis=1))
    return best


def obstacle_clearance_bound(
    problem: Problem, trajectory: Trajectory, deadline: float | None = None
) -> float:
    """Lower bound on the smallest robot-to-obstacle distance over the trajectory (inf if none)."""
    return float(piece_clearances(problem, trajectory, deadline).min())


def _end_clearances(
    points: FloatArray, vertices: FloatArray, z_range: tuple[float, float]
) -> FloatArray:
    """Clearances (M, 2) of the two ends of Bézier curves (M, k, 3) from a prism."""
    ends = points[:, [0, -1]].reshape(-1, 3)
    return points_clearance(ends, vertices, z_range).reshape(-1, 2)


def _end_distances(points: FloatArray, vertices: FloatArray) -> FloatArray:
    """Distances (M, 2) from the two ends of Bézier curves (M, k, 2) to the polygon."""
    ends = points[:, [0, -1]].reshape(-1, 2)
    return points_polygon_distance(ends, vertices).reshape(-1, 2)


# --- speed and acceleration ------------------------------------------------------------------


def norm_bound(points: FloatArray, limit: float, deadline: float | None = None) -> FloatArray:
    """Upper bounds (M,) on |x(u)| over [0, 1] for Bézier curves with control points
    (M, k, D), refined by halving where the bound exceeds ``limit``."""
    if points.shape[1] == 0:
        return np.zeros(points.shape[0])
    return _refine(
        points,
        lambda x: np.linalg.norm(x, axis=2).max(axis=1),
        lambda x: np.linalg.norm(x[:, [0, -1]], axis=2),
        limit,
        True,
        LIMIT_DEPTH,
        deadline,
    )


# --- the certificate -------------------------------------------------------------------------


def metric_trajectory(problem: Problem, trajectory: Trajectory) -> Trajectory:
    """``trajectory`` in the ellipsoid metric of ``problem``'s robots (z times R / H: the same
    curve, scaled, on which separation is Euclidean); a planar trajectory itself."""
    if trajectory.dim == 2:
        return trajectory
    return Trajectory(
        trajectory.durations,
        problem.robot.metric_coefficients(trajectory.coefficients),
        trajectory.start_time,
    )


def certify_trajectory(
    problem: Problem, trajectory: Trajectory, deadline: float | None = None
) -> Certificate:
    """Check ``trajectory`` against ``problem`` in continuous time; see the module docstring."""
    r = problem.robot.radius
    v_lim, a_lim = problem.robot.max_speed, problem.robot.max_accel
    if trajectory.n != problem.n:
        return Certificate.refused(f"trajectory has {trajectory.n} robots, problem has {problem.n}")
    if trajectory.dim != problem.dim:
        return Certificate.refused(
            f"trajectory has {trajectory.dim} axes, problem has {problem.dim}"
        )
    _check_deadline(deadline)
    violations: list[str] = []
    t0, t1 = trajectory.times[0], trajectory.times[-1]
    ends = trajectory.evaluate(np.array([t0, t1]))
    start_err = float(np.linalg.norm(ends[0] - problem.starts, axis=1).max())
    goal_err = float(np.linalg.norm(ends[1] - problem.goals, axis=1).max())
    if start_err > POS_TOL:
        violations.append(f"the trajectory starts {start_err:.3g} m from the starts")
    if goal_err > POS_TOL:
        violations.append(f"the trajectory ends {goal_err:.3g} m from the goals")
    c = trajectory.coefficients
    dc = trajectory.derivative_coefficients(1)
    first_v = float(np.linalg.norm(dc[0, :, :, 0], axis=1).max())
    last_v = float(np.linalg.norm(_at_end(dc[-1], trajectory.durations[-1]), axis=1).max())
    if max(first_v, last_v) > REL_TOL * v_lim:
        violations.append(
            f"the trajectory does not start and end at rest ({first_v:.3g}, {last_v:.3g} m/s)"
        )
    if trajectory.pieces > 1:
        t = trajectory.durations[:-1, None, None]
        jump_p = _jump(c[:-1], c[1:], t)
        jump_v = _jump(dc[:-1], dc[1:], t)
        if jump_p > POS_TOL:
            violations.append(f"a position jumps {jump_p:.3g} m at a joint")
        if jump_v > REL_TOL * v_lim:
            violations.append(f"a velocity jumps {jump_v:.3g} m/s at a joint (not C1)")

    apart = metric_trajectory(problem, trajectory)
    sep, worst, when = pair_min_distance(apart, 2.0 * r, deadline)
    if not np.isfinite(sep) and problem.n > 1:
        # Nobody came near 2R: measure the true smallest separation for the report. It is no
        # larger than the closest pair at any breakpoint, so that distance bounds the search.
        reach = smallest_distance(apart.evaluate(apart.times))
        sep, worst, when = pair_min_distance(apart, reach * (1.0 + 1e-9), deadline)
    cp = trajectory.control_points()  # (P, N, d+1, D)
    if sep < separation_floor(r, coordinate_scale(apart.control_points(), radius=r)):
        k, i, j = worst if worst else (-1, -1, -1)
        violations.append(
            f"robots {i} and {j} come {sep:.10g} m apart (< 2R = {2 * r:.10g} m) on piece {k} "
            f"at t = {when:.4g} s"
        )

    clearance = obstacle_clearance_bound(problem, trajectory, deadline)
    vertices = [o.vertices for o in problem.obstacles]
    if clearance < clearance_floor(r, coordinate_scale(cp, *vertices, radius=r)):
        violations.append(f"a robot may come {clearance:.4g} m from an obstacle (< R = {r:.4g} m)")

    if problem.workspace is not None:
        # The curve lies in the hull of its control points, the box is convex.
        inside = problem.workspace.margin(cp)
        if inside < problem.workspace.floor(cp):
            violations.append(f"a robot may leave the workspace by {-inside:.4g} m")

    t = trajectory.durations[:, None, None, None]
    rows, dim = trajectory.pieces * trajectory.n, trajectory.dim
    vel = derivative_points(cp) / t if trajectory.degree >= 1 else np.zeros((rows, 0, dim))
    acc = derivative_points(vel) / t if trajectory.degree >= 2 else np.zeros((rows, 0, dim))
    speed = norm_bound(vel.reshape(rows, -1, dim), v_lim * (1.0 + REL_TOL), deadline)
    accel = norm_bound(acc.reshape(rows, -1, dim), a_lim * (1.0 + REL_TOL), deadline)
    vmax = float(speed.max()) if speed.size else 0.0
    amax = float(accel.max()) if accel.size else 0.0
    if vmax > v_lim * (1.0 + REL_TOL):
        violations.append(f"speed may reach {vmax:.4g} m/s > max_speed {v_lim:.4g}")
    if amax > a_lim * (1.0 + REL_TOL):
        violations.append(f"acceleration may reach {amax:.4g} m/s^2 > max_accel {a_lim:.4g}")
    return Certificate(
        ok=not violations,
        min_separation=sep,
        min_clearance=clearance,
        max_speed=vmax,
        max_accel=amax,
        start_error=start_err,
        goal_error=goal_err,
        violations=tuple(violations),
        worst_pair=worst,
    )


def _at_end(c: FloatArray, t: FloatArray | float) -> FloatArray:
    """Values at tau = t of coefficients (..., d+1) (Horner)."""
    out = np.zeros(c.shape[:-1])
    for k in range(c.shape[-1] - 1, -1, -1):
        out = out * t + c[..., k]
    return out


def _jump(before: FloatArray, after: FloatArray, t: FloatArray) -> float:
    """Largest |end of piece p - start of piece p+1| over robots and joints; ``before`` and
    ``after`` (P-1, N, D, d+1), ``t`` (P-1, 1, 1) the durations of the earlier pieces."""
    gap = _at_end(before, t) - after[..., 0]
    return float(np.linalg.norm(gap, axis=-1).max())
