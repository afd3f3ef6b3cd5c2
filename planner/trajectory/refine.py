"""Refinement: shorten a certified plan by sequential convex programming warm-started from it.

The cheap planners (lanes, timing) stop at corners and wait; SCP started from their plan, resampled
on a uniform time grid, keeps the same homotopy (who passes whom, which side of each wall) and
searches the horizon down to what the limits allow (in 3D too: SCP's 3D rows, docs/model.md
section 6.6). The certificate judges the result and the
shorter certified plan wins; the original is kept if refinement fails or runs out of time.

Method 1's own path (``formation``) is the answer itself, so its waypoints stay: only its segment
durations are shortened (:mod:`planner.trajectory.retime`), which keeps every separation.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from planner._types import FloatArray
from planner.certificate import certify
from planner.problem import Plan, PlanResult, Problem, Status
from planner.trajectory.options import PlanOptions
from planner.trajectory.retime import retime
from planner.trajectory.scp import METHOD, ScpSettings, run_scp

log = logging.getLogger(__name__)

#: Segments of the resampled warm start.
STEPS = 32
#: Planners whose plans are already optimised over time; refining them adds nothing.
OPTIMISED = frozenset({"scp", "nlp", "identity"})
#: Planners whose waypoints are the answer: refining them only retimes them.
RETIMED = frozenset({"formation"})


def resample(plan: Plan, steps: int) -> FloatArray:
    """Positions (steps+1, N, D) of ``plan`` at ``steps + 1`` uniform times."""
    t = np.linspace(plan.times[0], plan.times[-1], steps + 1)
    k = np.clip(np.searchsorted(plan.times, t, side="right") - 1, 0, len(plan.times) - 2)
    u = (t - plan.times[k]) / (plan.times[k + 1] - plan.times[k])
    p = plan.positions
    return p[k] + u[:, None, None] * (p[k + 1] - p[k])


def refine_plan(problem: Problem, result: PlanResult, options: PlanOptions) -> PlanResult:
    """A shorter certified plan than ``result`` (an ok PlanResult) if SCP finds one in time."""
    if result.plan is None or result.status is not Status.OK:
        return result
    if result.solver.method in OPTIMISED or options.remaining() <= 0:
        return result
    if result.solver.method in RETIMED:
        return retime_result(problem, result, options)
    x0 = resample(result.plan, STEPS)
    refined = run_scp(problem, options, ScpSettings(descents=4), x0, METHOD)
    attempts = result.solver.attempts + (("refine", refined.status.value),)
    cert = certify(problem, refined.plan) if refined.plan is not None else None
    better = (
        refined.status is Status.OK
        and refined.plan is not None
        and cert is not None
        and cert.ok
        and refined.plan.makespan < result.plan.makespan
    )
    log.debug("refine %s: %s", result.solver.method, refined.status.value)
    if not better:
        return replace(result, solver=replace(result.solver, attempts=attempts))
    assert refined.plan is not None
    method = f"{result.solver.method}+{METHOD}"
    return replace(
        refined,
        certificate=cert,
        solver=replace(
            refined.solver,
            method=method,
            iterations=refined.solver.iterations + result.solver.iterations,
            solve_time_s=refined.solver.solve_time_s + result.solver.solve_time_s,
            attempts=attempts,
        ),
    )


def retime_result(problem: Problem, result: PlanResult, options: PlanOptions) -> PlanResult:
    """``result`` (an ok PlanResult) with its segments shortened, same waypoints, if that
    certifies and is shorter; the method becomes ``<method>+retime``."""
    if result.plan is None:
        return result
    plan = retime(result.plan, problem.robot, deadline=options.deadline)
    cert = certify(problem, plan)
    better = cert.ok and plan.makespan < result.plan.makespan
    attempts = result.solver.attempts + (("retime", "ok" if cert.ok else "not_certified"),)
    log.debug("retime %s: certified %s", result.solver.method, cert.ok)
    if not better:
        return replace(result, solver=replace(result.solver, attempts=attempts))
    solver = replace(result.solver, method=f"{result.solver.method}+retime", attempts=attempts)
    return replace(result, plan=plan, certificate=cert, solver=solver)
