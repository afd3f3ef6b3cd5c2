"""One request end to end, on types parsed once: plan (goals, trajectory, certificate,
integrator), goals only, or the check of a plan someone else made.

The CLI, the service (in its planning pool) and batch jobs all call these functions with an
already validated :mod:`api.contract.schemas` model and get back the typed response, so a plan is
judged and written the same way wherever it comes from. Invalid input raises
``InvalidInputError``; a well-formed request with no safe plan is a response with a status.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from api.contract import schemas as s
from api.contract.convert import (
    goals_response,
    json_safe,
    plan_response,
    problem_from_request,
    request_from_schema,
)
from api.pipeline.outcome import outcome_for
from planner._types import FloatArray
from planner.certificate import certify
from planner.errors import InfeasibleError, InvalidInputError, SolverError, TimeLimitError
from planner.problem import Plan, Problem
from planner.transformation import plan_transformation, resolve_goals

log = logging.getLogger(__name__)


def goals(request: s.TransformRequest) -> s.PlanResponse:
    """Goals, assignment and case only (``formation goals``). Raises InvalidInputError."""
    return goals_response(resolve_goals(request_from_schema(request)))


def plan(request: s.TransformRequest) -> s.PlanResponse:
    """The plan response of ``request``: planned, certified and validated by the integrator.
    Raises InvalidInputError for an invalid request."""
    from sim.integrator import simulate_plan

    req = request_from_schema(request)
    try:
        result = plan_transformation(req)
    except (InfeasibleError, TimeLimitError, SolverError) as exc:
        return outcome_for(exc)
    trajectory = result.result.plan
    if trajectory is None:
        return plan_response(result)
    report = simulate_plan(result.problem, trajectory)
    out = plan_response(result, report.to_dict())
    if out.status == "ok" and not report.ok:
        out.status = "not_validated"
        out.reason = "the integrator rejected the plan: " + "; ".join(report.violations)
    if out.status != "ok":
        log.info("returning a %s plan: %s", out.status, out.reason)
    return out


def plan_line(request: s.TransformRequest) -> s.PlanResponse:
    """:func:`plan` that never raises (batch lines): any exception becomes the response that
    reports it, per the error table."""
    try:
        return plan(request)
    except Exception as exc:  # noqa: BLE001 - one bad line must never stop a batch
        return outcome_for(exc)


def _array(value: Any, field: str, ndim: int) -> FloatArray:
    out = np.asarray(value, dtype=float)
    if out.ndim != ndim:
        want = {1: "(K+1,)", 2: "(N, 2)", 3: "(K+1, N, 2)"}[ndim]
        raise InvalidInputError(field, f"must have shape {want}, got {out.shape}")
    return out


def _ragged(rows: list[list[list[float]]]) -> bool:
    return len({len(row) for row in rows}) > 1


def validate(body: s.ValidateRequest) -> s.ValidationResponse:
    """The integrator's report of ``body.plan`` for ``body.request``, with the exact certificate
    as ``certificate`` (``POST /validate``, ``formation validate``)."""
    from sim.integrator import simulate_plan

    try:
        base = problem_from_request(body.request)
    except InvalidInputError as exc:
        raise InvalidInputError(f"request.{exc.field}", exc.reason) from None
    if _ragged(body.plan.waypoints):
        raise InvalidInputError("plan.waypoints", "rows of different lengths (the array is ragged)")
    times = _array(body.plan.times, "plan.times", 1)
    waypoints = _array(body.plan.waypoints, "plan.waypoints", 3)
    goals_in = body.plan.goals
    goal_points = waypoints[-1] if goals_in is None else _array(goals_in, "plan.goals", 2)
    if waypoints.shape[1] != base.n:
        raise InvalidInputError(
            "plan.waypoints", f"{waypoints.shape[1]} robots per row, the request has {base.n}"
        )
    if goal_points.shape[0] != base.n:
        raise InvalidInputError(
            "plan.goals", f"{goal_points.shape[0]} goals, the request has {base.n}"
        )
    try:
        problem = Problem.build(base.starts, goal_points, base.robot, base.obstacles)
    except InvalidInputError as exc:
        # The plan's goals stand in for the request's target; any other field is the request's.
        if exc.field.startswith("target"):
            raise InvalidInputError(
                exc.field.replace("target", "plan.goals", 1), exc.reason
            ) from None
        raise InvalidInputError(f"request.{exc.field}", exc.reason) from None
    trajectory = Plan(times=times, positions=waypoints)
    report = json_safe(simulate_plan(problem, trajectory).to_dict())
    report["certificate"] = json_safe(certify(problem, trajectory).to_dict())
    return s.ValidationResponse(**report)


__all__ = ["goals", "plan", "plan_line", "validate"]
