"""Prioritised planning on lanes: every robot follows its own polyline, robots wait in turn.

Order: "x before y" when y's straight line passes x's start (x leaves first) or x's goal (y
passes before x arrives). Strongly connected components of that relation go in topological
order; inside a component (a cycle) the robot with the fewest unmet predecessors goes first,
ties front first along the mean direction of motion. With obstacles a second order, with ready
components merged robot by robot, is also tried and the shorter plan kept.

Lanes: in that order robot j gets its straight line if it keeps ``2R`` from the goals of every
earlier robot and the starts of every later robot and ``R`` from the obstacles; else one or two
via points beside the offending disc; else the shortest path on a grid around those discs and
the obstacles, shortened greedily to a polyline. Every lane segment passes an exact distance
check. Such lanes make planning complete for the order (a robot that starts after every earlier
robot has arrived always succeeds).

Timing: each robot takes the smallest start delay, a whole number of steps of a common time
grid, for which the exact continuous-time closest approach to every earlier robot whose lane
comes near is at least ``2R``. Along its lane a robot runs a rest-to-rest trapezoid on every
segment, stretched to whole grid steps when the lane is bent, so it stops at every corner
exactly at a grid time: the sampled plan follows the lane exactly and its speed and discrete
acceleration stay within the limits. The certificate has the last word.
"""

from __future__ import annotations

import heapq
import logging
import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from planner._types import FloatArray
from planner.bounds import makespan_lower_bound, rest_to_rest_time
from planner.errors import TimeLimitError
from planner.geometry import (
    closest_approach,
    point_segment_distance,
    points_polygon_distance,
    segment_polygon_distance,
)
from planner.problem import Plan, PlanResult, Problem, Status
from planner.trajectory._common import (
    failed,
    finished,
    line_conflicts,
    out_of_time,
    precheck,
    segment_segment_distance,
)
from planner.trajectory.level import level_only, on_level
from planner.trajectory.options import PlanOptions
from planner.trajectory.profile import trapezoid_progress
from planner.trajectory.registry import register

log = logging.getLogger(__name__)

METHOD = "lanes"
#: Grid steps per lower-bound makespan (the step is also capped, see :func:`_time_step`).
STEPS = 60
#: Limits are scaled down by this factor so round-off never crosses the certificate's limits.
LIMIT_MARGIN = 1.0 - 1e-4
#: Separation margin (relative to 2R) demanded by the planner's own pair checks.
SEP_MARGIN = 1.0 + 1e-6
#: Extra clearance (relative to R) of lanes from obstacles.
OBSTACLE_MARGIN = 1.0 + 1e-3
#: Cells per side of the lane search grid, at most.
MAX_CELLS = 320
DELAY_CHUNK = 32
#: Bound on (time steps x robots) of the schedule, about 16 bytes each.
MAX_TRAJ_ROWS = 5_000_000


@dataclass(frozen=True)
class Lane:
    """A polyline ``points`` (M+1, 2) run segment by segment, rest to rest.

    Each segment lasts a whole number of grid steps (its fastest profile, slowed in time to the
    next whole step), so every corner is reached at a grid time and sampled exactly: the sampled
    lane never cuts a corner.
    """

    points: FloatArray
    lengths: FloatArray  # (M,)
    begins: FloatArray  # (M,) start time of each segment
    rates: FloatArray  # (M,) fastest duration / used duration, <= 1
    duration: float

    @staticmethod
    def make(points: FloatArray, v: float, a: float, dt: float) -> Lane:
        keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-12])
        pts = points[keep]
        if pts.shape[0] == 1:
            pts = np.vstack([pts, pts])
        lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        fastest = np.where(lengths > 0, rest_to_rest_time(lengths, v, a), 0.0)
        if lengths.size == 1:
            used = fastest  # a straight lane needs no corner on the grid
        else:
            used = np.ceil(fastest / dt - 1e-9) * dt
        with np.errstate(invalid="ignore", divide="ignore"):
            rates = np.where(used > 0, fastest / used, 1.0)
        begins = np.concatenate([[0.0], np.cumsum(used)[:-1]])
        return Lane(pts, lengths, begins, np.minimum(rates, 1.0), float(used.sum()))

    @property
    def bent(self) -> bool:
        return bool(self.points.shape[0] > 2)

    def at(self, t: FloatArray, v: float, a: float) -> FloatArray:
        """Positions (len(t), 2) at local times ``t`` (rest at the ends outside [0, duration])."""
        idx = np.clip(np.searchsorted(self.begins, t, side="right") - 1, 0, self.lengths.size - 1)
        length = self.lengths[idx]
        s = trapezoid_progress((t - self.begins[idx]) * self.rates[idx], length, v, a)
        p0 = self.points[idx]
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(length[:, None] > 0, (self.points[idx + 1] - p0) / length[:, None], 0.0)
        return np.asarray(p0 + s[:, None] * u)


def _time_step(t_lb: float) -> float:
    return t_lb / STEPS


def priority_order(
    problem: Problem, reach: float, interleave: bool = False, centre_first: bool = False
) -> list[int]:
    """Robots in priority order from the straight lines' conflicts; see the module docstring.

    Strongly connected components go in topological order; ``interleave`` merges ready
    components robot by robot (front first) instead of running each component as a block;
    ``centre_first`` breaks ties of the front-first key by the distance from the mean line of
    motion (nearest first).
    """
    n = problem.n
    s, g = problem.starts, problem.goals
    before: list[set[int]] = [set() for _ in range(n)]  # before[y]: robots that must precede y
    pairs = line_conflicts(problem, reach)
    xs = np.concatenate([pairs[:, 0], pairs[:, 1]])
    ys = np.concatenate([pairs[:, 1], pairs[:, 0]])
    on_start = point_segment_distance(s[xs], s[ys], g[ys]) < reach
    on_goal = point_segment_distance(g[xs], s[ys], g[ys]) < reach
    for x, y in zip(xs[on_start].tolist(), ys[on_start].tolist(), strict=True):
        before[y].add(x)  # y passes x's start: x leaves first
    for x, y in zip(xs[on_goal].tolist(), ys[on_goal].tolist(), strict=True):
        before[x].add(y)  # y passes x's goal: y passes before x arrives
    d = (g - s).mean(axis=0)
    norm = float(np.linalg.norm(d))
    u = d / norm if norm > 1e-9 else np.zeros(2)
    key = -(s @ u)  # front first
    if centre_first:
        key = key + 1e-3 * np.abs((s - s.mean(axis=0)) @ np.array([-u[1], u[0]]))
    src = [x for y in range(n) for x in before[y]]
    dst = [y for y in range(n) for _x in before[y]]
    graph = csr_matrix((np.ones(len(src)), (src, dst)), shape=(n, n))
    count, comp = connected_components(graph, directed=True, connection="strong")
    members: list[list[int]] = [[] for _ in range(count)]
    for k in range(n):
        members[int(comp[k])].append(k)
    succ: list[set[int]] = [set() for _ in range(count)]
    for x, y in zip(src, dst, strict=True):
        if comp[x] != comp[y]:
            succ[int(comp[x])].add(int(comp[y]))
    indeg_c = [0] * count
    for c in range(count):
        for e in succ[c]:
            indeg_c[e] += 1
    # Inside a component (a cycle) the robot with the fewest unmet predecessors goes first.
    seqs: list[list[int]] = []
    for c in range(count):
        left = set(members[c])
        seq: list[int] = []
        while left:
            pick = min(left, key=lambda k: (len(before[k] & left), float(key[k]), k))
            seq.append(pick)
            left.remove(pick)
        seqs.append(seq)
    order: list[int] = []
    if not interleave:
        heap = [(float(key[seqs[c][0]]), c) for c in range(count) if indeg_c[c] == 0]
        heapq.heapify(heap)
        while heap:
            _k, c = heapq.heappop(heap)
            order.extend(seqs[c])
            for e in succ[c]:
                indeg_c[e] -= 1
                if indeg_c[e] == 0:
                    heapq.heappush(heap, (float(key[seqs[e][0]]), e))
        return order
    # Interleaved: a merge of the ready components' sequences by the key of their next robot.
    pos = [0] * count
    heap2 = [(float(key[seqs[c][0]]), seqs[c][0], c) for c in range(count) if indeg_c[c] == 0]
    heapq.heapify(heap2)
    while heap2:
        _k, _r, c = heapq.heappop(heap2)
        order.append(seqs[c][pos[c]])
        pos[c] += 1
        if pos[c] < len(seqs[c]):
            nxt = seqs[c][pos[c]]
            heapq.heappush(heap2, (float(key[nxt]), nxt, c))
            continue
        for e in succ[c]:
            indeg_c[e] -= 1
            if indeg_c[e] == 0:
                heapq.heappush(heap2, (float(key[seqs[e][0]]), seqs[e][0], e))
    return order


def _segments_clear(
    a: FloatArray,
    b: FloatArray,
    discs: FloatArray,
    rho: float,
    problem: Problem,
    clearance: float,
) -> NDArray[np.bool_]:
    """Whether each segment a-b ((M, 2) each) keeps ``rho`` from every disc centre (D, 2) and
    ``clearance`` from every obstacle. Returns a boolean (M,)."""
    ok = np.ones(a.shape[0], dtype=bool)
    if discs.size:
        d = point_segment_distance(discs[None, :, :], a[:, None, :], b[:, None, :])
        ok &= d.min(axis=1) >= rho
    for o in problem.obstacles:
        ok &= segment_polygon_distance(a, b, o.vertices) >= clearance
    return ok


def via_lane(
    start: FloatArray,
    goal: FloatArray,
    discs: FloatArray,
    rho: float,
    problem: Problem,
    clearance: float,
) -> FloatArray | None:
    """A small detour of the straight line around the discs it passes too close to: one or two
    via points beside the nearest offending disc, the shortest candidate that passes the exact
    check. None if no candidate does."""
    if not discs.size:
        return None
    ab = goal - start
    length = float(np.linalg.norm(ab))
    if length <= 1e-12:
        return None
    tang = ab / length
    normal = np.array([-tang[1], tang[0]])
    d = point_segment_distance(discs, start[None], goal[None])
    bad = np.flatnonzero(d < rho)
    if bad.size == 0 or bad.size > 4:
        return None
    cands: list[FloatArray] = []
    for c in discs[bad]:
        side = float(np.sign((c - start) @ normal)) or 1.0
        for sgn in (-side, side):  # pass on the far side of the disc first
            for k in (1.02, 1.1, 1.3, 1.7):
                off = c + sgn * k * rho * normal
                cands.append(np.stack([start, off, goal]))
                cands.append(np.stack([start, off - rho * tang, off + rho * tang, goal]))
    cands.sort(key=lambda p: float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()))
    # Every candidate's segments in one exact check.
    a = np.concatenate([p[:-1] for p in cands])
    b = np.concatenate([p[1:] for p in cands])
    owner = np.concatenate([np.full(p.shape[0] - 1, k) for k, p in enumerate(cands)])
    ok = _segments_clear(a, b, discs, rho, problem, clearance)
    bad_owner = np.zeros(len(cands), dtype=bool)
    bad_owner[owner[~ok]] = True
    good = np.flatnonzero(~bad_owner)
    return cands[int(good[0])] if good.size else None


def grid_lane(
    start: FloatArray,
    goal: FloatArray,
    discs: FloatArray,
    rho: float,
    problem: Problem,
    clearance: float,
    margin: float,
) -> FloatArray | None:
    """Shortest 8-connected grid path from ``start`` to ``goal`` keeping ``rho`` from the discs and
    ``clearance`` from the obstacles, within a box ``margin`` around both, shortened greedily to
    a polyline whose every segment passes the exact check. None if there is none."""
    r = problem.robot.radius
    lo = np.minimum(start, goal) - margin
    hi = np.maximum(start, goal) + margin
    h = max(r / 4.0, float((hi - lo).max()) / MAX_CELLS)
    nx = int(math.ceil((hi[0] - lo[0]) / h)) + 1
    ny = int(math.ceil((hi[1] - lo[1]) / h)) + 1
    xs = lo[0] + h * np.arange(nx)
    ys = lo[1] + h * np.arange(ny)
    centres = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
    free = np.ones(centres.shape[0], dtype=bool)
    pad = 0.75 * h
    if discs.size:
        near = discs[np.all((discs > lo - rho - pad) & (discs < hi + rho + pad), axis=1)]
        if near.size:
            dd, _ = cKDTree(near).query(centres, distance_upper_bound=rho + pad)
            free &= dd >= rho + pad
    for o in problem.obstacles:
        free &= points_polygon_distance(centres, o.vertices) >= clearance + pad
    grid = free.reshape(nx, ny)
    ids = -np.ones((nx, ny), dtype=int)
    ids[grid] = np.arange(int(grid.sum()))
    rows: list[FloatArray] = []
    cols: list[FloatArray] = []
    wts: list[FloatArray] = []
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = ids[max(0, -dx) : nx - max(0, dx), max(0, -dy) : ny - max(0, dy)]
        b = ids[max(0, dx) : nx + min(0, dx) or None, max(0, dy) : ny + min(0, dy) or None]
        both = (a >= 0) & (b >= 0)
        rows.append(a[both])
        cols.append(b[both])
        wts.append(np.full(int(both.sum()), h * math.hypot(dx, dy)))
    m = int(grid.sum())
    if m == 0:
        return None
    graph = csr_matrix(
        (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(m, m)
    )

    def nearest_free(p: FloatArray) -> int:
        ij = np.clip(np.round((p - lo) / h).astype(int), 0, [nx - 1, ny - 1])
        best = -1
        best_d = np.inf
        for di in range(-2, 3):
            for dj in range(-2, 3):
                i, j = ij[0] + di, ij[1] + dj
                if 0 <= i < nx and 0 <= j < ny and ids[i, j] >= 0:
                    dist = math.hypot(xs[i] - p[0], ys[j] - p[1])
                    if dist < best_d:
                        best, best_d = int(ids[i, j]), dist
        return best

    src, dst = nearest_free(start), nearest_free(goal)
    if src < 0 or dst < 0:
        return None
    dist, pred = dijkstra(graph, directed=False, indices=src, return_predecessors=True)
    if not np.isfinite(dist[dst]):
        return None
    chain = [dst]
    while chain[-1] != src:
        chain.append(int(pred[chain[-1]]))
    cell_xy = centres[np.flatnonzero(free)]
    pts = np.vstack([start[None], cell_xy[chain[::-1]], goal[None]])
    # Greedy shortcut: from each kept point, jump to the farthest point reachable in one segment.
    out = [pts[0]]
    i = 0
    last = pts.shape[0] - 1
    while i < last:
        cand = np.arange(i + 1, last + 1)
        ok = _segments_clear(
            np.repeat(pts[i][None], cand.size, axis=0), pts[cand], discs, rho, problem, clearance
        )
        if not ok.any():
            return None
        i = int(cand[np.flatnonzero(ok)[-1]])
        out.append(pts[i])
    return np.array(out)


def plan_lanes(
    problem: Problem,
    order: list[int],
    rho: float,
    clearance: float,
    v: float,
    a: float,
    dt: float,
    options: PlanOptions,
) -> tuple[list[Lane | None], int | None]:
    """A lane per robot for ``order``; (lanes, None) or (partial lanes, robot without a lane).
    Raises TimeLimitError at the deadline."""
    n = problem.n
    s, g = problem.starts, problem.goals
    lanes: list[Lane | None] = [None] * n
    r = problem.robot.radius
    for rank, j in enumerate(order):
        if options.remaining() <= 0:
            raise TimeLimitError
        blocked = np.vstack([g[order[:rank]], s[order[rank + 1 :]]]).reshape(-1, 2)
        ends = np.stack([s[j], g[j]])
        if blocked.size and not _segments_clear(ends, ends, blocked, rho, problem, clearance).all():
            return lanes, j  # its own start or goal is too close to a blocked disc
        if _segments_clear(s[[j]], g[[j]], blocked, rho, problem, clearance)[0]:
            lanes[j] = Lane.make(np.stack([s[j], g[j]]), v, a, dt)
            continue
        length = float(np.linalg.norm(g[j] - s[j]))
        pts = via_lane(s[j], g[j], blocked, rho, problem, clearance)
        for margin in (max(10.0 * r, 0.2 * length), max(30.0 * r, 0.6 * length)):
            if pts is not None:
                break
            pts = grid_lane(s[j], g[j], blocked, rho, problem, clearance, margin)
            if pts is not None:
                break
        if pts is None:
            return lanes, j
        lanes[j] = Lane.make(pts, v, a, dt)
    return lanes, None


def _near_lanes(
    lanes: list[Lane], bounds: list[FloatArray], planned: list[int], j: int, sep: float
) -> list[int]:
    """Robots in ``planned`` whose lanes come within ``sep`` of robot j's lane."""
    bj = bounds[j]
    cand = [
        i
        for i in planned
        if not (np.any(bounds[i][0] > bj[1] + sep) or np.any(bj[0] > bounds[i][1] + sep))
    ]
    if not cand:
        return []
    a0, a1 = lanes[j].points[:-1], lanes[j].points[1:]
    segs = [(i, lanes[i].points[:-1], lanes[i].points[1:]) for i in cand]
    owner = np.concatenate([np.full(p0.shape[0], i) for i, p0, _p1 in segs])
    b0 = np.concatenate([p0 for _i, p0, _p1 in segs])
    b1 = np.concatenate([p1 for _i, _p0, p1 in segs])
    ia = np.repeat(np.arange(a0.shape[0]), b0.shape[0])
    ib = np.tile(np.arange(b0.shape[0]), a0.shape[0])
    d = segment_segment_distance(a0[ia], a1[ia], b0[ib], b1[ib])
    close = np.unique(owner[ib[d < sep]])
    return [int(i) for i in close]


def schedule(
    problem: Problem,
    order: list[int],
    lanes: list[Lane],
    dt: float,
    sep: float,
    v: float,
    a: float,
    options: PlanOptions,
) -> tuple[FloatArray, FloatArray] | str | None:
    """Delays (N,) in whole steps of ``dt`` and positions (K+1, N, 2); None at the deadline, a
    reason if some robot finds no delay within the horizon (capped to bound the memory)."""
    n = problem.n
    total = sum(lane.duration for lane in lanes)
    k_cap = min(int(math.ceil(total / dt)) + 4, max(4 * STEPS, MAX_TRAJ_ROWS // max(n, 1)))
    traj = np.repeat(problem.starts[None], k_cap + 1, axis=0).astype(float)
    bounds = [np.vstack([ln.points.min(axis=0), ln.points.max(axis=0)]) for ln in lanes]
    delays = np.zeros(n, dtype=int)
    planned: list[int] = []
    for j in order:
        if options.remaining() <= 0:
            return None
        lane = lanes[j]
        w = (
            int(math.ceil(lane.duration / dt - 1e-9)) + 1
        )  # steps from departure to rest at the goal
        if w >= k_cap:
            return f"robot {j}'s lane lasts longer than the horizon of {k_cap * dt:.3g} s"
        local = lane.at(dt * np.arange(w + 1), v, a)  # (w+1, 2)
        others = _near_lanes(lanes, bounds, planned, j, sep)
        if not others:
            delays[j] = 0
        else:
            oth = np.array(others)
            ot = traj[:, oth, :]  # (K+1, C, 2)
            # The goal must stay free from the arrival on: arrive after the last visit of others.
            d0 = (ot[:-1] - problem.goals[j]).reshape(-1, 2)
            dv = (ot[1:] - ot[:-1]).reshape(-1, 2)
            near = closest_approach(d0, dv).reshape(k_cap, -1).min(axis=1) < sep
            hits = np.flatnonzero(near)
            lo = max(0, int(hits[-1]) + 1 - w + 1) if hits.size else 0
            chosen = -1
            while chosen < 0:
                if options.remaining() <= 0:
                    return None
                cand = np.arange(lo, min(lo + DELAY_CHUNK, k_cap - w + 1))
                if cand.size == 0:
                    return (
                        f"robot {j} finds no waiting time on its lane within "
                        f"{k_cap * dt:.3g} s; try scp or nlp"
                    )
                # windows of others: (D, w+1, C, 2)
                idx = cand[:, None] + np.arange(w + 1)[None, :]
                win = ot[idx]
                pj = np.broadcast_to(local[None, :, None, :], win.shape)
                rel0 = (pj[:, :-1] - win[:, :-1]).reshape(-1, 2)
                rel1 = (pj[:, 1:] - win[:, 1:]).reshape(-1, 2)
                dmin = closest_approach(rel0, rel1 - rel0).reshape(cand.size, -1).min(axis=1)
                # While waiting at the start, nobody may come near it.
                ok = np.flatnonzero(dmin >= sep)
                for c in ok:
                    k0 = int(cand[c])
                    if k0 == 0 or _rest_ok(ot[: k0 + 1], problem.starts[j], sep):
                        chosen = k0
                        break
                lo = int(cand[-1]) + 1
            delays[j] = chosen
        k0 = int(delays[j])
        traj[k0 : k0 + w + 1, j, :] = local
        traj[k0 + w + 1 :, j, :] = local[-1]
        planned.append(j)
    k_end = max(
        2, int(np.max(delays + np.array([math.ceil(ln.duration / dt - 1e-9) for ln in lanes])))
    )
    pos = traj[: k_end + 1].copy()
    pos[0] = problem.starts
    pos[-1] = problem.goals
    return delays * dt, np.asarray(pos)


def _rest_ok(others: FloatArray, point: FloatArray, sep: float) -> bool:
    """Whether trajectories ``others`` (K+1, C, 2) keep ``sep`` from a robot resting at point."""
    if others.shape[0] < 2:
        return bool(np.linalg.norm(others - point, axis=-1).min() >= sep)
    d0 = (others[:-1] - point).reshape(-1, 2)
    dv = (others[1:] - others[:-1]).reshape(-1, 2)
    return bool(closest_approach(d0, dv).min() >= sep)


@register(
    METHOD,
    cost_rank=30,
    description="prioritised lanes around obstacles, robots wait in turn",
    why_not=level_only(METHOD),
)
@on_level
def plan_lanes_method(problem: Problem, options: PlanOptions) -> PlanResult:
    """Plan by prioritised lanes; see the module docstring."""
    started = time.perf_counter()
    pre = precheck(problem, METHOD, started)
    if pre is not None:
        return pre
    r = problem.robot.radius
    v = problem.robot.max_speed * LIMIT_MARGIN
    a = problem.robot.max_accel * LIMIT_MARGIN
    t_lb = max(makespan_lower_bound(problem.starts, problem.goals, v, a), 1e-6)
    dt = _time_step(t_lb)
    sep = 2.0 * r * SEP_MARGIN
    rho = sep * (1.0 + 1e-6)
    clearance = r * OBSTACLE_MARGIN
    best: tuple[FloatArray, FloatArray, list[Lane]] | None = None
    reason = ""
    attempts = 0
    # With obstacles, also the interleaved order and centre-first ties (often better through a
    # corridor); keep the shortest plan.
    variants = [(False, False)]
    if problem.obstacles:
        variants = [(False, False), (True, False), (False, True), (True, True)]
    seen: set[tuple[int, ...]] = set()
    for interleave, centre_first in variants:
        order = priority_order(problem, rho, interleave, centre_first)
        if tuple(order) in seen:
            continue
        seen.add(tuple(order))
        try:
            got = _plan_order(
                problem,
                order,
                rho,
                clearance,
                sep,
                v,
                a,
                dt,
                options,
            )
        except TimeLimitError as exc:
            if best is not None:
                break
            return out_of_time(options, METHOD, started, str(exc))
        attempts += 1
        if isinstance(got, str):
            reason = reason or got
            continue
        if best is None or got[1].shape[0] < best[1].shape[0]:
            best = got
    if best is None:
        return failed(Status.NOT_CERTIFIED, METHOD, reason, started, attempts)
    delays, pos, full = best
    times = dt * np.arange(pos.shape[0])
    bent = sum(1 for ln in full if ln.bent)
    log.debug("lanes: makespan %.3f s, %d bent lanes", times[-1], bent)
    return finished(
        Plan(times=times, positions=pos),
        METHOD,
        started,
        attempts,
        delays=delays.tolist(),
        bent_lanes=bent,
    )


def _plan_order(
    problem: Problem,
    order: list[int],
    rho: float,
    clearance: float,
    sep: float,
    v: float,
    a: float,
    dt: float,
    options: PlanOptions,
) -> tuple[FloatArray, FloatArray, list[Lane]] | str:
    """Lanes and delays for ``order`` (moving a robot without a lane up to twice one place
    earlier): (delays, positions, lanes), or the reason there are none. Raises TimeLimitError."""
    stuck: int | None = None
    lanes: list[Lane | None] = []
    for _attempt in range(3):
        try:
            lanes, stuck = plan_lanes(problem, order, rho, clearance, v, a, dt, options)
        except TimeLimitError:
            raise TimeLimitError("finding lanes") from None
        if stuck is None:
            break
        rank = order.index(stuck)
        if rank == 0:
            break
        order.insert(rank - 1, order.pop(rank))
    if stuck is not None:
        return (
            f"robot {stuck} finds no lane that keeps 2R from the goals of the robots before it "
            "and the starts of the robots after it; try scp or nlp"
        )
    full = [ln for ln in lanes if ln is not None]
    out = schedule(problem, order, full, dt, sep, v, a, options)
    if out is None:
        raise TimeLimitError("choosing waiting times")
    if isinstance(out, str):
        return out
    return out[0], out[1], full
