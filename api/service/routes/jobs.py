"""``/jobs``: batch jobs in the service. The handlers only translate HTTP; the work is done by
:class:`api.jobs.manager.JobManager` (made in the app's lifespan: one scheduler thread feeding the
one planning pool, requests and results kept in SQLite), so the event loop never plans anything.
"""

from __future__ import annotations

import logging
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response
from fastapi.responses import JSONResponse, StreamingResponse
from starlette.concurrency import run_in_threadpool

from api.contract import schemas as s
from api.jobs.intake import job_items
from api.jobs.lines import NDJSON
from api.jobs.manager import JobManager
from api.service.decoding import decoding_slot
from api.service.deps import JobsDep, SettingsDep
from api.service.problems import PROBLEM_RESPONSES, problem_response
from api.service.settings import Settings, enforce_limits
from planner.errors import InvalidInputError

log = logging.getLogger(__name__)

router = APIRouter(prefix="/jobs", tags=["jobs"])


def create_job(manager: JobManager, body: bytes, content_type: str, settings: Settings) -> str:
    """Parse and check a job body (raising InvalidInputError or LimitExceededError), store the
    job and start it; return its id. Each request is parsed once, and given the service's
    limits (an omitted time limit is the default clamped to the maximum, as on /transform)."""

    def check(request: s.TransformRequest, prefix: str) -> s.TransformRequest:
        return enforce_limits(request, settings, prefix=prefix)

    total, items = job_items(body, content_type, manager.max_requests, check)
    return manager.submit(items, total=total)


def _not_found(job_id: str) -> JSONResponse:
    return problem_response(
        404, "not-found", "No such job", f"no job with id {job_id!r}",
        [{"field": "id", "reason": "no such job"}],
    )  # fmt: skip


_BODY_DOC: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "content": {
            "application/json": {
                "schema": {
                    "type": "object",
                    "required": ["requests"],
                    "properties": {
                        "requests": {
                            "type": "array",
                            "items": {"$ref": "#/components/schemas/TransformRequest"},
                            "description": "requests, each with an optional 'id'",
                        }
                    },
                }
            },
            NDJSON: {"schema": {"type": "string", "description": "one request per line"}},
        },
    }
}


_NOT_FOUND: dict[int | str, dict[str, Any]] = {
    404: PROBLEM_RESPONSES[422] | {"description": "No such job"}
}
_QUEUE_FULL: dict[int | str, dict[str, Any]] = {
    429: PROBLEM_RESPONSES[503]
    | {
        "description": "The queue is full (FORMATION_MAX_QUEUED_JOBS or "
        "FORMATION_MAX_QUEUED_REQUESTS); retry after Retry-After"
    }
}


@router.post(
    "",
    status_code=202,
    response_model=s.JobCreated,
    responses={**PROBLEM_RESPONSES, **_QUEUE_FULL, 202: {"description": "Queued"}},
    openapi_extra=_BODY_DOC,
    summary="Queue a batch of requests",
)
async def post_job(request: Request, manager: JobsDep, settings: SettingsDep) -> JSONResponse:
    """Queue a job: ``{"requests": [...]}`` or JSON lines (``application/x-ndjson``). Answers at
    once; poll ``GET /jobs/{id}`` and read ``GET /jobs/{id}/results``. A full queue answers 429
    with Retry-After, and nothing is stored."""
    body = await request.body()
    content_type = request.headers.get("content-type", "application/json")
    async with decoding_slot():  # decoded off the loop, a few bodies at a time
        job_id = await run_in_threadpool(create_job, manager, body, content_type, settings)
    info = await run_in_threadpool(manager.info, job_id)
    total = info["total"] if info else 0
    return JSONResponse(
        {"id": job_id, "status": "queued", "total": total},
        status_code=202,
        headers={"Location": f"{router.prefix}/{job_id}"},
    )


@router.get(
    "",
    response_model=s.JobList,
    responses={422: PROBLEM_RESPONSES[422]},
    summary="The jobs, newest first, a page at a time",
)
def list_jobs(
    manager: JobsDep,
    limit: Annotated[int, Query(ge=1, le=1000, description="jobs per page")] = 100,
    cursor: Annotated[
        str | None, Query(max_length=200, description="next_cursor of the previous page")
    ] = None,
) -> Any:
    """Every job of the jobs folder (whichever server queued it), newest first."""
    try:
        jobs, next_cursor = manager.list(limit, cursor)
    except ValueError:
        raise InvalidInputError("cursor", "not a cursor this service gave") from None
    return {"jobs": jobs, "next_cursor": next_cursor}


@router.get(
    "/{job_id}",
    response_model=s.JobStatus,
    responses=_NOT_FOUND,
    summary="Progress and status of a job",
)
def get_job(job_id: str, manager: JobsDep) -> Any:
    """``status`` is queued, running, done or failed; ``counts`` per result status so far;
    ``expires`` when a finished job will be deleted."""
    info = manager.info(job_id)
    return _not_found(job_id) if info is None else info


@router.delete(
    "/{job_id}",
    status_code=204,
    responses={**_NOT_FOUND, 204: {"description": "Cancelled and deleted"}},
    summary="Cancel a job and delete it with its results",
)
def delete_job(job_id: str, manager: JobsDep) -> Response:
    """Its requests not yet planned never run (one being planned is stopped); its inputs and
    results are deleted, and the job answers 404 from then on."""
    if not manager.delete(job_id):
        return _not_found(job_id)
    return Response(status_code=204)


class ResultLines(StreamingResponse):
    """JSON lines (``application/x-ndjson``), so the document names no other body."""

    media_type = NDJSON


@router.get(
    "/{job_id}/results",
    response_class=ResultLines,
    responses={
        200: {
            "content": {
                NDJSON: {
                    "schema": {
                        "type": "string",
                        "description": "JSON lines, each a PlanResponse (with its id)",
                    }
                }
            },
            "description": (
                "One result line per finished request: each line a PlanResponse with its `id`"
            ),
        },
        **_NOT_FOUND,
    },
    summary="The finished results of a job, as JSON lines",
)
def get_job_results(job_id: str, manager: JobsDep) -> Any:
    """Result lines in input order; while the job runs, those finished so far."""
    info = manager.info(job_id)
    if info is None:
        return _not_found(job_id)
    return ResultLines(manager.iter_results(job_id), headers={"X-Job-Status": info["status"]})
