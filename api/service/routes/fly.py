"""``POST /fly``: fly one smooth plan on a quadrotor model (rotorpy) in the planning pool,
within ``FORMATION_VALIDATE_TIME_LIMIT_S``."""

from __future__ import annotations

from fastapi import APIRouter, Response

from api.contract.encode import encode
from api.contract.schemas import FlightResponse, FlyRequest
from api.pipeline.errors import LimitExceededError
from api.pipeline.fly import fly_one
from api.service.decoding import StrictJSONRoute
from api.service.deps import PoolDep, SettingsDep
from api.service.problems import PROBLEM_RESPONSES
from api.service.settings import enforce_limits
from planner.errors import TimeLimitError

router = APIRouter(tags=["plans"], route_class=StrictJSONRoute)


@router.post(
    "/fly",
    response_model=FlightResponse,
    responses=PROBLEM_RESPONSES,
    summary="Fly a smooth plan on a quadrotor model",
)
async def fly(body: FlyRequest, settings: SettingsDep, pool: PoolDep) -> Response:
    """Every robot's trajectory flown through rotorpy's vehicle model and SE(3) controller,
    each vehicle hovering at its start first: tracking errors, tilt and rotor saturation per
    robot, the flown vehicles' smallest separation and obstacle clearance, and the margin to
    plan with (``recommended_margin``). ``ok``: they keep 2R and R and end within 5 cm of their
    goals. A server without rotorpy answers 501 saying how to install it."""
    if body.request is not None:
        enforce_limits(body.request, settings, prefix="request.")
    limit = settings.validate_time_limit_s
    try:
        report, _ = await pool.run(fly_one, body, limit, settings.queue_wait_s)
    except TimeLimitError:
        raise LimitExceededError(
            "body",
            f"the plan was not flown within {limit:g} s (FORMATION_VALIDATE_TIME_LIMIT_S); "
            "fly it with `formation fly` (parallel processes), or send fewer robots or a "
            "shorter plan",
        ) from None
    return Response(encode(report), media_type="application/json")
