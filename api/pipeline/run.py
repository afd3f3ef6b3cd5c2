"""Run one request end to end: validate, resolve goals, plan, certify, simulate, respond.

The CLI (``formation plan``), the service (``POST /transform``) and the batch jobs all call
:func:`run_request`, so a plan is judged the same way wherever it comes from.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from api.contract import schemas as s
from api.contract.convert import (
    goals_response,
    parse_request,
    problem_from_request,
    request_from_schema,
)
from planner.errors import InfeasibleError, InvalidInputError, TimeLimitError
from planner.problem import Problem
from planner.transformation import plan_transformation, resolve_goals

log = logging.getLogger(__name__)


def run_goals(data: dict[str, Any] | s.TransformRequest) -> dict[str, Any]:
    """Goals, assignment and case only (``formation goals``). Raises InvalidInputError."""
    model = data if isinstance(data, s.TransformRequest) else parse_request(data)
    goals = resolve_goals(request_from_schema(model))
    return goals_response(goals)


def run_request(data: dict[str, Any] | s.TransformRequest) -> dict[str, Any]:
    """The full plan response. Raises InvalidInputError for an invalid request; an infeasible
    one is answered with a status and a reason."""
    from sim.integrator import simulate_plan

    model = data if isinstance(data, s.TransformRequest) else parse_request(data)
    req = request_from_schema(model)
    try:
        result = plan_transformation(req)
    except InfeasibleError as exc:
        return {"status": "infeasible", "reason": str(exc), "field": exc.field, "metrics": {}}
    except TimeLimitError as exc:
        return {"status": "time_limit", "reason": str(exc), "field": "planner.time_limit_s"}
    out = goals_response(result)
    plan = result.result.plan
    if plan is not None:
        report = simulate_plan(result.problem, plan).to_dict()
        out["validation"] = report
        if out["status"] == "ok" and not report.get("ok", False):
            out["status"] = "not_validated"
            out["reason"] = "the integrator rejected the plan: " + "; ".join(
                str(v) for v in report.get("violations", [])
            )
    if out["status"] != "ok" and out.get("times") is not None:
        log.info("returning a %s plan: %s", out["status"], out["reason"])
    return out


def _array(value: Any, field: str, ndim: int) -> np.ndarray:
    try:
        out = np.asarray(value, dtype=float)
    except ValueError:
        raise InvalidInputError(field, "rows of different lengths (the array is ragged)") from None
    if out.ndim != ndim or out.shape[-1] != (2 if ndim > 1 else out.shape[-1]):
        want = {1: "(K+1,)", 2: "(N, 2)", 3: "(K+1, N, 2)"}[ndim]
        raise InvalidInputError(field, f"must have shape {want}, got {out.shape}")
    return out


def run_validate(data: dict[str, Any]) -> dict[str, Any]:
    """The integrator's report of ``data["plan"]`` (``times``, ``waypoints``, optional ``goals``)
    for ``data["request"]``, with the exact certificate as ``"certificate"``. Used by
    ``POST /validate`` (in a planning process) and ``formation validate``."""
    from planner.certificate import certify
    from planner.problem import Plan
    from sim.integrator import simulate_plan

    try:
        base = problem_from_request(data["request"])
    except InvalidInputError as exc:
        raise InvalidInputError(f"request.{exc.field}", exc.reason) from None
    plan_in = data["plan"]
    times = _array(plan_in["times"], "plan.times", 1)
    waypoints = _array(plan_in["waypoints"], "plan.waypoints", 3)
    goals_in = plan_in.get("goals")
    goals = waypoints[-1] if goals_in is None else _array(goals_in, "plan.goals", 2)
    if waypoints.shape[1] != base.n:
        raise InvalidInputError(
            "plan.waypoints", f"{waypoints.shape[1]} robots per row, the request has {base.n}"
        )
    if goals.shape[0] != base.n:
        raise InvalidInputError("plan.goals", f"{goals.shape[0]} goals, the request has {base.n}")
    try:
        problem = Problem.build(base.starts, goals, base.robot, base.obstacles)
    except InvalidInputError as exc:
        # The plan's goals stand in for the request's target; any other field is the request's.
        if exc.field.startswith("target"):
            field = exc.field.replace("target", "plan.goals", 1)
            raise InvalidInputError(field, exc.reason) from None
        raise InvalidInputError(f"request.{exc.field}", exc.reason) from None
    plan = Plan(times=times, positions=waypoints)
    report = simulate_plan(problem, plan).to_dict()
    report["certificate"] = certify(problem, plan).to_dict()
    return report


__all__ = ["InvalidInputError", "run_goals", "run_request", "run_validate"]
