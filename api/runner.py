"""Run one request end to end: validate, resolve goals, plan, certify, simulate, respond.

The CLI (``formation plan``), the service (``POST /transform``) and the batch jobs all call
:func:`run_request`, so a plan is judged the same way wherever it comes from.
"""

from __future__ import annotations

import logging
from typing import Any

from api import schemas as s
from api.convert import goals_response, parse_request, request_from_schema
from planner.errors import InfeasibleError, InvalidInputError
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
    out = goals_response(result)
    plan = result.result.plan
    if plan is not None:
        problem = Problem.build(req.start, result.goals.goals, req.robot, req.obstacles)
        report = simulate_plan(problem, plan).to_dict()
        out["validation"] = report
        if out["status"] == "ok" and not report.get("ok", False):
            out["status"] = "not_validated"
            out["reason"] = "the integrator rejected the plan: " + "; ".join(
                str(v) for v in report.get("violations", [])
            )
    if out["status"] != "ok" and out.get("times") is not None:
        log.info("returning a %s plan: %s", out["status"], out["reason"])
    return out


__all__ = ["InvalidInputError", "run_goals", "run_request"]
