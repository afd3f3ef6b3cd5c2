"""``POST /export``: a smooth plan's files (Crazyswarm CSVs, sampled CSV, JSON) as one JSON
object ``{"files": {name: text}, ...}``, computed in the planning pool (a refit certifies)."""

from __future__ import annotations

from fastapi import APIRouter, Response

from api.contract.encode import encode
from api.contract.schemas import ExportRequest, ExportResponse
from api.pipeline.errors import LimitExceededError
from api.pipeline.export import export as export_plan
from api.service.decoding import StrictJSONRoute
from api.service.deps import PoolDep, SettingsDep
from api.service.problems import PROBLEM_RESPONSES
from api.service.settings import enforce_limits
from planner.errors import TimeLimitError

router = APIRouter(tags=["plans"], route_class=StrictJSONRoute)


@router.post(
    "/export",
    response_model=ExportResponse,
    responses=PROBLEM_RESPONSES,
    summary="Export a smooth plan's files",
)
async def export(body: ExportRequest, settings: SettingsDep, pool: PoolDep) -> Response:
    """The plan's trajectory as files, by name: ``crazyswarm`` one ``uav_trajectory`` CSV per
    robot, ``csv`` samples every ``dt``, ``json`` the trajectory object. ``warnings`` says when
    a robot has more pieces than a Crazyflie holds (31); ``max_pieces`` refits within a limit
    and certifies again (needs ``request``); when it cannot, a 422 problem names
    ``max_pieces``."""
    if body.request is not None:
        enforce_limits(body.request, settings, prefix="request.")
    limit = settings.validate_time_limit_s
    try:
        response, _ = await pool.run(export_plan, body, limit, settings.queue_wait_s)
    except TimeLimitError:
        raise LimitExceededError(
            "body",
            f"the plan was not exported within {limit:g} s (FORMATION_VALIDATE_TIME_LIMIT_S); "
            "send fewer pieces or robots",
        ) from None
    return Response(encode(response), media_type="application/json")
