"""The flown curve, optimised: per robot a C2 piecewise Bézier curve found by a sequence of
convex QPs (docs/model.md, "The flown curve, optimised").

Variables. P pieces of equal duration h = T / P share their breakpoints across the N robots;
robot i on piece p is a Bézier curve of degree d >= 5 with control points c[p, i, 0..d]. With
equal durations, C2 at a joint fixes the first three control points of a piece from the last
three of the one before:

    c[p+1, 0] = c[p, d],   c[p+1, 1] = 2 c[p, d] - c[p, d-1],
    c[p+1, 2] = c[p, d-2] - 4 c[p, d-1] + 4 c[p, d],

and rest at the ends fixes c[0, 0..2] at the start and c[P-1, d-2..d] at the goal. So the free
variables are z = c[p, i, 3..d] (P N (d - 2) points), every control point is a fixed sparse
linear image of z (``c = E z + e``), and every curve this module emits is C2 exactly, whatever
the solver's accuracy. Per iteration, slacks s >= 0: one per piece and robot shared by its
limit rows, one per separation or obstacle group, so every QP is feasible from any iterate.

Objective. The integral of the squared jerk over every piece (a quadratic form in the control
points through the Gram matrix of the Bernstein basis) times ``jerk_weight h^2 / (a_max^2 T)``,
plus ``proximal |z - z_prev|^2 / R^2`` and ``slack_weight * s``. Every row is divided by its own
bound (limit rows by theirs, separation rows by 2R, obstacle rows by R), so OSQP's tolerance and
the slacks are relative; a step is judged on its true excess, row by row, not on OSQP's slacks.

Constraints, all linear in z (the previous iterate fixes every direction):
- trust region: every coordinate of every control point within ``trust * R`` of the previous
  iterate (bounds on z, rows on the three points the joints fix);
- speed: the hodograph's control points ``(d / h) (c[k+1] - c[k])`` inside a regular
  ``sides``-gon inscribed in the disc of radius ``limit_margin * v_max``, one vertex along that
  control point's previous direction; acceleration likewise with
  ``(d (d-1) / h^2) (c[k+2] - 2 c[k+1] + c[k])`` and ``a_max``;
- separation: for every pair (i, j) and piece p that can come within 2R after the step, a unit
  n from the previous iterate (the direction of the point of the convex hull of the relative
  control points ``c[p,i,k] - c[p,j,k]`` closest to the origin, the line that separates them
  best) and ``n . (c[p,i,k] - c[p,j,k]) + s >= 2R (1 + sep_margin)`` for every k;
- obstacles: for every robot, piece and convex part of an obstacle it can reach, a line from
  the separating axes of the control points and the part and
  ``n . c[p,i,k] + s >= max_v n . v + R (1 + obstacle_margin)`` for every k.

Why a slack-free solution is safe in continuous time: on a piece, p_i(t) - p_j(t) is a Bézier
curve whose control points are the differences of the two robots' control points, so it lies in
their convex hull, which lies in the half-plane ``n . x >= 2R``: the pair is at least 2R apart
for the whole piece. A robot's curve lies in the hull of its control points, which lies on the
far side of a line R from the obstacle part. The derivative of a Bézier curve is a Bézier curve
with the hodograph's control points, so it lies in their hull, inside the polygon, inside the
limit disc. The pairs left out cannot come within 2R: the trust region keeps every control point
of the step within a known distance of the previous one, so a pair whose control-point boxes,
grown by that distance, stay 2R apart cannot touch (a k-d tree over the boxes finds the rest).
Whatever the argument, a curve is used only if :func:`planner.smooth.certify_trajectory` passes it.

In 3D (docs/model.md, "The curve optimiser in space"): the pairs, their normals, the trust
region (``trust * R`` per scaled coordinate), the proximal term and the pruning are in the
ellipsoid metric, ``n . S (c[p,i,k] - c[p,j,k]) >= 2R (1 + sep_margin)`` with ``S = diag(1, 1,
R / H)`` (the scaled relative curve lies in the hull of the scaled relative control points); a
prism gets ``n . c[p,i,k] >= max_v n . v + (R |n_xy| + H |n_z|)(1 + obstacle_margin)``, the
support function of the prism grown by the robot's cylinder (outside it a centre clears the
prism: :mod:`planner.smooth.optimise_spatial`); the workspace bounds every control point; the
limit rows are the polytope of :func:`planner.limit_polytope.turned_rows` (48 rows a point),
``spatial_rows``, ``spatial_min_pieces`` and ``spatial_max_rows`` set the pieces by those rows.

Solving. One OSQP solver (:class:`WarmSolver`) serves the whole search: each QP starts from the
last one's primal and dual point, row by row where the rows stand for the same constraint.

Retiming. A step whose separation and obstacle rows hold is safe at any horizon (the paths do
not depend on time), so it is a curve even when its limits do not hold yet: slowed uniformly
(every duration times lambda >= 1, :func:`retimed`) until its hodograph bounds are within the
limits, certified, and kept if shorter than the best.

Search. Warm start from the certified linear plan (its motion time-scaled to the horizon, the
separating lines from the hull of its relative positions in each piece's window); the horizon
starts at the linear plan's makespan (at least ``first_factor`` times the rest-to-rest bound: the
hull bounds cost a few per cent, so a horizon closer to the bound is never reached), grows by
``growth`` until some curve certifies, and is then bisected between the longest horizon whose
iterates missed its limits and the best curve's makespan, each warm-started from the best curve
(the same control points at a shorter horizon are the same paths: only the limits change). The
best certified curve is kept (anytime); at the deadline :class:`planner.errors.TimeLimitError`
stops the search (OSQP gets the time left as its own limit) and :func:`optimise_curve` returns
the best so far.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from functools import lru_cache
from math import comb
from typing import Any, Protocol

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from planner._types import FloatArray
from planner.bounds import makespan_lower_bound
from planner.certificate import Certificate
from planner.errors import SolverError, TimeLimitError
from planner.limit_polytope import turned_rows, unit_polytope
from planner.problem import Plan, Problem
from planner.smooth.certify import certify_trajectory
from planner.smooth.optimise_spatial import (
    body_support,
    perpendicular,
    prism_near,
    prism_planes,
    triangle_points,
)
from planner.smooth.trajectory import Trajectory

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CurveSettings:
    """The curve optimiser's knobs (dimensionless unless stated)."""

    degree: int = 5
    piece_s: float = 0.5  # pieces aim at this duration (s) ...
    min_pieces: int = 10
    piece_variables: int = 1800  # ... or more, while the QP has at most this many free variables
    max_variables: int = 5000  # a QP with more cannot be set up in time: fewer pieces, or none
    max_pieces: int = 30  # ... and are never more than this (a Crazyflie holds 31)
    spatial_rows: int = 20000  # in 3D, pieces for at most this many limit rows (48 a point) ...
    spatial_min_pieces: int = 6  # ... but at least this many ...
    spatial_max_rows: int = 70000  # ... while they keep at most this many (else it declines)
    sides: int = 8  # the limit polygons' sides
    limit_margin: float = 0.995  # limit polygons inscribed in this fraction of the discs
    sep_margin: float = 1e-2  # separation demanded: 2R (1 + sep_margin)
    obstacle_margin: float = 1e-2
    trust: float = 2.0  # trust region: z moves at most trust * R per coordinate and step
    proximal: float = 1.0  # weight of |z - z_prev|^2 / R^2
    jerk_weight: float = 1e-3
    slack_weight: float = 1e4  # per unit of a row's own scale (limit rows) ...
    safety_weight: float = 100.0  # ... times this for separation and obstacle rows
    slack_tol: float = 1e-9  # a step whose largest excess (relative) is below this is usable
    iterations: int = 6  # SCP iterations per horizon, at most ...
    stall: float = 0.7  # ... and none once the limits' excess is above this times two before
    first_factor: float = 1.03  # the first horizon is at least this times the lower bound
    growth: float = 1.12
    max_growths: int = 6
    bisections: int = 12
    max_shrink: float = 1.2  # the next horizon is at least the best's over this
    bisect_tol: float = 0.004  # stop bisecting when the bracket is this fraction of the horizon
    reach_tol: float = 0.002  # a horizon is reached by a curve retimed to within this of it
    eps: float = 1e-3  # OSQP tolerances (every row is scaled to its own bound: relative)
    rho: float = 1.0  # OSQP's initial step
    max_iter: int = 1000  # an unfinished point is still judged on its true excess


@dataclass(frozen=True)
class CurveResult:
    """The best certified curve and its certificate, and what the search tried: horizons (s)
    and whether each certified, QP solves, wall time (s)."""

    trajectory: Trajectory
    certificate: Certificate
    horizons: tuple[tuple[float, bool], ...]
    solves: int
    solve_time_s: float


# --- the linear map from free variables to control points ------------------------------------


@lru_cache(maxsize=8)
def _joint_rows(degree: int) -> tuple[tuple[tuple[int, float], ...], ...]:
    """For control points 0, 1, 2 of a piece, their expression in the previous piece's last
    three control points (index into d-2, d-1, d) under C2 with equal durations."""
    return (
        ((2, 1.0),),
        ((2, 2.0), (1, -1.0)),
        ((0, 1.0), (1, -4.0), (2, 4.0)),
    )


def _free_index(p: Any, i: Any, m: Any, c: Any, n: int, free: int, dim: int = 2) -> Any:
    return ((p * n + i) * free + m) * dim + c


def _cp_index(p: Any, i: Any, k: Any, c: Any, n: int, d: int, dim: int = 2) -> Any:
    return ((p * n + i) * (d + 1) + k) * dim + c


def control_map(
    pieces: int, n: int, degree: int, starts: FloatArray, goals: FloatArray
) -> tuple[sp.csr_matrix, FloatArray]:
    """``(E, e)`` with control points ``c = E z + e`` flattened as (P, N, d+1, D), for the free
    variables z (P, N, d-2, D), D the starts' axes (see the module docstring). The goal's
    points are constants of the last piece; z's entries there are unused (fixed by bounds at
    the goal)."""
    d, free = degree, degree - 2
    dim = int(starts.shape[1])
    size = pieces * n * (d + 1) * dim
    rows: list[NDArray[Any]] = []
    cols: list[NDArray[Any]] = []
    vals: list[NDArray[Any]] = []
    const = np.zeros(size)
    grid = np.meshgrid(np.arange(pieces), np.arange(n), np.arange(dim), indexing="ij")
    pp, ii, cc = (g.ravel() for g in grid)
    for m in range(free):  # c[p, 3+m] = z[p, m]
        rows.append(_cp_index(pp, ii, 3 + m, cc, n, d, dim))
        cols.append(_free_index(pp, ii, m, cc, n, free, dim))
        vals.append(np.ones(pp.size))
    first = pp == 0
    for k in range(3):
        const[_cp_index(pp[first], ii[first], k, cc[first], n, d, dim)] = starts[
            ii[first], cc[first]
        ]
    later = ~first
    for k, terms in enumerate(_joint_rows(d)):
        for src, coeff in terms:
            # the previous piece's control point d-2+src is z[p-1, d-2+src-3]
            rows.append(_cp_index(pp[later], ii[later], k, cc[later], n, d, dim))
            cols.append(_free_index(pp[later] - 1, ii[later], d - 5 + src, cc[later], n, free, dim))
            vals.append(np.full(int(later.sum()), coeff))
    e = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(size, pieces * n * free * dim),
    )
    return e, const


def free_bounds(
    z_prev: FloatArray, goals: FloatArray, trust: float | FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Bounds on z (P, N, d-2, D): within ``trust`` of ``z_prev`` (one value, or one per axis
    (D,)), the last piece at the goals."""
    lo = z_prev - trust
    hi = z_prev + trust
    lo[-1] = goals[:, None, :]
    hi[-1] = goals[:, None, :]
    return lo.reshape(-1), hi.reshape(-1)


# --- geometry --------------------------------------------------------------------------------


def hull_min_norm(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """For point sets (M, K, D): the point of each set's convex hull closest to the origin
    (M, D) and whether the origin lies outside the hull (M,). Candidates: the points, the
    closest points of the segments between them and, in 3D, of their triangles
    (:func:`planner.smooth.optimise_spatial.triangle_points`)."""
    m, k, dim = points.shape
    a_idx, b_idx = np.triu_indices(k, 1)
    a, b = points[:, a_idx], points[:, b_idx]  # (M, S, D)
    ab = b - a
    den = np.einsum("msd,msd->ms", ab, ab)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(den > 0, -np.einsum("msd,msd->ms", a, ab) / den, 0.0)
    q = a + np.clip(t, 0.0, 1.0)[..., None] * ab
    cand = np.concatenate([points, q], axis=1)
    if dim == 3:
        cand = np.concatenate([cand, triangle_points(points)], axis=1)
    norms = np.einsum("mcd,mcd->mc", cand, cand)
    best = cand[np.arange(m), np.argmin(norms, axis=1)]
    w2 = np.einsum("md,md->m", best, best)
    support = np.einsum("mkd,md->mk", points, best).min(axis=1)
    outside = (w2 > 1e-18) & (support >= w2 * (1.0 - 1e-9) - 1e-15)
    return best, outside


def _unit(v: FloatArray, fallback: FloatArray) -> FloatArray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = v / norm
    return np.where(norm > 1e-12, u, fallback)


def separating_normals(rel: FloatArray) -> FloatArray:
    """Unit normals n (M, D) for relative point sets (M, K, D) with n . x as large as possible
    over the set's minimum: the direction of the hull's closest point to the origin; where the
    hull holds the origin, the direction of the set's mean (then its perpendicular, horizontal
    in 3D, then x)."""
    best, outside = hull_min_norm(rel)
    mean = rel.mean(axis=1)
    span = rel[:, -1] - rel[:, 0]
    if rel.shape[2] == 2:
        perp = np.stack([-span[:, 1], span[:, 0]], axis=1)
        fallback = _unit(perp, np.array([[1.0, 0.0]]))
    else:
        fallback = _unit(perpendicular(span), np.array([[1.0, 0.0, 0.0]]))
    fallback = _unit(mean, fallback)
    return np.where(outside[:, None], _unit(best, fallback), fallback)


def obstacle_lines(points: FloatArray, vertices: FloatArray) -> tuple[FloatArray, FloatArray]:
    """A line ``n . x = c`` with the convex polygon (V, 2) on ``n . x <= c`` for each point set
    (M, K, 2), chosen among the polygon's edge normals and the directions from each polygon
    vertex to each point as the one that leaves the set farthest off: normals (M, 2), c (M,).
    Sound for any polygon (c is a maximum over its vertices)."""
    cands = line_candidates(points, vertices)
    reach = np.einsum("mkd,mcd->mck", points, cands).min(axis=2)
    top = np.einsum("vd,mcd->mcv", vertices, cands).max(axis=2)
    best = np.argmax(reach - top, axis=1)
    rows = np.arange(points.shape[0])
    return cands[rows, best], top[rows, best]


def line_candidates(points: FloatArray, vertices: FloatArray) -> FloatArray:
    """The candidate normals (M, C, 2) of :func:`obstacle_lines` for point sets (M, K, 2) and
    the polygon (V, 2): its outward edge normals and the directions from each vertex to each
    point."""
    m = points.shape[0]
    e = np.roll(vertices, -1, axis=0) - vertices
    edge_n = _unit(np.stack([e[:, 1], -e[:, 0]], axis=1), np.array([[1.0, 0.0]]))
    if _signed_area(vertices) < 0:
        edge_n = -edge_n
    to_points = points[:, :, None, :] - vertices[None, None]  # (M, K, V, 2)
    return np.concatenate(
        [
            np.broadcast_to(edge_n[None], (m, *edge_n.shape)),
            _unit(to_points.reshape(m, -1, 2), np.array([[1.0, 0.0]])),
        ],
        axis=1,
    )


def _signed_area(v: FloatArray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


# --- the QP ----------------------------------------------------------------------------------


@lru_cache(maxsize=8)
def _bernstein_gram(m: int) -> FloatArray:
    """Gram matrix of the degree-m Bernstein basis on [0, 1]."""
    g = np.empty((m + 1, m + 1))
    for j in range(m + 1):
        for k in range(m + 1):
            g[j, k] = comb(m, j) * comb(m, k) / ((2 * m + 1) * comb(2 * m, j + k))
    return g


def _difference(d: int, order: int) -> FloatArray:
    """(d+1-order, d+1) matrix of the order-th forward difference of control points."""
    out = np.eye(d + 1)
    for _ in range(order):
        out = out[1:] - out[:-1]
    return out


def jerk_form(pieces: int, n: int, d: int, h: float, dim: int = 2) -> sp.csr_matrix:
    """Q with x^T Q x = sum over pieces and robots of the integral of |jerk|^2 (s), for control
    points x flattened as (P, N, d+1, D), D = ``dim`` axes."""
    dd = _difference(d, 3) * (d * (d - 1) * (d - 2) / h**3)
    local = h * dd.T @ _bernstein_gram(d - 3) @ dd  # (d+1, d+1) per coordinate
    block = np.kron(local, np.eye(dim))
    return sp.block_diag([sp.csr_matrix(block)] * (pieces * n), format="csr")


def _polygon(prev: FloatArray, sides: int, bound: float) -> tuple[FloatArray, float]:
    """Edge normals (M, sides, 2) of regular polygons inscribed in the disc of radius ``bound``
    with a vertex along each of ``prev`` (M, 2) (x where ~0), and the edges' offset."""
    ang0 = np.arctan2(prev[:, 1], prev[:, 0])
    ang0 = np.where(np.linalg.norm(prev, axis=1) > 1e-12, ang0, 0.0)
    ang = ang0[:, None] + math.pi / sides + 2.0 * math.pi * np.arange(sides)[None] / sides
    return np.stack([np.cos(ang), np.sin(ang)], axis=2), bound * math.cos(math.pi / sides)


def _limit_rows(
    cp_prev: FloatArray, order: int, bound: float, sides: int, travel: FloatArray
) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any], FloatArray]:
    """Rows (row, col, value, rhs, group) in control-point columns keeping the ``order``-th
    difference of every piece's control points inside the polygon of radius ``bound`` (the
    limit in units of that difference) along the previous iterate, in 3D inside the polytope
    of :func:`planner.limit_polytope.turned_rows` (``sides`` is the plane's); a row's group is
    its piece and robot, ``p * N + i``. Last, the rows' normals (M, S, D), M the differences
    in the order of :func:`hodograph_map`: row ``m S + s`` is ``normals[m, s] . u_m <= rhs``."""
    pieces, n, k1, dim = cp_prev.shape
    d = k1 - 1
    diff = _difference(d, order)  # (q, d+1)
    q = diff.shape[0]
    prev = np.einsum("qk,pnkc->pnqc", diff, cp_prev).reshape(-1, dim)
    fallback = np.broadcast_to(travel[None, :, None, :], (pieces, n, q, dim)).reshape(-1, dim)
    prev = np.where(np.linalg.norm(prev, axis=1, keepdims=True) > 1e-9 * bound, prev, fallback)
    rhs: float | FloatArray
    if dim == 2:
        normals, rhs = _polygon(prev, sides, bound)  # (M, S, 2)
    else:
        normals, offsets = turned_rows(prev)  # (M, F, 3)
        sides = normals.shape[1]
        rhs = np.tile(bound * offsets, prev.shape[0])
    grid = np.meshgrid(np.arange(pieces), np.arange(n), np.arange(q), indexing="ij")
    pp, ii, qq = (g.ravel() for g in grid)
    m = pp.size
    row = np.arange(m * sides).reshape(m, sides)
    rows, cols, vals = [], [], []
    for k in range(d + 1):
        w = diff[qq, k]  # (M,)
        nz = w != 0
        if not nz.any():
            continue
        for c in range(dim):
            rows.append(row[nz].ravel())
            cols.append(np.repeat(_cp_index(pp[nz], ii[nz], k, c, n, d, dim), sides))
            vals.append((w[nz, None] * normals[nz, :, c]).ravel())
    return (
        np.concatenate(rows),
        np.concatenate(cols),
        np.concatenate(vals),
        np.full(m * sides, rhs) if isinstance(rhs, float) else rhs,
        np.repeat(pp * n + ii, sides),
        normals,
    )


def hodograph_map(pieces: int, n: int, d: int, dim: int, order: int) -> sp.csr_matrix:
    """The ``order``-th differences u of every piece's control points as a matrix on the control
    points (flattened as (P, N, d+1, D)): u (P, N, d+1-order, D) flattened, ``u = M c``."""
    diff = _difference(d, order)
    q = diff.shape[0]
    grid = np.meshgrid(np.arange(pieces), np.arange(n), np.arange(q), np.arange(dim), indexing="ij")
    pp, ii, qq, cc = (g.ravel() for g in grid)
    row = np.arange(pp.size)
    rows, cols, vals = [], [], []
    for k in range(d + 1):
        w = diff[qq, k]
        nz = w != 0
        rows.append(row[nz])
        cols.append(_cp_index(pp[nz], ii[nz], k, cc[nz], n, d, dim))
        vals.append(w[nz])
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(pp.size, pieces * n * (d + 1) * dim),
    )


def candidate_pairs(
    cp_prev: FloatArray, grow: float, reach: float
) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any]]:
    """(piece, i, j) of the pairs whose control-point boxes (of ``cp_prev`` (P, N, K, D), grown
    by ``grow`` m on every side) come within ``reach``."""
    pieces, n = cp_prev.shape[:2]
    lo = cp_prev.min(axis=2) - grow
    hi = cp_prev.max(axis=2) + grow
    out_p, out_i, out_j = [], [], []
    for p in range(pieces):
        centre, half = 0.5 * (lo[p] + hi[p]), 0.5 * (hi[p] - lo[p])
        if n <= 40:
            pairs = np.stack(np.triu_indices(n, 1), axis=1)
        else:
            radius = reach + 2.0 * float(np.linalg.norm(half, axis=1).max())
            pairs = cKDTree(centre).query_pairs(radius, output_type="ndarray")
            if len(pairs) == 0:
                continue
        i, j = pairs[:, 0], pairs[:, 1]
        gap = np.maximum(0.0, np.maximum(lo[p, i] - hi[p, j], lo[p, j] - hi[p, i]))
        keep = np.linalg.norm(gap, axis=1) < reach
        out_p.append(np.full(int(keep.sum()), p))
        out_i.append(i[keep])
        out_j.append(j[keep])
    if not out_p:
        e = np.zeros(0, dtype=int)
        return e, e, e
    return np.concatenate(out_p), np.concatenate(out_i), np.concatenate(out_j)


class WarmSolver:
    """One OSQP solver kept across a search's QPs (``min x'Px/2 + q'x, l <= Ax <= u``), with
    every QP started from the last one's primal and dual point.

    Rows and columns carry integer keys (what they stand for: a pair's separation row on one
    piece and control point, a limit row, a slack), so the last duals of a row that is still
    there start it again, whatever rows came or went; new rows start at zero. When the sparsity
    of P and A is the last QP's, the solver is updated in place (:meth:`osqp.OSQP.update`: new
    values, its step size rho kept); otherwise it is set up again with the last rho. OSQP is
    called directly because qpsolvers sets a new solver up on every call and takes no duals."""

    def __init__(self, settings: CurveSettings) -> None:
        self.settings = settings
        self.solver: Any = None
        self.pattern: tuple[NDArray[Any], ...] | None = None
        self.row_keys: NDArray[np.int64] = np.zeros(0, dtype=np.int64)
        self.col_keys: NDArray[np.int64] = np.zeros(0, dtype=np.int64)
        self.x: FloatArray = np.zeros(0)
        self.y: FloatArray = np.zeros(0)
        self.rho = settings.rho
        self.setups = 0
        self.iterations = 0

    @staticmethod
    def _carry(old_keys: NDArray[Any], old: FloatArray, new_keys: NDArray[Any]) -> FloatArray:
        """``old`` values moved to ``new_keys`` (zero where a key is new)."""
        out = np.zeros(new_keys.size)
        if old_keys.size == 0 or new_keys.size == 0:
            return out
        order = np.argsort(old_keys, kind="stable")
        sk = old_keys[order]
        at = np.clip(np.searchsorted(sk, new_keys), 0, sk.size - 1)
        hit = sk[at] == new_keys
        out[hit] = old[order[at[hit]]]
        return out

    def solve(
        self,
        P: sp.csc_matrix,
        q: FloatArray,
        A: sp.csc_matrix,
        lo: FloatArray,
        hi: FloatArray,
        row_keys: NDArray[np.int64],
        col_keys: NDArray[np.int64],
        x0: FloatArray,
        time_limit: float,
    ) -> tuple[FloatArray | None, str, int]:
        """The QP's point (None if OSQP has none), its status and iterations. ``x0`` starts
        the columns keyed -1; the others start at the last QP's value of their key, or 0."""
        s = self.settings
        p_u = sp.triu(P, format="csc")
        p_u.sort_indices()
        A = A.tocsc()
        A.sort_indices()
        pattern = (p_u.indptr, p_u.indices, A.indptr, A.indices)
        # Columns keyed -1 (the free points) start at x0, the others (slacks) where they were.
        x = np.where(col_keys < 0, x0, self._carry(self.col_keys, self.x, col_keys))
        y = self._carry(self.row_keys, self.y, row_keys)
        limit = max(time_limit, 1e-3)
        same = self.pattern is not None and all(
            a.shape == b.shape and np.array_equal(a, b)
            for a, b in zip(pattern, self.pattern, strict=True)
        )
        if same:
            self.solver.update(q=q, l=lo, u=hi, Px=p_u.data, Ax=A.data)
            self.solver.update_settings(time_limit=limit)
        else:
            self.solver = osqp.OSQP()
            self.solver.setup(
                p_u,
                q,
                A,
                lo,
                hi,
                eps_abs=s.eps,
                eps_rel=s.eps,
                polishing=False,
                rho=self.rho,
                max_iter=s.max_iter,
                time_limit=limit,
                verbose=False,
            )
            self.setups += 1
        self.pattern = pattern
        self.solver.warm_start(x=x, y=y)
        res = self.solver.solve(raise_error=False)
        status = str(res.info.status)
        iters = int(res.info.iter)
        self.iterations += iters
        self.rho = float(res.info.rho_estimate)
        sol = np.asarray(res.x, dtype=float)
        if sol.shape != x.shape or not np.all(np.isfinite(sol)):
            self.pattern = None
            return None, status, iters
        self.x, self.y = sol, np.asarray(res.y, dtype=float)
        self.row_keys, self.col_keys = row_keys, col_keys
        return sol, status, iters


#: Row and slack keys: ``family << KEY_SHIFT`` plus an index within the family (a limit row's
#: number, a pair's piece, robots and control point, ...), so a row keeps its key from one QP to
#: the next while it stands for the same thing. Families: 0 limit slacks, 1 speed, 2
#: acceleration, 3 and 4 the joints' trust region, 5 separation, 6 on obstacle parts; the bounds
#: on the variables are rows of BOUND_FAMILY (free points) and BOUND_FAMILY + 1 + slack key.
KEY_SHIFT = 40
BOUND_FAMILY = 1 << 12


def _key(family: int, local: Any) -> NDArray[np.int64]:
    return (np.int64(family) << np.int64(KEY_SHIFT)) + np.asarray(local, dtype=np.int64)


#: The family of the workspace's rows and slacks in 3D (after any obstacle part's), and of the
#: rows that define the hodograph's points as variables.
WORKSPACE_FAMILY = BOUND_FAMILY - 1
HODOGRAPH_FAMILY = BOUND_FAMILY - 2


def _lifted_qp(
    lifted: list[tuple[FloatArray, float]],
    pieces: int,
    n: int,
    d: int,
    e_map: sp.csr_matrix,
    e_const: FloatArray,
    G: sp.csc_matrix,
    g_s: sp.csc_matrix,
    h_cp: FloatArray,
    h_z: FloatArray,
    n_limit: int,
    P: sp.csc_matrix,
    q: FloatArray,
    lb: FloatArray,
    ub: FloatArray,
    init: FloatArray,
    keys: list[NDArray[Any]],
    s_keys: NDArray[np.int64],
    nz: int,
    zp: FloatArray,
) -> tuple[Any, ...]:
    """The 3D QP with the hodograph's points u as variables (z, u, slacks): each of the 48
    limit rows of a point is then ``normal . u <= rhs`` (three entries) rather than a row on
    the two or three control points it differs (and the free points behind the joints'), and
    ``u = M (E z + e)`` holds as equality rows (:func:`hodograph_map`). The same QP, with a
    third of the entries. Returns (P, q, A, lo, hi, row keys, column keys, start, columns)."""
    dim = 3
    maps, blocks = [], []
    offset = 0
    for order, (normals, bound) in enumerate(lifted, start=1):
        m, f, _ = normals.shape
        maps.append(hodograph_map(pieces, n, d, dim, order))
        row = np.repeat(np.arange(m * f), dim)
        col = offset + (np.arange(m)[:, None, None] * dim + np.arange(dim)[None, None, :])
        col = np.broadcast_to(col, (m, f, dim)).reshape(-1)
        blocks.append((row, col, (normals / bound).reshape(-1)))
        offset += m * dim
    nu = offset
    starts = np.cumsum([0] + [int(b[0].max()) + 1 for b in blocks])
    n_u = sp.csc_matrix(
        (
            np.concatenate([b[2] for b in blocks]),
            (np.concatenate([b[0] + s0 for b, s0 in zip(blocks, starts, strict=False)]),
             np.concatenate([b[1] for b in blocks])),
        ),
        shape=(n_limit, nu),
    )  # fmt: skip
    hodo = sp.vstack(maps, format="csr")
    hodo_z = (hodo @ e_map).tocsc()
    hodo_e = hodo @ e_const
    n_slack = g_s.shape[1]
    rest = G.shape[0] - n_limit
    g_z = G[:, :nz]
    a_rows = sp.vstack(
        [
            sp.hstack([sp.csc_matrix((n_limit, nz)), n_u, g_s[:n_limit]]),
            sp.hstack([g_z[n_limit:], sp.csc_matrix((rest, nu)), g_s[n_limit:]]),
            sp.hstack([hodo_z, -sp.eye(nu), sp.csc_matrix((nu, n_slack))]),
        ],
        format="csc",
    )
    nx = nz + nu + n_slack
    A = sp.vstack([a_rows, sp.eye(nx, format="csc")], format="csc")
    # The limit rows on u need no share of e: u carries it (the direct rows' h had it moved).
    top = G.shape[0]
    lo = np.concatenate([np.full(top, -np.inf), -hodo_e, lb[:nz], np.full(nu, -np.inf), lb[nz:]])
    hi = np.concatenate(
        [h_cp[:n_limit], h_z[n_limit:], -hodo_e, ub[:nz], np.full(nu, np.inf), ub[nz:]]
    )
    P = sp.block_diag([P[:nz, :nz], sp.csc_matrix((nu, nu)), P[nz:, nz:]], format="csc")
    q = np.concatenate([q[:nz], np.zeros(nu), q[nz:]])
    u0 = hodo_z @ init[:nz] + hodo_e
    init = np.concatenate([init[:nz], u0, init[nz:]])
    row_keys = np.concatenate(
        [
            *keys,
            _key(HODOGRAPH_FAMILY, np.arange(nu)),
            _key(BOUND_FAMILY, np.arange(nz + nu)),
            s_keys + _key(BOUND_FAMILY + 1, 0),
        ]
    )
    col_keys = np.concatenate([np.full(nz + nu, -1, dtype=np.int64), s_keys])
    return P, q, A, lo, hi, row_keys, col_keys, init, nx


class _AddRows(Protocol):
    def __call__(
        self, rr: Any, cc: Any, vv: Any, hh: Any, slack: Any, tol: float, scale: float, key: Any
    ) -> None: ...


def _spatial_rows(
    problem: Problem,
    cp_ref: FloatArray,
    cp_prev: FloatArray,
    d: int,
    grow: FloatArray,
    settings: CurveSettings,
    add: _AddRows,
    slack_keys: list[NDArray[Any]],
    n_slack: int,
) -> int:
    """The 3D rows of the prisms and the workspace (see the module docstring), added through
    ``add`` with their slacks after the first ``n_slack``; returns the new count of slacks.
    ``cp_ref`` (P, N, K, 3): the reference points (the curves' d+1 of degree ``d``, and the
    warm start's window on the first step), ``cp_prev`` (P, N, d+1, 3) the iterate's own (their
    boxes with the reference's decide which robots may come near a prism); ``grow`` (3,) m: how
    far a control point can move per axis in this step."""
    pieces, n, _, dim = cp_ref.shape
    r, height = problem.robot.radius, problem.robot.vertical
    margin = settings.obstacle_margin
    tol = 0.2 * margin * min(r, height)
    flat = cp_ref.reshape(pieces * n, -1, dim)
    own = cp_prev.reshape(pieces * n, -1, dim)
    lo = np.minimum(flat.min(axis=1), own.min(axis=1)) - grow
    hi = np.maximum(flat.max(axis=1), own.max(axis=1)) + grow
    reach = (r * (1.0 + margin), height * (1.0 + margin))
    parts = ((o, p) for o in problem.obstacles for p in o.convex_parts)
    for family, (obstacle, part) in enumerate(parts, start=6):
        z_min, z_max = obstacle.z_min, obstacle.z_max
        near = np.flatnonzero(prism_near(lo, hi, part, z_min, z_max, reach))
        if near.size == 0:
            continue
        points = flat[near]
        horizontal = line_candidates(np.ascontiguousarray(points[..., :2]), part)
        nrm, top = prism_planes(points, horizontal, part, z_min, z_max, r, height)
        body = body_support(nrm, r, height)
        demand = top + body * (1.0 + margin)
        pp, ii = np.divmod(near, n)
        # Fixed start or goal points closer than the margin: ask only what they have.
        for piece, ks in ((0, range(3)), (pieces - 1, range(d - 2, d + 1))):
            at = pp == piece
            if at.any():
                have = np.einsum("mkc,mc->mk", points[at][:, list(ks)], nrm[at]).min(axis=1)
                demand[at] = np.minimum(demand[at], np.maximum(have, top[at] + body[at]))
        slack = n_slack + np.arange(near.size)
        n_slack += near.size
        slack_keys.append(_key(family, near))
        rr = np.arange(near.size)
        for k in range(d + 1):
            add(
                np.concatenate([rr] * dim),
                np.concatenate([_cp_index(pp, ii, k, c, n, d, dim) for c in range(dim)]),
                np.concatenate([-nrm[:, c] for c in range(dim)]),
                -demand,
                slack,
                tol,
                r,
                _key(family, k * pieces * n + near),
            )
    if problem.workspace is None or pieces < 2:
        return n_slack
    # The joints' control points 1 and 2 of every later piece (the others are the free points,
    # bounded, or the starts and goals) inside the box, a margin in: one slack per piece and
    # robot. A step is usable while they are a fifth of the margin inside (the box itself is
    # the rule, the margin is for the solver's tolerance).
    box_lo, box_hi = problem.workspace.lo, problem.workspace.hi
    grid = np.meshgrid(np.arange(1, pieces), np.arange(n), np.arange(1, 3), indexing="ij")
    wp, wi, wk = (g.ravel() for g in grid)
    group = (wp - 1) * n + wi
    slack = n_slack + group
    slack_keys.append(_key(WORKSPACE_FAMILY, np.arange((pieces - 1) * n)))
    n_slack += (pieces - 1) * n
    rr = np.arange(wp.size)
    for c in range(dim):
        scale = r if c < 2 else height
        inset = margin * scale
        col = _cp_index(wp, wi, wk, c, n, d, dim)
        ones = np.ones(wp.size)
        for side, sign, bound in ((0, 1.0, box_hi[c] - inset), (1, -1.0, -box_lo[c] - inset)):
            local = (1 << 30) + (2 * c + side) * wp.size + rr
            add(rr, col, sign * ones, np.full(wp.size, bound), slack, 0.8 * inset, scale,
                _key(WORKSPACE_FAMILY, local))  # fmt: skip
    return n_slack


@dataclass(frozen=True)
class _Step:
    z: FloatArray  # (P, N, d-2, D)
    limit_excess: float  # largest relative excess of a speed or acceleration row (<= 0: none)
    safety_excess: float  # likewise of a separation or obstacle row
    status: str
    pairs: int


def _solve_step(
    problem: Problem,
    z_prev: FloatArray,
    cp_ref: FloatArray,
    horizon: float,
    settings: CurveSettings,
    e_map: sp.csr_matrix,
    e_const: FloatArray,
    time_limit: float,
    solver: WarmSolver,
) -> _Step:
    """One convex QP around ``z_prev`` (P, N, d-2, D) at horizon ``horizon`` (s): directions and
    pairs taken from the control points ``cp_ref`` (P, N, d+1, D), which are ``z_prev``'s or,
    on the first step, the warm start's; solved by ``solver`` from the last QP's point. Raises
    SolverError when OSQP has no usable point. In 3D the pairs, their planes, the trust region
    and the proximal term are in the ellipsoid metric (z times R / H), and the prisms and the
    workspace have their own rows (the module docstring)."""
    pieces, n, free, dim = z_prev.shape
    d = free + 2
    r = problem.robot.radius
    h = horizon / pieces
    lim = problem.robot
    rho = settings.trust * r
    nz = z_prev.size
    cp_prev = (e_map @ z_prev.reshape(-1) + e_const).reshape(pieces, n, d + 1, dim)
    # The metric's scale per axis (3D): a trust region of rho per scaled coordinate lets z move
    # rho H / R.
    metric = np.array([1.0, 1.0, r / lim.vertical]) if dim == 3 else None

    rows: list[NDArray[Any]] = []
    cols: list[NDArray[Any]] = []
    vals: list[NDArray[Any]] = []
    rhs: list[NDArray[Any]] = []
    slack_cols: list[NDArray[Any]] = []  # per row, the slack it may use (-1: none)
    tols: list[NDArray[Any]] = []  # per row, the violation (m) a usable step may show
    keys: list[NDArray[Any]] = []  # per row, what it stands for (WarmSolver's row keys)
    slack_keys: list[NDArray[Any]] = []  # per slack, likewise
    top = 0

    def add(
        rr: Any, cc: Any, vv: Any, hh: Any, slack: Any, tol: float, scale: float, key: Any
    ) -> None:
        """Rows ``vv x <= hh`` (+ the slack ``slack`` per row, -1 for none), divided by
        ``scale`` (m) so that every row's residual is relative; a usable step exceeds none by
        more than ``tol`` (m). ``key``: the rows' keys (:func:`_key`)."""
        nonlocal top
        keys.append(np.asarray(key, dtype=np.int64))
        rows.append(rr + top)
        cols.append(cc)
        vals.append(vv / scale)
        rhs.append(hh / scale)
        slack_cols.append(np.full(hh.size, -1) if slack is None else slack)
        tols.append(np.full(hh.size, tol / scale))
        top += hh.size

    travel = _unit(problem.goals - problem.starts, np.eye(dim)[:1])
    vel_bound = settings.limit_margin * lim.max_speed * h / d
    acc_bound = settings.limit_margin * lim.max_accel * h * h / (d * (d - 1))
    # Limits: one slack per piece and robot (in metres of control-point differences), so that
    # every QP is feasible from any warm start; a usable step needs none of it.
    slack_limit = 0.2 * (1.0 - settings.limit_margin)
    n_slack = pieces * n
    slack_keys.append(_key(0, np.arange(n_slack)))
    lifted: list[tuple[FloatArray, float]] = []  # 3D: the limit rows' normals and bounds
    for order, bound in ((1, vel_bound), (2, acc_bound)):
        rr, cc, vv, hh, group, nrm = _limit_rows(cp_prev, order, bound, settings.sides, travel)
        add(rr, cc, vv, hh, group, slack_limit * bound, bound, _key(order, np.arange(hh.size)))
        lifted.append((nrm, bound))
    n_limit = top

    # Trust region on the control points fixed by the joints (the others are z, bounded):
    # every control point moves at most rho per coordinate, so at most rho sqrt(2); in 3D rho
    # per scaled coordinate (true z: rho H / R).
    grid = np.meshgrid(
        np.arange(1, pieces), np.arange(n), np.arange(3), np.arange(dim), indexing="ij"
    )
    tp, ti, tk, tc = (g.ravel() for g in grid)
    if tp.size and metric is None:
        tcol = _cp_index(tp, ti, tk, tc, n, d)
        here = cp_prev[tp, ti, tk, tc]
        tr = np.arange(tp.size)
        add(tr, tcol, np.ones(tp.size), here + rho, None, rho, rho, _key(3, tr))
        add(tr, tcol, -np.ones(tp.size), rho - here, None, rho, rho, _key(4, tr))
    elif tp.size and metric is not None:
        for axis in range(dim):
            on = np.flatnonzero(tc == axis)
            tcol = _cp_index(tp[on], ti[on], tk[on], axis, n, d, dim)
            here = cp_prev[tp[on], ti[on], tk[on], axis]
            step, tr = rho / metric[axis], np.arange(on.size)
            add(tr, tcol, np.ones(on.size), here + step, None, step, step, _key(3, on))
            add(tr, tcol, -np.ones(on.size), step - here, None, step, step, _key(4, on))
    # How far a control-point box can grow in one step: 2D keeps rho sqrt(2) on every side; in
    # 3D rho per scaled axis, exactly.
    grow = rho * math.sqrt(2.0) if metric is None else rho
    ref_metric = cp_ref if metric is None else cp_ref * metric
    sep = 2.0 * r * (1.0 + settings.sep_margin)
    sep_tol = 0.2 * settings.sep_margin * 2.0 * r
    # In 3D the boxes also hold the iterate's own points (on the first step the reference is the
    # warm start's, whose joints' points are not the iterate's), so a pair left out is one the
    # trust region keeps 2R apart.
    boxes = ref_metric if metric is None else np.concatenate([ref_metric, cp_prev * metric], 2)
    kp, ip, jp = candidate_pairs(boxes, grow, sep)
    if kp.size:
        rel = ref_metric[kp, ip] - ref_metric[kp, jp]  # (M, d+1, D), scaled in 3D
        normals = separating_normals(rel)
        # The rows on true coordinates: n . S (c_i - c_j), S the metric's scale.
        coeff = normals if metric is None else normals * metric
        m = kp.size
        demand = np.full(m, sep)
        # A pair whose fixed start or goal points are closer than the margin asks only that.
        for piece, ks in ((0, range(3)), (pieces - 1, range(d - 2, d + 1))):
            at = kp == piece
            if at.any():
                fixed = np.einsum("mkc,mc->mk", rel[at][:, list(ks)], normals[at]).min(axis=1)
                demand[at] = np.minimum(demand[at], np.maximum(fixed, 2.0 * r))
        slack = n_slack + np.arange(m)
        pair = (kp * n + ip) * n + jp
        slack_keys.append(_key(5, pair))
        for k in range(d + 1):
            rr = np.arange(m)
            add(
                np.concatenate([rr] * (2 * dim)),
                np.concatenate(
                    [_cp_index(kp, ip, k, c, n, d, dim) for c in range(dim)]
                    + [_cp_index(kp, jp, k, c, n, d, dim) for c in range(dim)]
                ),
                np.concatenate(
                    [-coeff[:, c] for c in range(dim)] + [coeff[:, c] for c in range(dim)]
                ),
                -demand,
                slack,
                sep_tol,
                2.0 * r,
                _key(5, k * pieces * n * n + pair),
            )
        n_slack += m

    obstacle_tol = 0.2 * settings.obstacle_margin * r
    if metric is not None:
        n_slack = _spatial_rows(
            problem, cp_ref, cp_prev, d, rho / metric, settings, add, slack_keys, n_slack
        )
    parts = (p for o in problem.obstacles for p in o.convex_parts)
    for family, part in enumerate(parts if metric is None else (), start=6):
        flat = cp_ref.reshape(pieces * n, -1, 2)
        lo = flat.min(axis=1) - grow
        hi = flat.max(axis=1) + grow
        plo, phi = part.min(axis=0), part.max(axis=0)
        gap = np.maximum(0.0, np.maximum(lo - phi, plo - hi))
        near = np.flatnonzero(np.linalg.norm(gap, axis=1) < r * (1.0 + settings.obstacle_margin))
        if near.size == 0:
            continue
        nrm, c = obstacle_lines(flat[near], part)
        pp, ii = np.divmod(near, n)
        demand = c + r * (1.0 + settings.obstacle_margin)
        # Fixed start or goal points closer than the margin: ask only what they have.
        for piece, ks in ((0, range(3)), (pieces - 1, range(d - 2, d + 1))):
            at = pp == piece
            if at.any():
                have = np.einsum("mkc,mc->mk", flat[near][at][:, list(ks)], nrm[at]).min(axis=1)
                demand[at] = np.minimum(demand[at], np.maximum(have, c[at] + r))
        slack = n_slack + np.arange(near.size)
        n_slack += near.size
        slack_keys.append(_key(family, near))
        for k in range(d + 1):
            rr = np.arange(near.size)
            add(
                np.concatenate([rr, rr]),
                np.concatenate([_cp_index(pp, ii, k, 0, n, d), _cp_index(pp, ii, k, 1, n, d)]),
                np.concatenate([-nrm[:, 0], -nrm[:, 1]]),
                -demand,
                slack,
                obstacle_tol,
                r,
                _key(family, k * pieces * n + near),
            )

    h_cp = np.concatenate(rhs)
    g_cp = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(top, e_map.shape[0]),
    )
    g_z = (g_cp @ e_map).tocsc()
    h_z = h_cp - g_cp @ e_const
    srow = np.concatenate(slack_cols)
    with_slack = np.flatnonzero(srow >= 0)
    g_s = sp.csc_matrix(
        (-np.ones(with_slack.size), (with_slack, srow[with_slack])), shape=(top, n_slack)
    )
    G = sp.hstack([g_z, g_s], format="csc")

    # Objective: jerk (scaled by a_max^2 / h^2 to be dimensionless per piece), proximal, slack.
    q_cp = jerk_form(pieces, n, d, h, dim) * (
        settings.jerk_weight * h * h / (lim.max_accel**2 * horizon)
    )
    q_z = (e_map.T @ q_cp @ e_map).tocsc()
    lin_z = e_map.T @ (q_cp @ e_const)
    w_prox: float | FloatArray = settings.proximal / r**2
    zp = z_prev.reshape(-1)
    if metric is None:
        P = sp.block_diag(
            [2.0 * q_z + 2.0 * w_prox * sp.eye(nz), sp.csc_matrix((n_slack, n_slack))],
            format="csc",
        )
    else:  # |S (z - z_prev)|^2 / R^2: the metric's distance
        w_axes = np.tile(w_prox * metric**2, nz // dim)
        P = sp.block_diag(
            [2.0 * q_z + 2.0 * sp.diags(w_axes), sp.csc_matrix((n_slack, n_slack))], format="csc"
        )
        w_prox = w_axes
    # Safety first: a safe step is a curve (retimed) whatever its limits, so its slacks cost
    # more than the limits' (pieces * n of them, the first).
    weights = np.full(n_slack, settings.slack_weight * settings.safety_weight)
    weights[: pieces * n] = settings.slack_weight
    q = np.concatenate([2.0 * lin_z - 2.0 * w_prox * zp, weights])
    lo_z, hi_z = free_bounds(z_prev.copy(), problem.goals, rho if metric is None else rho / metric)
    if metric is not None and problem.workspace is not None:
        # Every control point in the workspace's box: the free ones by their bounds (the last
        # piece's are the goals, inside), the joints' by rows (_spatial_rows).
        box_lo = np.tile(problem.workspace.lo, nz // dim)
        box_hi = np.tile(problem.workspace.hi, nz // dim)
        lo_z = np.maximum(lo_z, np.minimum(box_lo, zp))
        hi_z = np.minimum(hi_z, np.maximum(box_hi, zp))
    lb = np.concatenate([lo_z, np.zeros(n_slack)])
    ub = np.concatenate([hi_z, np.full(n_slack, np.inf)])
    init = np.concatenate([np.clip(zp, lo_z, hi_z), np.zeros(n_slack)])
    # OSQP's form l <= A x <= u: the rows G x <= h, then the bounds as identity rows.
    nx = nz + n_slack
    s_keys = np.concatenate(slack_keys)
    if metric is None:
        A = sp.vstack([G, sp.eye(nx, format="csc")], format="csc")
        lo = np.concatenate([np.full(top, -np.inf), lb])
        hi = np.concatenate([h_z, ub])
        row_keys = np.concatenate(
            [*keys, _key(BOUND_FAMILY, np.arange(nz)), s_keys + _key(BOUND_FAMILY + 1, 0)]
        )
        col_keys = np.concatenate([np.full(nz, -1, dtype=np.int64), s_keys])
    else:
        P, q, A, lo, hi, row_keys, col_keys, init, nx = _lifted_qp(
            lifted, pieces, n, d, e_map, e_const, G, g_s, h_cp, h_z, n_limit, P, q, lb, ub, init,
            keys, s_keys, nz, zp,
        )  # fmt: skip
    x, status, iters = solver.solve(P, q, A, lo, hi, row_keys, col_keys, init, time_limit)
    log.debug(
        "curve QP: %d variables, %d rows, %d OSQP iterations, %s", nx, A.shape[0], iters, status
    )
    if x is None or "infeasible" in status:
        raise SolverError("osqp", status, f"OSQP returned no usable point (status {status!r})")
    z = np.clip(x[:nz], lo_z, hi_z).reshape(z_prev.shape)
    # The slack a row really needs at z (OSQP's own slacks are only as exact as its tolerance).
    need = G[:, :nz] @ z.reshape(-1) - h_z - np.concatenate(tols)
    limit_rows = (srow >= 0) & (srow < pieces * n)
    safety_rows = srow >= pieces * n
    return _Step(
        z,
        float(need[limit_rows].max()) if limit_rows.any() else 0.0,
        float(need[safety_rows].max()) if safety_rows.any() else 0.0,
        status,
        int(kp.size),
    )


# --- warm start and search -------------------------------------------------------------------


def _positions_at(plan: Plan, t: FloatArray) -> FloatArray:
    """The linear plan's positions (M, N, D) at times ``t`` (M,), at rest outside it."""
    times = plan.times
    tc = np.clip(t, times[0], times[-1])
    k = np.clip(np.searchsorted(times, tc, side="right") - 1, 0, times.size - 2)
    f = ((tc - times[k]) / (times[k + 1] - times[k]))[:, None, None]
    return (1.0 - f) * plan.positions[k] + f * plan.positions[k + 1]


def warm_start(plan: Plan, pieces: int, degree: int) -> tuple[FloatArray, FloatArray]:
    """Free variables z (P, N, d-2, D) and reference control points (P, N, d+1, D) from the
    linear ``plan``, time-scaled to P pieces: every control point at the plan's position at
    its Greville time, and the first and last three at the starts and goals. The reference's
    relative points span the hull of the pair's relative motion in each piece's window (the
    window's waypoints are added as extra points for the separating lines)."""
    t0, t1 = float(plan.times[0]), float(plan.times[-1])
    d = degree
    u = (np.arange(pieces)[:, None] + np.arange(d + 1)[None] / d) / pieces  # (P, d+1)
    dim = plan.positions.shape[2]
    pos = _positions_at(plan, t0 + u.ravel() * (t1 - t0)).reshape(pieces, d + 1, -1, dim)
    cp = np.swapaxes(pos, 1, 2).copy()  # (P, N, d+1, D)
    cp[0, :, :3] = plan.positions[0][:, None]
    cp[-1, :, d - 2 :] = plan.positions[-1][:, None]
    return cp[:, :, 3:].copy(), cp


def window_points(plan: Plan, pieces: int, extra: int) -> FloatArray:
    """The linear plan's positions (P, N, extra+1, D) at ``extra + 1`` uniform times over each
    piece's window and at every waypoint inside it (the hull of a window's relative motion)."""
    t0, t1 = float(plan.times[0]), float(plan.times[-1])
    edges = t0 + (t1 - t0) * np.arange(pieces + 1) / pieces
    out = []
    for p in range(pieces):
        t = np.linspace(edges[p], edges[p + 1], extra + 1)
        inside = plan.times[(plan.times > edges[p]) & (plan.times < edges[p + 1])]
        t = np.sort(np.concatenate([t, inside]))
        idx = np.linspace(0, t.size - 1, extra + 1).round().astype(int)
        # Keep at most extra + 1 points: the window ends and evenly chosen times between.
        out.append(np.swapaxes(_positions_at(plan, t[idx]), 0, 1))
    return np.stack(out)


def piece_count(horizon: float, n: int, settings: CurveSettings, dim: int = 2) -> int:
    """Pieces for a horizon (s) and ``n`` robots in ``dim`` axes: about ``piece_s`` each, or
    more while the QP keeps at most ``piece_variables`` free variables (shorter pieces make the
    hull bounds tighter), within [min_pieces, max_pieces], and never more than
    ``max_variables`` allow (then possibly fewer than min_pieces: :func:`optimise_curve`
    declines); in 3D as many as keep ``spatial_rows`` limit rows, but at least
    ``spatial_min_pieces``, and never more than ``spatial_max_rows`` allow."""
    per_piece = dim * (settings.degree - 2) * max(n, 1)
    want = math.ceil(horizon / settings.piece_s - 1e-9)
    small = settings.piece_variables // per_piece
    pieces = min(settings.max_pieces, max(fewest_pieces(settings, dim), want, small))
    pieces = min(pieces, settings.max_variables // per_piece)
    if dim == 3:
        rows = (2 * settings.degree - 1) * unit_polytope()[1].size * max(n, 1)
        aim = max(settings.spatial_rows // rows, settings.spatial_min_pieces)
        pieces = min(pieces, aim, settings.spatial_max_rows // rows)
    return int(pieces)


def fewest_pieces(settings: CurveSettings, dim: int) -> int:
    """The fewest pieces the optimiser works with (fewer: it declines): ``min_pieces``, in 3D
    ``spatial_min_pieces`` (its QPs have six times the plane's limit rows a piece)."""
    return settings.min_pieces if dim == 2 else settings.spatial_min_pieces


def _deadline_check(deadline: float | None, need: float = 0.0) -> None:
    """Raise TimeLimitError past ``deadline``, or less than ``need`` s before it."""
    if deadline is not None and time.monotonic() + need > deadline:
        raise TimeLimitError("the time limit ran out while optimising the curve")


def _curve(z: FloatArray, e_map: sp.csr_matrix, e_const: FloatArray, horizon: float) -> Trajectory:
    pieces, n, free, dim = z.shape
    cp = (e_map @ z.reshape(-1) + e_const).reshape(pieces, n, free + 3, dim)
    return Trajectory.from_control_points(np.full(pieces, horizon / pieces), cp)


def retimed(trajectory: Trajectory, max_speed: float, max_accel: float) -> Trajectory:
    """``trajectory`` slowed uniformly (durations times lambda >= 1, the same control points)
    until the bounds of its hodographs' control points are within the limits: the same paths,
    velocities over lambda, accelerations over lambda^2."""
    cp = trajectory.control_points()
    d = trajectory.degree
    h = trajectory.durations[:, None, None, None]
    vel = d * np.diff(cp, axis=2) / h
    acc = d * (d - 1) * np.diff(cp, n=2, axis=2) / h**2
    vmax = float(np.linalg.norm(vel, axis=3).max())
    amax = float(np.linalg.norm(acc, axis=3).max())
    scale = max(1.0, vmax / max_speed, math.sqrt(amax / max_accel)) * (1.0 + 1e-9)
    if scale <= 1.0 + 2e-9:
        return trajectory
    return Trajectory.from_control_points(trajectory.durations * scale, cp, trajectory.start_time)


def optimise_curve(
    problem: Problem,
    plan: Plan,
    deadline: float | None = None,
    settings: CurveSettings = CurveSettings(),
    longest: float | None = None,
) -> CurveResult | None:
    """The shortest certified C2 curve the search finds from the certified linear ``plan``
    (times (K+1,), positions (K+1, N, D)), or None if none certified in time. ``longest`` (s)
    caps the horizons tried (a curve already in hand, say). Never runs past ``deadline``
    (``time.monotonic()``): the best curve found by then is returned."""
    start = time.perf_counter()
    lim = problem.robot
    n = problem.n
    d = settings.degree
    lower = float(makespan_lower_bound(problem.starts, problem.goals, lim.max_speed, lim.max_accel))
    if lower <= 0.0:
        return None
    first = max(plan.makespan, lower * settings.first_factor)
    cap = math.inf if longest is None else longest
    if first >= cap:
        first = max(lower * settings.first_factor, 0.5 * (lower + cap))
    pieces = piece_count(first, n, settings, problem.dim)
    if pieces < fewest_pieces(settings, problem.dim):
        log.debug("curve: %d robots need a QP over %d variables", n, settings.max_variables)
        return None
    e_map, e_const = control_map(pieces, n, d, problem.starts, problem.goals)
    z0, cp0 = warm_start(plan, pieces, d)
    windows = window_points(plan, pieces, d)
    # The reference for the first lines: the warm start's points plus the window's motion.
    cp_first = np.concatenate([cp0, windows], axis=2)

    solver = WarmSolver(settings)
    last_qp = 0.0  # wall time (s) of the last QP
    best: tuple[Trajectory, Certificate] | None = None
    best_z: FloatArray | None = None
    tried: list[tuple[float, bool]] = []
    solves = 0

    def consider(z: FloatArray, horizon: float) -> None:
        """Keep the curve of ``z`` (safe at any horizon), retimed to its limits, if shorter
        than the best and certified."""
        nonlocal best, best_z
        traj = retimed(_curve(z, e_map, e_const, horizon), lim.max_speed, lim.max_accel)
        if best is not None and traj.makespan >= best[0].makespan:
            return
        cert = certify_trajectory(problem, traj, deadline)
        if cert.ok:
            best, best_z = (traj, cert), z
        else:
            log.debug("curve T=%.3f not certified: %s", traj.makespan, cert.violations)

    def attempt(horizon: float, z: FloatArray, ref: FloatArray | None) -> tuple[FloatArray, bool]:
        """SCP at one horizon from ``z``: the last iterate, and whether this horizon was
        reached: an iterate met the limits, or the best curve (every safe iterate is considered,
        retimed) is within ``reach_tol`` of the horizon."""
        nonlocal solves, last_qp
        excess: list[float] = []
        for it in range(settings.iterations):
            _deadline_check(deadline, last_qp)  # the next QP takes about as long as the last
            left = math.inf if deadline is None else deadline - time.monotonic()
            cp_ref = (
                ref
                if (it == 0 and ref is not None)
                else ((e_map @ z.reshape(-1) + e_const).reshape(pieces, n, d + 1, problem.dim))
            )
            began = time.monotonic()
            step = _solve_step(problem, z, cp_ref, horizon, settings, e_map, e_const, left, solver)
            last_qp = time.monotonic() - began
            solves += 1
            z = step.z
            log.debug(
                "curve T=%.3f it=%d excess limits %.3g safety %.3g status=%s pairs=%d",
                horizon,
                it,
                step.limit_excess,
                step.safety_excess,
                step.status,
                step.pairs,
            )
            if step.safety_excess <= settings.slack_tol:
                consider(z, horizon)
                if step.limit_excess <= settings.slack_tol:
                    return z, True
                if best is not None and best[0].makespan <= horizon * (1.0 + settings.reach_tol):
                    return z, True
            excess.append(step.limit_excess)
            if len(excess) > 2 and excess[-1] > settings.stall * excess[-3]:
                break  # the limits are not coming within reach at this horizon
        return z, False

    fail = lower
    try:
        horizon, z_start = first, z0
        ref: FloatArray | None = cp_first
        for _ in range(settings.max_growths + settings.bisections):
            z_end, feasible = attempt(horizon, z_start, ref)
            tried.append((horizon, feasible))
            if not feasible:
                fail = max(fail, horizon)
            if best is None or best_z is None:
                horizon *= settings.growth
                if horizon >= cap:
                    break
                z_start, ref = z_end, cp_first
                continue
            hi = best[0].makespan
            if hi - fail <= settings.bisect_tol * hi:
                break
            # Bisect, but never more than max_shrink below the best: the farther the step,
            # the more iterations the paths need to be retimed within the limits.
            horizon = max(0.5 * (fail + hi), hi / settings.max_shrink)
            z_start, ref = best_z, None
    except TimeLimitError:
        log.debug("curve search stopped by the deadline after %d solves", solves)
    except SolverError as exc:
        log.debug("curve search stopped: %s", exc)
    log.debug(
        "curve search: %d QPs, %d OSQP set-ups, %d OSQP iterations",
        solves,
        solver.setups,
        solver.iterations,
    )
    if best is None:
        return None
    return CurveResult(best[0], best[1], tuple(tried), solves, time.perf_counter() - start)
