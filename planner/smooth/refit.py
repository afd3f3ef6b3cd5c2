"""Fewer pieces: a certified smooth plan within a piece budget (a Crazyflie holds 31, see
:mod:`api.export.crazyswarm`), rebuilt from a certified linear plan.

Why it is sound: the linear plan's rows are simplified greedily (from each kept row, the
farthest later row that a single straight joint segment reaches while every pair keeps 2R and
every robot R from the obstacles, measured exactly in closed form), the coarse plan is retimed
with the time law and certified as a linear plan (:func:`planner.certificate.certify`), and its
rest-to-rest smoothing (one piece per straight stretch, :func:`rest_to_rest_plan`, which only
revisits configurations of the coarse plan) is certified again with
:func:`planner.smooth.certify_trajectory`. The greedy search assumes that a segment short
enough is safe when a longer one from the same row is (a bisection); the two certificates, not
that assumption, are what make the result ``ok``.
"""

from __future__ import annotations

import numpy as np

from planner.certificate import (
    certify,
    check_deadline,
    obstacle_clearance,
    pair_min_distances,
)
from planner.errors import InfeasibleError, InvalidInputError
from planner.problem import Plan, Problem
from planner.roundoff import clearance_floor, coordinate_scale, separation_floor
from planner.smooth.certify import certify_trajectory
from planner.smooth.construct import QUINTIC, TimeLaw, rest_to_rest_plan
from planner.smooth.trajectory import Trajectory


def _segment_safe(problem: Problem, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether every robot moving straight from ``a`` to ``b`` (N, 2) m keeps 2R and R."""
    r = problem.robot.radius
    seg = Plan(times=np.array([0.0, 1.0]), positions=np.stack([a, b]))
    sep, _ = pair_min_distances(seg, 2.0 * r)
    if sep < separation_floor(r, coordinate_scale(seg.positions, radius=r)):
        return False
    vertices = [o.vertices for o in problem.obstacles]
    scale = coordinate_scale(seg.positions, *vertices, radius=r)
    return obstacle_clearance(seg, problem) >= clearance_floor(r, scale)


def simplified_rows(problem: Problem, plan: Plan, deadline: float | None = None) -> list[int]:
    """Indices of ``plan``'s rows (K+1, N, 2) to keep, first and last included: from each kept
    row the farthest row a straight joint segment reaches safely (bisection, see the module
    docstring). The plan's own segments are assumed safe (it should be certified)."""
    pos = plan.positions
    last = pos.shape[0] - 1
    rows = [0]
    while rows[-1] < last:
        check_deadline(deadline, "simplifying the plan")
        a = rows[-1]
        lo, hi = a + 1, last  # lo: reachable (the plan's own segment); hi: the candidate
        if _segment_safe(problem, pos[a], pos[hi]):
            lo = hi
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if _segment_safe(problem, pos[a], pos[mid]):
                lo = mid
            else:
                hi = mid
        rows.append(lo)
    return rows


def refit_within(
    problem: Problem,
    plan: Plan,
    max_pieces: int,
    law: TimeLaw = QUINTIC,
    deadline: float | None = None,
) -> Trajectory:
    """A certified rest-to-rest trajectory of at most ``max_pieces`` pieces along a
    simplification of ``plan`` (times (K+1,) s, positions (K+1, N, 2) m, certified).

    Raises InfeasibleError (field ``max_pieces``) when the simplest path found needs more
    pieces or does not certify; TimeLimitError past ``deadline``."""
    if max_pieces < 1:
        raise InvalidInputError("max_pieces", f"must be >= 1, got {max_pieces}")
    rows = simplified_rows(problem, plan, deadline)
    pos = plan.positions[rows]
    lim = problem.robot
    lengths = np.linalg.norm(np.diff(pos, axis=0), axis=2).max(axis=1)
    moving = lengths > 0.0
    pos = np.concatenate([pos[:1], pos[1:][moving]])
    lengths = lengths[moving]
    if lengths.size == 0:
        return rest_to_rest_plan(problem, plan, law)
    durations = [law.duration(float(d), lim.max_speed, lim.max_accel) for d in lengths]
    times = float(plan.times[0]) + np.concatenate([[0.0], np.cumsum(durations)])
    coarse = Plan(times=times, positions=pos)
    cert = certify(problem, coarse, deadline)
    if not cert.ok:
        raise InfeasibleError(
            "max_pieces",
            "the simplified plan does not certify as a linear plan: " + "; ".join(cert.violations),
        )
    trajectory = rest_to_rest_plan(problem, coarse, law)
    if trajectory.pieces > max_pieces:
        raise InfeasibleError(
            "max_pieces",
            f"cannot fit within {max_pieces} pieces: the simplest certified path found needs "
            f"{trajectory.pieces} (stops at {trajectory.pieces - 1} corners of the joint path)",
        )
    smooth_cert = certify_trajectory(problem, trajectory, deadline)
    if not smooth_cert.ok:
        raise InfeasibleError(
            "max_pieces",
            "the refitted trajectory does not certify: " + "; ".join(smooth_cert.violations),
        )
    return trajectory
