"""Straight synchronised lines with CAPT time scaling: every robot starts and stops together and
moves along its own straight line under one rest-to-rest trapezoidal profile."""

from __future__ import annotations

import time

import numpy as np

from planner.problem import Plan, PlanResult, Problem, SolverInfo, Status
from planner.trajectory._common import out_of_time
from planner.trajectory.options import PlanOptions
from planner.trajectory.profile import trapezoid_samples
from planner.trajectory.registry import register

SAMPLES = 21


@register("straight", cost_rank=20, description="straight synchronised lines (CAPT time scaling)")
def plan_straight(problem: Problem, options: PlanOptions) -> PlanResult:
    start = time.perf_counter()
    if options.remaining() <= 0:
        return out_of_time(options, "straight", start, "timing the straight lines")
    delta = problem.goals - problem.starts
    lengths = np.linalg.norm(delta, axis=1)
    longest = float(lengths.max())
    times, s = trapezoid_samples(longest, problem.robot.max_speed, problem.robot.max_accel, SAMPLES)
    frac = s / longest if longest > 0 else np.linspace(0.0, 1.0, SAMPLES)
    positions = problem.starts[None] + frac[:, None, None] * delta[None]
    positions[-1] = problem.goals
    plan = Plan(times=times, positions=positions)
    return PlanResult(Status.OK, plan, SolverInfo("straight", 1, time.perf_counter() - start))
