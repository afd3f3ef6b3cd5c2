"""``POST /transform``: a certified plan for a request, computed in the planning pool."""

from __future__ import annotations

import time
from functools import partial

from fastapi import APIRouter, Request, Response
from starlette.concurrency import run_in_threadpool

from api.contract.encode import encode
from api.contract.schemas import PlanResponse, TransformRequest
from api.pipeline.errors import answer_for
from api.pipeline.outcome import outcome_for
from api.pipeline.precheck import is_small, precheck
from api.pipeline.run import plan_json
from api.service.decoding import StrictJSONRoute
from api.service.deps import PoolDep, SettingsDep
from api.service.problems import PROBLEM_RESPONSES
from api.service.settings import enforce_limits
from planner.errors import TimeLimitError

router = APIRouter(tags=["plans"], route_class=StrictJSONRoute)


@router.post(
    "/transform",
    response_model=PlanResponse,
    responses=PROBLEM_RESPONSES,
    summary="Plan a formation transformation",
)
async def transform(
    body: TransformRequest, settings: SettingsDep, pool: PoolDep, request: Request
) -> Response:
    """A collision-free, certified plan (status ``ok``) or a plan with a non-ok status and a
    reason (infeasible, time_limit, ...). Invalid input is a 4xx problem naming the field."""
    # The request's deadline counts from when its body was whole (stamped by the in-flight
    # middleware, before it is parsed): what is spent here goes to the planning process.
    arrived = getattr(request.state, "arrived", time.monotonic())
    body = enforce_limits(body, settings)
    # Cheap checks here, not behind a queue: invalid input is a 422 at once whatever the load;
    # on the event loop when they take microseconds, in a thread when they could take longer.
    if is_small(body):
        precheck(body)
    else:
        await run_in_threadpool(partial(precheck, body, obstacles=False))
    limit = body.planner.time_limit_s
    spent = time.monotonic() - arrived
    if spent >= limit:  # reading and checking it took the whole limit: nothing left to plan
        outcome = outcome_for(
            TimeLimitError(
                f"the time limit of {limit:g} s ran out while the request was read and checked "
                f"({spent:.3g} s); raise planner.time_limit_s or send a smaller request"
            )
        )
        return Response(encode(outcome), media_type="application/json")
    try:
        text, _ = await pool.run(
            plan_json,
            (body, time.time(), spent),
            limit + settings.request_grace_s,
            settings.queue_wait_s,
        )
        return Response(text, media_type="application/json")
    except TimeLimitError:
        outcome = outcome_for(
            TimeLimitError(
                f"no plan within planner.time_limit_s = {limit:g} s (+ {settings.request_grace_s:g}"
                " s grace); allow more time or simplify the request"
            )
        )
    except Exception as exc:
        if not answer_for(exc).as_plan:
            raise
        outcome = outcome_for(exc)
    return Response(encode(outcome), media_type="application/json")
