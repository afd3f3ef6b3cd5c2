"""``POST /validate``: simulate and certify a plan someone else computed for a request."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from api.contract.schemas import ValidateRequest, ValidationResponse
from api.pipeline.errors import PROBLEM_RESPONSES, LimitExceededError
from api.pipeline.run import run_validate
from api.service.app import PoolDep
from api.service.settings import SettingsDep, enforce_limits
from planner.errors import TimeLimitError

router = APIRouter(tags=["plans"])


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
        return await pool.run(run_validate, body.model_dump(), limit)  # type: ignore[no-any-return]
    except TimeLimitError:
        # A configured limit the request's size exceeded (413), not a server failure (503).
        raise LimitExceededError(
            "body",
            f"the plan was not checked within {limit:g} s (FORMATION_VALIDATE_TIME_LIMIT_S); "
            "send fewer waypoint rows, robots or obstacle vertices",
        ) from None
