"""The convex subproblem of sequential convex programming, shared by the SCP and NLP planners.

Decision variables are the waypoints ``x`` of shape (K+1, N, 2), flattened as
``(k * N + i) * 2 + d``, followed by one non-negative slack per separation constraint group.
Waypoints are uniformly spaced in time (``dt = T / K``) and emitted as the plan, so the limits are
imposed on exactly the quantities the certificate measures (docs/model.md section 6):

- speed ``|p[k+1] - p[k]| / dt`` and acceleration ``|p[k+1] - 2 p[k] + p[k-1]| / dt^2`` (with rest
  before the first and after the last segment, ``2 |p[1] - p[0]| / dt^2``) lie inside regular
  polygons inscribed in the limit discs, shrunk by a small margin, so every feasible point of the
  QP satisfies the true limits;
- every close pair (i, j) on segment k gets one separating direction ``n`` (unit, from the previous
  iterate) and ``n . (p_i - p_j) >= 2R`` at *both* ends of the segment; linear motion keeps the
  pair on its sides of the line for the whole segment, so a slack-free QP solution is collision-free
  in continuous time;
- likewise every robot segment near an obstacle gets one line separating it from the polygon,
  offset by R, at both ends; a concave obstacle is given as convex pieces (``Obstacle.pieces``),
  one line per piece, since a line that keeps a segment off a concave polygon's convex hull would
  shut the robot out of every bay of it.

Given the previous iterate's tracking error (:mod:`planner.tracking_margin`), a pair's rows also
keep the bound on its relative tracking error on that segment, a robot's obstacle rows its own,
and each waypoint's acceleration polygon is shrunk by the tracker's feedback there
(docs/model.md section 7.4).

Slacks (L1-penalised) keep every subproblem feasible; a solution is accepted only when the
certificate accepts it.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from planner.errors import SolverError
from planner.geometry import closest_approach, segment_polygon_distance
from planner.limit_polytope import turned_rows
from planner.prism import band, segments_clearance
from planner.problem import Problem
from planner.tracking_margin import TrackedError, pair_margins

log = logging.getLogger(__name__)

#: Sides of the polygons approximating the speed and acceleration discs.
POLYGON_SIDES = 8


@dataclass(frozen=True)
class QpSettings:
    """Margins and weights of the convex subproblem (dimensionless unless stated)."""

    limit_margin: float = 0.99  # speed and acceleration polygons shrunk to this fraction
    sep_margin: float = 1e-2  # separation demanded: 2R * (1 + sep_margin)
    obstacle_margin: float = 1e-2  # clearance demanded: R * (1 + obstacle_margin)
    pair_reach: float = 3.0  # constrain pairs closer than pair_reach * 2R on a segment
    obstacle_reach: float = 3.0  # constrain robot segments closer than obstacle_reach * R
    proximal: float = 1.0  # weight of |x - x_prev|^2 / R^2 against the acceleration cost
    slack_weight: float = 1e2  # weight of slack / R
    eps: float = 1e-4  # OSQP tolerances
    box_inset: float = 1e-2  # 3D: the workspace's box as the QP sees it, this many R inside
    # 3D: OSQP's initial step size rho (the plane keeps OSQP's default, 0.1): with the limit
    # polytopes' rows, 1.0 took a third to a half of the iterations on crossing columns.
    spatial_rho: float = 1.0
    max_iter: int = 4000  # OSQP iterations; an unfinished point is still a usable iterate


@dataclass(frozen=True)
class QpOutcome:
    """Waypoints ``x`` (K+1, N, D), largest slack (m), OSQP status and iteration count."""

    x: NDArray[Any]
    max_slack: float
    status: str
    iterations: int
    pair_rows: int
    obstacle_rows: int


def _col(
    k: NDArray[Any], i: NDArray[Any], d: int | NDArray[Any], n: int, dim: int = 2
) -> NDArray[Any]:
    return (k * n + i) * dim + d


def _polygon_rows(
    centres: NDArray[Any],
    stencil: list[tuple[int, float]],
    bound: float | NDArray[Any],
    theta: NDArray[Any],
) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any]]:
    """Rows ``c_m . sum_s coeff_s p[k + off_s, i] <= bound cos(pi/M)`` for every centre k,
    robot i and side m: a regular M-gon inscribed in the disc of radius ``bound`` (a number, or
    one per centre and robot, (len(centres), N)), turned so that one vertex points along
    ``theta`` (len(centres), N) radians (the expected direction, where the polygon then loses
    nothing). Returns (row, col, value, h) in COO form."""
    m = POLYGON_SIDES
    n = theta.shape[1]
    grid = np.meshgrid(np.arange(centres.size), np.arange(n), np.arange(m), indexing="ij")
    kk, ii, mm = (g.ravel() for g in grid)
    ang = theta[kk, ii] + np.pi / m + 2.0 * np.pi * mm / m
    c = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    kc = centres[kk]
    row = np.arange(kk.size)
    rows, cols, vals = [], [], []
    for off, coeff in stencil:
        for d in (0, 1):
            rows.append(row)
            cols.append(_col(kc + off, ii, d, n))
            vals.append(coeff * c[:, d])
    h = np.broadcast_to(bound, theta.shape)[kk, ii] * math.cos(math.pi / m)
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), h


def _directions(vec: NDArray[Any], fallback: NDArray[Any]) -> NDArray[Any]:
    """Angles (..., N) of ``vec`` (..., N, 2), ``fallback`` angles where ``vec`` is ~0."""
    ang = np.arctan2(vec[..., 1], vec[..., 0])
    small = np.linalg.norm(vec, axis=-1) < 1e-9
    return np.where(small, np.broadcast_to(fallback, ang.shape), ang)


def _acceleration_operator(k_steps: int, n: int, dim: int = 2) -> sp.csr_matrix:
    """Sparse D with (D x) = dt^2 * acceleration at every waypoint and coordinate, rest-padded."""
    rows, cols, vals = [], [], []
    grid = np.meshgrid(np.arange(k_steps + 1), np.arange(n), indexing="ij")
    kk, ii = (g.ravel() for g in grid)
    for d in range(dim):
        r = _col(kk, ii, d, n, dim)
        for off, coeff in ((-1, 1.0), (0, -2.0), (1, 1.0)):
            kn = kk + off
            ok = (kn >= 0) & (kn <= k_steps)
            rows.append(r[ok])
            cols.append(_col(kn[ok], ii[ok], d, n, dim))
            # At the ends the missing neighbour is the robot itself at rest, over a mean step
            # of dt/2: 2 (p[1] - p[0]) and 2 (p[K-1] - p[K]).
            end = (kk[ok] == 0) | (kk[ok] == k_steps)
            c = np.where(end, 2.0 * (-1.0 if off == 0 else 1.0), coeff)
            vals.append(c)
    size = (k_steps + 1) * n * dim
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(size, size)
    )


def close_pairs(
    x: NDArray[Any], reach: float
) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any]]:
    """(segment k, i, j, closest approach) for every pair closer than ``reach`` on a segment of
    the waypoints ``x`` (K+1, N, 2)."""
    k_steps, n = x.shape[0] - 1, x.shape[1]
    ks, iis, jjs, ds = [], [], [], []
    for k in range(k_steps):
        a, b = x[k], x[k + 1]
        mid = 0.5 * (a + b)
        half = 0.5 * np.linalg.norm(b - a, axis=1)
        if n <= 40:
            pairs = np.stack(np.triu_indices(n, 1), axis=1)
        else:
            pairs = cKDTree(mid).query_pairs(reach + 2.0 * float(half.max()), output_type="ndarray")
        if len(pairs) == 0:
            continue
        i, j = pairs[:, 0], pairs[:, 1]
        d = closest_approach(a[i] - a[j], (b[i] - a[i]) - (b[j] - a[j]))
        keep = d < reach
        ks.append(np.full(int(keep.sum()), k))
        iis.append(i[keep])
        jjs.append(j[keep])
        ds.append(d[keep])
    if not ks:
        e = np.zeros(0, dtype=int)
        return e, e, e, np.zeros(0)
    return np.concatenate(ks), np.concatenate(iis), np.concatenate(jjs), np.concatenate(ds)


def _unit(v: NDArray[Any]) -> tuple[NDArray[Any], NDArray[Any]]:
    norm = np.linalg.norm(v, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / norm[..., None], norm


def pair_normals(
    x: NDArray[Any], k: NDArray[Any], i: NDArray[Any], j: NDArray[Any]
) -> NDArray[Any]:
    """Separating directions (M, 2) for pairs (i, j) on segments k of ``x`` (K+1, N, 2).

    The direction of p_i - p_j at the pair's closest approach; on the first and last segment the
    direction at the fixed start or goal (so the fixed end satisfies its own constraint). When
    the pair coincides, the relative velocity turned by +90 degrees (every pair passes on the same
    side; in 3D its horizontal part about the vertical) or, failing that, the x axis. In 3D ``x``
    is in the metric's coordinates (z times R / H) and so are the directions.
    """
    k_steps = x.shape[0] - 1
    a0, a1 = x[k, i] - x[k, j], x[k + 1, i] - x[k + 1, j]
    dv = a1 - a0
    vv = np.einsum("ij,ij->i", dv, dv)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(vv > 0, -np.einsum("ij,ij->i", a0, dv) / vv, 0.5)
    s = np.clip(s, 0.0, 1.0)
    s = np.where(k == 0, 0.0, np.where(k == k_steps - 1, 1.0, s))
    d = a0 + s[:, None] * dv
    n, norm = _unit(d)
    tiny = norm < 1e-9
    if tiny.any():
        level = [np.zeros(dv.shape[0])] * (dv.shape[1] - 2)  # 3D: turned about the vertical
        perp = np.stack([-dv[:, 1], dv[:, 0], *level], axis=1)
        pn, pnorm = _unit(perp)
        fallback = np.where((pnorm > 1e-12)[:, None], pn, np.eye(dv.shape[1])[:1])
        n = np.where(tiny[:, None], fallback, n)
    return n


def obstacle_halfplanes(
    a: NDArray[Any], b: NDArray[Any], vertices: NDArray[Any]
) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any]]:
    """A line ``n . p = c`` with the convex polygon (V, 2) on the side ``n . p <= c`` for each
    segment a-b ((M, 2) each): normals (M, 2), offsets (M,), and the segment-polygon distances
    (M,). The line is sound for any polygon (``c`` is a maximum over its vertices) but tight
    only for a convex one.

    Separated segments get the direction of their closest points; segments touching the polygon
    get the edge normal they are least deep behind.
    """
    v0 = vertices
    v1 = np.roll(vertices, -1, axis=0)
    e = v1 - v0
    edge_n, _ = _unit(np.stack([e[:, 1], -e[:, 0]], axis=1))  # outward for CCW
    edge_c = np.einsum("ij,ij->i", edge_n, v0)
    # Candidates: endpoint a or b to each edge, each vertex to the segment.
    cands_seg, cands_poly, dists = [], [], []
    for p in (a, b):
        ab = e[None]
        ap = p[:, None, :] - v0[None]
        t = np.clip(np.einsum("mvd,mvd->mv", ap, ab) / np.einsum("vd,vd->v", e, e)[None], 0, 1)
        q = v0[None] + t[..., None] * ab
        cands_seg.append(np.broadcast_to(p[:, None, :], q.shape))
        cands_poly.append(q)
        dists.append(np.linalg.norm(p[:, None, :] - q, axis=-1))
    sd = b - a
    ss = np.maximum(np.einsum("md,md->m", sd, sd), 1e-300)
    t = np.clip(np.einsum("mvd,md->mv", v0[None] - a[:, None, :], sd) / ss[:, None], 0, 1)
    q = a[:, None, :] + t[..., None] * sd[:, None, :]
    cands_seg.append(q)
    cands_poly.append(np.broadcast_to(v0[None], q.shape))
    dists.append(np.linalg.norm(q - v0[None], axis=-1))
    seg_pts = np.concatenate(cands_seg, axis=1)
    poly_pts = np.concatenate(cands_poly, axis=1)
    dist = np.concatenate(dists, axis=1)
    best = np.argmin(dist, axis=1)
    m = np.arange(a.shape[0])
    dmin = dist[m, best]
    n, _ = _unit(seg_pts[m, best] - poly_pts[m, best])
    # Segments crossing or inside: depth behind each edge, take the shallowest edge.
    score = np.minimum(a @ edge_n.T, b @ edge_n.T) - edge_c[None]  # (M, V)
    inside_like = (dmin < 1e-9) | (score.max(axis=1) <= 0)
    true_d = segment_polygon_distance(a, b, vertices)
    use_edge = inside_like | (true_d <= 0)
    e_best = np.argmax(score, axis=1)
    n = np.where(use_edge[:, None], edge_n[e_best], n)
    c = (n @ vertices.T).max(axis=1)
    return n, c, true_d


def limit_rows(
    problem: Problem,
    x_prev: NDArray[Any],
    travel: NDArray[Any],
    dt: float,
    lim: float,
    headroom: NDArray[Any] | None = None,
) -> list[tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any]]]:
    """COO rows (row, col, value, h) keeping the speed and acceleration of the robots of
    ``x_prev`` (K+1, M, D) inside polygons inscribed in ``lim`` times the limit discs (D = 2)
    or polytopes inscribed in the limit balls (D = 3, :mod:`planner.limit_polytope`), turned
    along the previous iterate's directions (where it does not move: ``travel``, (M,) angles in
    the plane, (M, 3) directions in space, zero keeping the polytope unturned).
    ``headroom`` (K+1, M) m/s^2, if given, is kept free below the acceleration limit at every
    waypoint (the tracker's feedback, :meth:`planner.tracking_margin.TrackedError.headroom`),
    but never more than half of it."""
    k_steps = x_prev.shape[0] - 1
    v_bound = problem.robot.max_speed * dt * lim
    a_max = problem.robot.max_accel * lim
    if headroom is None:
        a_bound: float | NDArray[Any] = a_max * dt * dt
    else:
        a_bound = np.maximum(a_max - headroom, 0.5 * a_max) * dt * dt
    spatial = x_prev.shape[-1] == 3
    expected = _expected if spatial else _directions
    rows = _polytope_rows if spatial else _polygon_rows
    seg_dir = expected(np.diff(x_prev, axis=0), travel)  # (K, M) angles or (K, M, 3)
    acc_dir = expected(x_prev[2:] - 2.0 * x_prev[1:-1] + x_prev[:-2], travel)  # (K-1, M[, 3])
    inner = _rows(a_bound, 1, -1)
    first, last = 0.5 * _rows(a_bound, 0, 1), 0.5 * _rows(a_bound, -1, None)
    return [
        rows(np.arange(k_steps), [(0, -1.0), (1, 1.0)], v_bound, seg_dir),
        rows(np.arange(1, k_steps), [(-1, 1.0), (0, -2.0), (1, 1.0)], inner, acc_dir),
        rows(np.array([0]), [(0, -1.0), (1, 1.0)], first, seg_dir[:1]),
        rows(np.array([k_steps]), [(-1, -1.0), (0, 1.0)], last, seg_dir[-1:]),
    ]


def _polytope_rows(
    centres: NDArray[Any],
    stencil: list[tuple[int, float]],
    bound: float | NDArray[Any],
    direction: NDArray[Any],
) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any]]:
    """3D :func:`_polygon_rows`: rows ``n_f . sum_s coeff_s p[k + off_s, i] <= bound c_f`` for
    every centre k, robot i and facet f of the polytope inscribed in the ball of radius
    ``bound`` (:func:`planner.limit_polytope.turned_rows`), turned so that one vertex points
    along ``direction`` (len(centres), N, 3). Returns (row, col, value, h) in COO form."""
    n = direction.shape[1]
    normals, offsets = turned_rows(direction.reshape(-1, 3))  # (C * N, F, 3), (F,)
    f = offsets.size
    grid = np.meshgrid(np.arange(centres.size), np.arange(n), np.arange(f), indexing="ij")
    kk, ii, ff = (g.ravel() for g in grid)
    c = normals[kk * n + ii, ff]  # (C * N * F, 3)
    kc = centres[kk]
    row = np.arange(kk.size)
    rows, cols, vals = [], [], []
    for off, coeff in stencil:
        for d in range(3):
            rows.append(row)
            cols.append(_col(kc + off, ii, d, n, 3))
            vals.append(coeff * c[:, d])
    h = np.broadcast_to(bound, direction.shape[:2])[kk, ii] * offsets[ff]
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), h


def _expected(vec: NDArray[Any], fallback: NDArray[Any]) -> NDArray[Any]:
    """3D :func:`_directions`: ``vec`` (..., N, 3), ``fallback`` (N, 3) where ``vec`` is ~0."""
    small = np.linalg.norm(vec, axis=-1) < 1e-9
    return np.where(small[..., None], np.broadcast_to(fallback, vec.shape), vec)


def prism_planes(
    a: NDArray[Any],
    b: NDArray[Any],
    vertices: NDArray[Any],
    z_span: tuple[float, float],
    radius: float,
    height: float,
) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any]]:
    """A plane ``n . p = c`` (true coordinates, ``|n| = 1``) with the prism ``vertices`` (V, 2)
    x ``z_span`` on the side ``n . p <= c`` for each segment a-b ((M, 3) each), and the support
    ``R |n_xy| + H |n_z|`` of the robot's cylinder (radius R, half-height H) along ``n``: normals
    (M, 3), offsets (M,), supports (M,).

    A centre with ``n . p >= c + support`` is outside the prism grown by the cylinder, which is
    the set of centres a prism refuses (:mod:`planner.prism`). Three candidates: the
    horizontal line of :func:`obstacle_halfplanes` (support R), the top ``z = z_max`` (normal
    up, support H) and the floor ``z = z_min`` (down, H) where they are finite; each segment
    takes the one its worse end clears by most."""
    nh, ch, _ = obstacle_halfplanes(a[:, :2], b[:, :2], vertices)
    z_min, z_max = z_span
    m = a.shape[0]
    scores = np.stack(
        [
            np.minimum(np.einsum("md,md->m", nh, a[:, :2]), np.einsum("md,md->m", nh, b[:, :2]))
            - ch
            - radius,
            np.minimum(a[:, 2], b[:, 2]) - z_max - height,
            z_min - height - np.maximum(a[:, 2], b[:, 2]),
        ],
        axis=1,
    )
    pick = np.argmax(scores, axis=1)  # an infinite top or floor scores -inf
    normals = np.zeros((m, 3))
    normals[:, :2] = np.where((pick == 0)[:, None], nh, 0.0)
    normals[:, 2] = np.where(pick == 1, 1.0, np.where(pick == 2, -1.0, 0.0))
    offsets = np.where(pick == 0, ch, np.where(pick == 1, z_max, -z_min))
    supports = np.where(pick == 0, radius, height)
    return normals, offsets, supports


def _rows(bound: float | NDArray[Any], lo: int, hi: int | None) -> float | NDArray[Any]:
    """Waypoints ``lo:hi`` of a per-waypoint ``bound`` (a number stays a number)."""
    return bound if isinstance(bound, float) else bound[lo:hi]


def separation_rhs(
    x_prev: NDArray[Any],
    kp: NDArray[Any],
    ip: NDArray[Any],
    jp: NDArray[Any],
    normals: NDArray[Any],
    radius: float,
    margin: float,
    extra: NDArray[Any] | None = None,
) -> NDArray[Any]:
    """The separation ``n . (p_i - p_j)`` demanded of each pair (segment ``kp``, robots ``ip``,
    ``jp``) at the segment's free ends: ``2R (1 + margin)`` plus the pair's ``extra`` (m, the
    tracking margin, if given), but on a segment touching the fixed
    start or goal no more than ``(1 + margin / 10)`` times what that fixed end provides (nor
    less than 2R times that): the segment keeps the smaller of its two ends, so a pair that
    starts touching may end its first segment no closer than it began, with a margin OSQP's
    tolerance cannot eat."""
    k_steps = x_prev.shape[0] - 1
    rhs = np.full(kp.size, 2.0 * radius * (1.0 + margin))
    if extra is not None:
        rhs = rhs + extra
    for end, fixed_k in ((0, 0), (1, k_steps)):
        kk = kp + end
        at = kk == fixed_k
        if at.any():
            dfix = np.einsum(
                "md,md->m", normals[at], x_prev[kk[at], ip[at]] - x_prev[kk[at], jp[at]]
            )
            floor = np.maximum(dfix, 2.0 * radius) * (1.0 + 0.1 * margin)
            rhs[at] = np.minimum(rhs[at], floor)
    return rhs


def solve_subproblem(
    problem: Problem,
    x_prev: NDArray[Any],
    horizon: float,
    settings: QpSettings,
    time_limit: float,
    tracking: TrackedError | None = None,
) -> QpOutcome:
    """One convex subproblem around ``x_prev`` (K+1, N, D) for makespan ``horizon`` (s).

    ``tracking``, if given, is the tracker's error on ``x_prev`` (:mod:`planner.tracking_margin`):
    every pair then keeps, on top of 2R, the bound on its relative tracking error on that
    segment, every robot that bound on its own error from obstacles, and every waypoint's
    acceleration the tracker's feedback free below the limit (so that the command does not
    saturate and the bound stays the tracker's).

    In 3D (docs/model.md section 6.6) the pairs' rows are in the ellipsoid metric, the obstacles'
    planes keep the robots off the prisms, the limits are polytopes inscribed in balls and every
    inner waypoint stays in the workspace's box.

    Raises :class:`SolverError` with OSQP's status if OSQP returns no usable point.
    """
    k_steps, n, dim = x_prev.shape[0] - 1, x_prev.shape[1], x_prev.shape[2]
    r = problem.robot.radius
    dt = horizon / k_steps
    nx = (k_steps + 1) * n * dim
    lim = settings.limit_margin

    g_rows, g_cols, g_vals, h_parts = [], [], [], []
    row0 = 0

    def add(rr: NDArray[Any], cc: NDArray[Any], vv: NDArray[Any], hh: NDArray[Any]) -> None:
        nonlocal row0
        g_rows.append(rr + row0)
        g_cols.append(cc)
        g_vals.append(vv)
        h_parts.append(hh)
        row0 += hh.size

    headroom = tracking.headroom() if tracking is not None else None
    delta = problem.goals - problem.starts  # where a robot does not move: its line's way
    travel = _directions(delta, np.zeros(n)) if dim == 2 else delta
    for part in limit_rows(problem, x_prev, travel, dt, lim, headroom):
        add(*part)

    # Separation: one slack per (pair, segment), two rows (both segment ends). In 3D the rows
    # are on the scaled coordinates, n . S (p_i - p_j), still linear in p.
    n_slack = 0
    scaled = problem.robot.metric(x_prev)  # x_prev itself in the plane
    kp, ip, jp, _ = close_pairs(scaled, settings.pair_reach * 2.0 * r)
    pair_rows = 0
    if kp.size:
        normals = pair_normals(scaled, kp, ip, jp)
        extra = pair_margins(tracking, kp, ip, jp) if tracking is not None else None
        if extra is not None and dim != 2:
            extra = extra * problem.robot.error_gain(dim)  # a true error's scaled length
        rhs = separation_rhs(scaled, kp, ip, jp, normals, r, settings.sep_margin, extra)
        coeff = normals if dim == 2 else normals * problem.robot.metric(np.ones(dim))
        slack_idx = nx + np.arange(kp.size)
        n_slack = kp.size
        for end in (0, 1):
            kk = kp + end
            free = (kk != 0) & (kk != k_steps)
            m = int(free.sum())
            rr = np.arange(m)
            nn = coeff[free]
            rows = [rr] * (2 * dim + 1)
            cols = [
                *(_col(kk[free], ip[free], d, n, dim) for d in range(dim)),
                *(_col(kk[free], jp[free], d, n, dim) for d in range(dim)),
                slack_idx[free],
            ]
            vals = [*(-nn[:, d] for d in range(dim)), *(nn[:, d] for d in range(dim)), -np.ones(m)]
            add(np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), -rhs[free])
            pair_rows += m

    # Obstacles: one slack per (robot, segment, convex piece of an obstacle), two rows. The
    # separating line is sound for any polygon but tight only for a convex one, so a concave
    # obstacle is kept out piece by piece (their union is the polygon). In 3D a piece is a
    # prism and the line a plane (:func:`prism_planes`).
    obstacle_rows = 0
    own = tracking.robot_bound() if tracking is not None else None
    for obstacle, piece in ((o, p) for o in problem.obstacles for p in o.convex_parts):
        a = x_prev[:-1].copy()
        b = x_prev[1:].copy()
        # First and last segment: the line must hold at the fixed start or goal, so take it
        # from that point alone.
        b[0] = a[0]
        a[-1] = b[-1]
        a, b = a.reshape(-1, dim), b.reshape(-1, dim)
        if dim == 2:
            nrm, c, dist = obstacle_halfplanes(a, b, piece)
            near = np.flatnonzero(dist < settings.obstacle_reach * r)
            if near.size == 0:
                continue
            nn, c_near, support = nrm[near], c[near], np.full(near.size, r)
        else:
            height = problem.robot.vertical
            widen = (settings.obstacle_reach - 1.0) * height
            z_span = (obstacle.z_min, obstacle.z_max)
            dist = segments_clearance(a, b, piece, band(*z_span, height, widen))
            near = np.flatnonzero(dist < settings.obstacle_reach * r)
            if near.size == 0:
                continue
            nn, c_near, support = prism_planes(a[near], b[near], piece, z_span, r, height)
        kk0, ii = np.divmod(near, n)
        cc = c_near + support * (1.0 + settings.obstacle_margin)
        if own is not None:
            cc = cc + own[kk0, ii]
        fixed_end = (kk0 == 0) | (kk0 == k_steps - 1)
        if fixed_end.any():
            have = np.einsum("md,md->m", nn, a[near]) - c_near
            cc = np.where(
                fixed_end, c_near + np.minimum(cc - c_near, np.maximum(have, support)), cc
            )
        slack_idx = nx + n_slack + np.arange(near.size)
        n_slack += near.size
        for end in (0, 1):
            kk = kk0 + end
            free = (kk != 0) & (kk != k_steps)
            m = int(free.sum())
            rr = np.arange(m)
            add(
                np.concatenate([rr] * (dim + 1)),
                np.concatenate(
                    [*(_col(kk[free], ii[free], d, n, dim) for d in range(dim)), slack_idx[free]]
                ),
                np.concatenate([*(-nn[free, d] for d in range(dim)), -np.ones(m)]),
                -cc[free],
            )
            obstacle_rows += m

    nv = nx + n_slack
    G = sp.csc_matrix(
        (np.concatenate(g_vals), (np.concatenate(g_rows), np.concatenate(g_cols))), shape=(row0, nv)
    )
    h = np.concatenate(h_parts)

    # 3D: every inner waypoint in the workspace's box, a little inside it for OSQP's tolerance,
    # then clipped to it (a box is convex: the segments between stay inside).
    room = problem.workspace if dim != 2 else None
    box = None
    if room is not None:
        inset = np.minimum(settings.box_inset * r, 0.25 * (room.hi - room.lo))
        box = (room.lo + inset, room.hi - inset)
    sol, status, iters = solve_proximal_qp(
        problem, settings, G, h, x_prev, n_slack, dt, time_limit, box
    )
    x = sol[:nx].reshape(k_steps + 1, n, dim).copy()
    x[0] = x_prev[0]
    x[-1] = x_prev[-1]
    if room is not None:
        x[1:-1] = np.clip(x[1:-1], room.lo, room.hi)
    max_slack = float(sol[nx:].max()) if n_slack else 0.0
    return QpOutcome(x, max_slack, status, iters, pair_rows, obstacle_rows)


def solve_proximal_qp(
    problem: Problem,
    settings: QpSettings,
    G: sp.csc_matrix,
    h: NDArray[Any],
    prev: NDArray[Any],
    n_slack: int,
    dt: float,
    time_limit: float,
    box: tuple[NDArray[Any], NDArray[Any]] | None = None,
) -> tuple[NDArray[Any], str, int]:
    """One SCP step's QP over waypoints ``prev`` (K+1, m, D) and ``n_slack`` slacks: minimise the
    squared discrete accelerations (scaled by ``max_accel * dt**2``) plus a proximal term that
    keeps the step near ``prev`` plus the slacks' penalty, subject to ``G [x; s] <= h``, the
    first and last waypoints fixed at ``prev``'s, the inner ones in ``box`` (lo, hi (D,)) if
    given, and the slacks non-negative. Returns OSQP's point, status and iterations
    (:func:`run_osqp`)."""
    k_steps, m, dim = prev.shape[0] - 1, prev.shape[1], prev.shape[2]
    ny = prev.size
    r = problem.robot.radius
    D = _acceleration_operator(k_steps, m, dim)
    w_acc = 1.0 / (problem.robot.max_accel * dt * dt) ** 2
    w_prox = settings.proximal / r**2
    P_pos = (2.0 * w_acc) * (D.T @ D) + (2.0 * w_prox) * sp.eye(ny)
    P = sp.block_diag([P_pos, sp.csc_matrix((n_slack, n_slack))], format="csc")
    yp = prev.reshape(-1)
    q = np.concatenate([-2.0 * w_prox * yp, np.full(n_slack, settings.slack_weight / r)])
    lb = np.full(ny + n_slack, -np.inf)
    ub = np.full(ny + n_slack, np.inf)
    if box is not None:
        inner = slice(m * dim, k_steps * m * dim)
        lb[inner] = np.tile(box[0], (k_steps - 1) * m)
        ub[inner] = np.tile(box[1], (k_steps - 1) * m)
    for kf in (0, k_steps):
        sl = slice(kf * m * dim, (kf + 1) * m * dim)
        lb[sl] = yp[sl]
        ub[sl] = yp[sl]
    lb[ny:] = 0.0
    init = np.concatenate([yp, np.zeros(n_slack)])
    rho = None if dim == 2 else settings.spatial_rho
    return run_osqp(qpsolvers.Problem(P, q, G, h, lb=lb, ub=ub), init, settings, time_limit, rho)


def run_osqp(
    qp: qpsolvers.Problem,
    init: NDArray[Any],
    settings: QpSettings,
    time_limit: float,
    rho: float | None = None,
) -> tuple[NDArray[Any], str, int]:
    """OSQP's point, status and iteration count for ``qp``, warm-started at ``init``; ``rho``, if
    given, OSQP's initial step size (else its default).

    Raises :class:`SolverError` with OSQP's status if OSQP returns no usable point.
    """
    step = {} if rho is None else {"rho": rho}
    sol = qpsolvers.solve_problem(
        qp,
        solver="osqp",
        initvals=init,
        eps_abs=settings.eps,
        eps_rel=settings.eps,
        polishing=True,
        raise_error=False,
        max_iter=settings.max_iter,
        time_limit=max(time_limit, 1e-3),
        verbose=False,
        **step,
    )
    info = sol.extras.get("info") if sol.extras else None
    status = str(getattr(info, "status", "unknown"))
    iters = int(getattr(info, "iter", 0))
    if sol.x is None or not np.all(np.isfinite(sol.x)) or "infeasible" in status:
        raise SolverError("osqp", status, f"OSQP returned no usable point (status {status!r})")
    return np.asarray(sol.x), status, iters
