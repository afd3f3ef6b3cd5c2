"""``POST /validate``: simulate and certify a plan someone else computed for a request."""

from __future__ import annotations

from typing import Any

import numpy as np
from fastapi import APIRouter

from api.app import PoolDep
from api.convert import problem_from_request
from api.errors import PROBLEM_RESPONSES, LimitExceededError
from api.schemas import ValidateRequest, ValidationResponse
from api.settings import SettingsDep, enforce_limits
from planner.errors import InvalidInputError, TimeLimitError

router = APIRouter(tags=["plans"])


def _array(value: Any, field: str, ndim: int) -> np.ndarray:
    try:
        out = np.asarray(value, dtype=float)
    except ValueError:
        raise InvalidInputError(field, "rows of different lengths (the array is ragged)") from None
    if out.ndim != ndim or out.shape[-1] != (2 if ndim > 1 else out.shape[-1]):
        want = {1: "(K+1,)", 2: "(N, 2)", 3: "(K+1, N, 2)"}[ndim]
        raise InvalidInputError(field, f"must have shape {want}, got {out.shape}")
    return out


def validate_plan(data: dict[str, Any]) -> dict[str, Any]:
    """The integrator's report of ``data["plan"]`` for ``data["request"]``, with the exact
    certificate as ``"certificate"``. Runs in a planning process."""
    from planner.certificate import certify
    from planner.problem import Plan, Problem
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


@router.post(
    "/validate",
    response_model=ValidationResponse,
    responses=PROBLEM_RESPONSES,
    summary="Simulate and certify a plan",
)
async def validate(body: ValidateRequest, settings: SettingsDep, pool: PoolDep) -> dict[str, Any]:
    """Tracks the plan with the double-integrator simulation and checks it exactly; ``ok`` is the
    integrator's verdict, ``certificate.ok`` the exact continuous-time check."""
    enforce_limits(body.request, settings, prefix="request.")
    limit = settings.validate_time_limit_s
    try:
        return await pool.run(validate_plan, body.model_dump(), limit)  # type: ignore[no-any-return]
    except TimeLimitError:
        # A configured limit the request's size exceeded (413), not a server failure (503).
        raise LimitExceededError(
            "body",
            f"the plan was not checked within {limit:g} s (FORMATION_VALIDATE_TIME_LIMIT_S); "
            "send fewer waypoint rows, robots or obstacle vertices",
        ) from None
