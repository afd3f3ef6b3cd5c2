"""SCP over the representatives of a rotationally symmetric problem, from a roundabout.

When turning the problem by ``2 pi / m`` about a centre maps it onto itself
(:mod:`planner.trajectory.symmetry`), SCP plans only one robot per orbit and turns its path into
the others (:mod:`planner.trajectory._symqp`): the QP is m times smaller and the plan exactly
symmetric. The first guess is a roundabout (:mod:`planner.trajectory.roundabout`) on L
interleaved lanes (:func:`choose_lanes`):
the symmetry used is then the subgroup of order m / L. The horizon rises by ``GROWTH`` from the
makespan lower bound until a plan is certified, each horizon from a fresh guess, then
``BISECTIONS`` bisections between the last failure and the success, warm-started from the best
plan, bring it down.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.bounds import makespan_lower_bound
from planner.errors import TimeLimitError
from planner.problem import Plan, Problem
from planner.trajectory._scploop import iterate
from planner.trajectory._scpqp import QpOutcome, QpSettings
from planner.trajectory._symqp import expand, separated, solve_symmetric_subproblem
from planner.trajectory.options import PlanOptions
from planner.trajectory.roundabout import path_lengths, roundabout_guess
from planner.trajectory.symmetry import Symmetry

#: Most lanes of the roundabout (each lane is one more representative in the QP).
MAX_LANES = 4
#: Horizon growth after a failed horizon, and the bisection steps after the first success.
GROWTH = 1.04
BISECTIONS = 3
#: See :func:`choose_lanes`.
LANE_GAIN = 0.05
#: OSQP iterations per symmetric QP: the QPs are small, and an unfinished point is still a
#: usable iterate (the certificate judges every one).
MAX_QP_ITERATIONS = 1000


def choose_lanes(problem: Problem, sym: Symmetry) -> int:
    """The number of lanes L (a divisor of the order, at most ``MAX_LANES``, leaving at least
    two robots per lane): more lanes only where they shorten the roundabout's longest path by
    ``LANE_GAIN`` of the longest straight line, since each costs one more representative in
    every QP."""
    straight = float(np.linalg.norm(problem.goals - problem.starts, axis=1).max())
    best, best_length = 0, math.inf
    for lanes in range(1, MAX_LANES + 1):
        if sym.order % lanes or sym.order // lanes < 2:
            continue
        length = float(path_lengths(problem, sym.subgroup(lanes)).max())
        if length < best_length - LANE_GAIN * straight:
            best, best_length = lanes, length
    return best


def plan_symmetric(
    problem: Problem,
    options: PlanOptions,
    sym: Symmetry,
    k_steps: int,
    qp: QpSettings,
    iterations: int,
    max_factor: float,
    log_state: dict[str, object],
) -> tuple[Plan, dict[str, object]] | None:
    """A certified symmetric plan and what to report of it, or None if no horizon up to
    ``max_factor`` times the lower bound certifies. Raises TimeLimitError at the deadline."""
    lanes = choose_lanes(problem, sym)
    sub = sym.subgroup(lanes)
    qp = replace(qp, max_iter=min(qp.max_iter, MAX_QP_ITERATIONS))

    def step(y: NDArray[Any], horizon: float, left: float) -> QpOutcome:
        return solve_symmetric_subproblem(problem, sub, y, horizon, qp, left)

    def lift(y: NDArray[Any]) -> NDArray[Any]:
        return expand(sub, y)

    def screen(x: NDArray[Any]) -> bool:
        return separated(problem, sub, x)

    v, a = problem.robot.max_speed, problem.robot.max_accel
    t_lb = max(makespan_lower_bound(problem.starts, problem.goals, v, a), 1e-3)
    failed_at, horizon = 0.0, t_lb
    best: tuple[Plan, NDArray[Any]] | None = None
    while best is None and horizon <= max_factor * t_lb:
        y0 = roundabout_guess(problem, sub, k_steps, horizon)
        plan, y = iterate(problem, options, step, lift, y0, horizon, iterations, log_state, screen)
        if plan is not None:
            best = (plan, y)
        else:
            failed_at, horizon = horizon, horizon * GROWTH
    if best is None:
        return None
    for _ in range(BISECTIONS if failed_at > 0 else 0):
        mid = 0.5 * (failed_at + best[0].makespan)
        try:
            plan, y = iterate(
                problem, options, step, lift, best[1], mid, iterations, log_state, screen
            )
        except TimeLimitError:
            break  # the certified plan stands
        if plan is not None:
            best = (plan, y)
        else:
            failed_at = mid
    plan = best[0]
    return plan, {
        "guess": "roundabout",
        "symmetry": sym.order,
        "lanes": lanes,
        "horizon_factor": plan.makespan / t_lb,
    }
