"""The convex SCP subproblem of a rotationally symmetric problem, over the representatives only.

Robot q's waypoints are its representative's turned about the centre
(:class:`~planner.trajectory.symmetry.Symmetry`): ``p_q = c + Rot(b_q) y_{rep(q)}``. The variables
are the representatives' centred waypoints ``y`` of shape (K+1, M, 2), M = N / order, so the QP is
``order`` times smaller than :func:`~planner.trajectory._scpqp.solve_subproblem`'s and the
constraints are the same ones written through that map:

- speed and acceleration polygons for the representatives (a turn keeps both norms);
- for every close pair (a, b) with a direction ``n`` from the previous iterate,
  ``n . (p_a - p_b) >= 2R (1 + margin) - slack`` at both ends of the segment, which is
  ``(Rot(-b_a) n) . y_{rep(a)} - (Rot(-b_b) n) . y_{rep(b)}``: linear in ``y``. Every pair is a
  turned copy of one with a representative, and copies give the same row, so one row per class of
  copies is kept.

The solution, turned into every robot, is exactly symmetric, and the argument of
:mod:`~planner.trajectory._scpqp` (one separating line at both ends of a linear segment) makes a
slack-free solution collision-free in continuous time; the certificate still judges the full plan.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from planner.geometry import closest_approach
from planner.problem import Problem
from planner.roundoff import coordinate_scale, separation_floor
from planner.trajectory._scpqp import (
    QpOutcome,
    QpSettings,
    _col,
    _directions,
    limit_rows,
    pair_normals,
    separation_rhs,
    solve_proximal_qp,
)
from planner.trajectory.symmetry import Symmetry, rotate

#: Sides of the polygon about the centre a representative's horizontal offset stays in, in a room.
ROOM_SIDES = 8


def room_reach(problem: Problem, sym: Symmetry, inset: float) -> float:
    """In 3D with a workspace, how far (m) from the centre every representative's horizontal
    offset may go so that every turned copy stays in the room's box: the inradius of the regular
    :data:`ROOM_SIDES`-gon inscribed in the largest disc about the centre inside the box's
    horizontal rectangle, less ``inset`` (a turn keeps the distance from the centre, so the disc
    holds every copy of a point of the polygon); inf in the plane or without a room."""
    room = problem.workspace
    if room is None or problem.dim == 2:
        return math.inf
    c = sym.centre[:2]
    disc = min(float((c - room.lo[:2]).min()), float((room.hi[:2] - c).min())) - inset
    return disc * math.cos(math.pi / ROOM_SIDES)


def room_allows(problem: Problem, sym: Symmetry, inset: float) -> bool:
    """Whether every start and goal is strictly inside :func:`room_reach` (always without a
    room), so the room's rows of the symmetric QP leave its fixed ends feasible."""
    reach = room_reach(problem, sym, inset)
    if math.isinf(reach):
        return True
    ends = np.concatenate([problem.starts, problem.goals])[:, :2] - sym.centre[:2]
    return bool(np.linalg.norm(ends, axis=1).max() < reach)


def _room_rows(
    problem: Problem, sym: Symmetry, k_steps: int, m: int, reach: float
) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any]]:
    """COO rows keeping every representative's inner waypoints' horizontal offsets inside the
    regular polygon of inradius ``reach`` (:func:`room_reach`)."""
    grid = np.meshgrid(np.arange(1, k_steps), np.arange(m), np.arange(ROOM_SIDES), indexing="ij")
    kk, ii, ss = (g.ravel() for g in grid)
    ang = 2.0 * math.pi * ss / ROOM_SIDES
    row = np.arange(kk.size)
    rows = np.concatenate([row, row])
    cols = np.concatenate([_col(kk, ii, 0, m, 3), _col(kk, ii, 1, m, 3)])
    vals = np.concatenate([np.cos(ang), np.sin(ang)])
    return rows, cols, vals, np.full(kk.size, reach)


def separated(problem: Problem, sym: Symmetry, x: NDArray[Any]) -> bool:
    """Whether every pair of the symmetric waypoints ``x`` (K+1, N, D) keeps 2R in continuous
    time (in 3D in the ellipsoid metric), to the certificate's round-off slack: a cheap screen
    before the full certificate."""
    r = problem.robot.radius
    _, _, _, d = rep_pairs(sym, problem.robot.metric(x), 2.0 * r)
    return bool(d.size == 0 or d.min() >= separation_floor(r, coordinate_scale(x, radius=r)))


def expand(sym: Symmetry, y: NDArray[Any]) -> NDArray[Any]:
    """Every robot's waypoints (K+1, N, 2) from the representatives' centred ones (K+1, M, 2)."""
    return np.asarray(sym.centre + rotate(y[:, sym.rep_of], sym.angles[None, :]))


def rep_pairs(
    sym: Symmetry, x: NDArray[Any], reach: float
) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any]]:
    """(segment k, i, j, closest approach) for every pair with a representative as ``i`` that
    comes closer than ``reach`` on a segment of the waypoints ``x`` (K+1, N, 2). By symmetry
    every close pair is a turned copy of one of these, so they are all a check needs, at the
    cost of M neighbour queries per segment instead of a search over all N robots."""
    reps = sym.reps
    ks, iis, jjs = [], [], []
    for k in range(x.shape[0] - 1):
        a, b = x[k], x[k + 1]
        mid = 0.5 * (a + b)
        half = 0.5 * np.linalg.norm(b - a, axis=1)
        near = cKDTree(mid).query_ball_point(mid[reps], reach + half[reps] + float(half.max()))
        for rep, js in zip(reps.tolist(), near, strict=True):
            js = np.array([j for j in js if j != rep], dtype=np.intp)
            ks.append(np.full(js.size, k, dtype=np.intp))
            iis.append(np.full(js.size, rep, dtype=np.intp))
            jjs.append(js)
    k_all, i_all, j_all = (np.concatenate(v) for v in (ks, iis, jjs))
    a0 = x[k_all, i_all] - x[k_all, j_all]
    dv = (x[k_all + 1, i_all] - x[k_all, i_all]) - (x[k_all + 1, j_all] - x[k_all, j_all])
    d = closest_approach(a0, dv)
    keep = d < reach
    return k_all[keep], i_all[keep], j_all[keep], d[keep]


def _pair_classes(
    sym: Symmetry, kp: NDArray[Any], ip: NDArray[Any], jp: NDArray[Any]
) -> NDArray[np.intp]:
    """Indices of one (segment, pair) per class of turned copies among the pairs given (pairs
    with a representative, :func:`rep_pairs`)."""
    ra, rb = sym.rep_of[ip], sym.rep_of[jp]
    rel = np.mod(sym.turns[jp] - sym.turns[ip], sym.order)
    back = np.mod(-rel, sym.order)
    forward = (ra < rb) | ((ra == rb) & (rel <= back))
    lo = np.where(forward, ra, rb)
    hi = np.where(forward, rb, ra)
    turn = np.where(forward, rel, back)
    keys = np.stack([kp, lo, hi, turn], axis=1)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.asarray(first, dtype=np.intp)


def solve_symmetric_subproblem(
    problem: Problem,
    sym: Symmetry,
    y_prev: NDArray[Any],
    horizon: float,
    settings: QpSettings,
    time_limit: float,
) -> QpOutcome:
    """One convex subproblem around the representatives' centred waypoints ``y_prev``
    (K+1, M, 2) for makespan ``horizon`` (s); ``QpOutcome.x`` holds the new ``y``.

    Raises :class:`~planner.errors.SolverError` if OSQP returns no usable point.
    """
    k_steps, m, dim = y_prev.shape[0] - 1, y_prev.shape[1], y_prev.shape[2]
    r = problem.robot.radius
    dt = horizon / k_steps
    ny = (k_steps + 1) * m * dim
    reps = sym.reps
    rows_parts: list[tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any]]] = []
    delta = problem.goals[reps] - problem.starts[reps]
    travel = _directions(delta, np.zeros(m)) if dim == 2 else delta
    rows_parts.extend(limit_rows(problem, y_prev, travel, dt, settings.limit_margin))

    # In 3D on the metric's coordinates: a turn about the vertical commutes with scaling z.
    x_full = problem.robot.metric(expand(sym, y_prev))
    kp, ip, jp, _ = rep_pairs(sym, x_full, settings.pair_reach * 2.0 * r)
    keep = _pair_classes(sym, kp, ip, jp)
    kp, ip, jp = kp[keep], ip[keep], jp[keep]
    n_slack = kp.size
    pair_rows = 0
    if n_slack:
        normals = pair_normals(x_full, kp, ip, jp)
        rhs = separation_rhs(x_full, kp, ip, jp, normals, r, settings.sep_margin)
        na = rotate(normals, -sym.angles[ip])  # n . Rot(b) y = (Rot(-b) n) . y
        nb = rotate(normals, -sym.angles[jp])
        if dim != 2:  # n . S Rot(b) y = (S Rot(-b) n) . y
            na, nb = (problem.robot.metric(v) for v in (na, nb))
        ra, rb = sym.rep_of[ip], sym.rep_of[jp]
        slack_idx = ny + np.arange(n_slack)
        for end in (0, 1):
            kk = kp + end
            free = (kk != 0) & (kk != k_steps)
            cnt = int(free.sum())
            rr = np.arange(cnt)
            kf = kk[free]
            cols = [_col(kf, ra[free], d, m, dim) for d in range(dim)]
            cols += [_col(kf, rb[free], d, m, dim) for d in range(dim)]
            vals = [*(-na[free, d] for d in range(dim)), *(nb[free, d] for d in range(dim))]
            rows_parts.append(
                (
                    np.concatenate([rr] * (2 * dim + 1)),
                    np.concatenate([*cols, slack_idx[free]]),
                    np.concatenate([*vals, -np.ones(cnt)]),
                    -rhs[free],
                )
            )
            pair_rows += cnt

    # 3D in a room: the horizontal offsets in a polygon every turn keeps in the box, and z (which
    # a turn keeps) between the floor and the ceiling, a little inside them.
    inset = settings.box_inset * r
    reach = room_reach(problem, sym, inset)
    box = None
    z_room = (-math.inf, math.inf)
    if not math.isinf(reach) and problem.workspace is not None:
        rows_parts.append(_room_rows(problem, sym, k_steps, m, reach))
        z_room = (
            float(problem.workspace.lo[2] - sym.centre[2]),
            float(problem.workspace.hi[2] - sym.centre[2]),
        )
        z_inset = min(inset, 0.25 * (z_room[1] - z_room[0]))
        box = (
            np.array([-math.inf, -math.inf, z_room[0] + z_inset]),
            np.array([math.inf, math.inf, z_room[1] - z_inset]),
        )

    offsets = np.cumsum([0] + [part[3].size for part in rows_parts])[:-1]
    nv = ny + n_slack
    G = sp.csc_matrix(
        (
            np.concatenate([part[2] for part in rows_parts]),
            (
                np.concatenate([p[0] + off for p, off in zip(rows_parts, offsets, strict=True)]),
                np.concatenate([part[1] for part in rows_parts]),
            ),
        ),
        shape=(sum(part[3].size for part in rows_parts), nv),
    )
    h = np.concatenate([part[3] for part in rows_parts])

    sol, status, iters = solve_proximal_qp(
        problem, settings, G, h, y_prev, n_slack, dt, time_limit, box
    )
    y = sol[:ny].reshape(k_steps + 1, m, dim).copy()
    y[0], y[-1] = y_prev[0], y_prev[-1]
    if box is not None:  # the room's floor and ceiling, to OSQP's tolerance
        y[1:-1, :, 2] = np.clip(y[1:-1, :, 2], z_room[0], z_room[1])
    max_slack = float(sol[ny:].max()) if n_slack else 0.0
    return QpOutcome(y, max_slack, status, iters, pair_rows, 0)
