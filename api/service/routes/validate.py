"""``POST /validate``: simulate and certify a plan someone else computed for a request."""

from __future__ import annotations

from fastapi import APIRouter, Response

from api.contract.encode import encode
from api.contract.schemas import ValidateRequest, ValidationResponse
from api.pipeline.errors import LimitExceededError
from api.pipeline.validate import validate as validate_plan
from api.service.decoding import StrictJSONRoute
from api.service.deps import PoolDep, SettingsDep
from api.service.problems import PROBLEM_RESPONSES
from api.service.settings import enforce_limits
from planner.errors import TimeLimitError

router = APIRouter(tags=["plans"], route_class=StrictJSONRoute)


@router.post(
    "/validate",
    response_model=ValidationResponse,
    responses=PROBLEM_RESPONSES,
    summary="Simulate and certify a plan",
)
async def validate(body: ValidateRequest, settings: SettingsDep, pool: PoolDep) -> Response:
    """Tracks the plan with the double-integrator simulation and checks it exactly; ``ok`` is the
    integrator's verdict, ``certificate.ok`` the exact continuous-time check."""
    enforce_limits(body.request, settings, prefix="request.")
    limit = settings.validate_time_limit_s
    try:
        report, _ = await pool.run(validate_plan, body, limit, settings.queue_wait_s)
    except TimeLimitError:
        # A configured limit the request's size exceeded (413), not a server failure.
        raise LimitExceededError(
            "body",
            f"the plan was not checked within {limit:g} s (FORMATION_VALIDATE_TIME_LIMIT_S); "
            "send fewer waypoint rows, robots or obstacle vertices",
        ) from None
    return Response(encode(report), media_type="application/json")
