"""``POST /transform``: a certified plan for a request, computed in the planning pool."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import APIRouter

from api.contract.schemas import PlanResponse, TransformRequest
from api.pipeline.errors import PROBLEM_RESPONSES, plan_for_error
from api.pipeline.run import run_request
from api.service.app import PlanningPool, PoolDep
from api.service.settings import Settings, SettingsDep, enforce_limits
from planner.errors import TimeLimitError

log = logging.getLogger(__name__)

router = APIRouter(tags=["plans"])


async def plan_request(
    request: TransformRequest, settings: Settings, pool: PlanningPool
) -> dict[str, Any]:
    """The plan response of ``request``. Invalid input raises (a 4xx problem); the outcomes the
    error table answers with a plan status (infeasible, time limit, solver failure) are returned
    as a plan with that status and a reason."""
    enforce_limits(request, settings)
    timeout_s = request.planner.time_limit_s + settings.request_grace_s
    try:
        return await pool.run(run_request, request.model_dump(), timeout_s)  # type: ignore[no-any-return]
    except TimeLimitError as exc:
        reason = (
            f"no plan within planner.time_limit_s = {request.planner.time_limit_s:g} s "
            f"(+ {settings.request_grace_s:g} s grace): {exc}; allow more time or simplify"
        )
        log.info("answering time_limit: %s", reason)
        return {"status": "time_limit", "reason": reason, "field": "planner.time_limit_s"}
    except Exception as exc:
        plan = plan_for_error(exc)
        if plan is None:
            raise
        log.info("answering %s: %s", plan["status"], plan["reason"])
        return plan


@router.post(
    "/transform",
    response_model=PlanResponse,
    response_model_exclude_none=False,
    responses=PROBLEM_RESPONSES,
    summary="Plan a formation transformation",
)
async def transform(body: TransformRequest, settings: SettingsDep, pool: PoolDep) -> dict[str, Any]:
    """A collision-free, certified plan (status ``ok``) or a plan with a non-ok status and a
    reason (infeasible, time_limit, ...)."""
    return await plan_request(body, settings, pool)
