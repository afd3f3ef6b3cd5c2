"""``/jobs``: batch jobs in the service. The handlers only translate HTTP; the work is done by
:class:`api.jobs.manager.JobManager` (made in the app's lifespan: a background thread per job
feeding the one planning pool, results kept in SQLite), so the event loop never plans anything.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, StreamingResponse
from starlette.concurrency import run_in_threadpool

from api.contract import schemas as s
from api.jobs.lines import NDJSON, parse_job_body
from api.jobs.manager import JobManager
from api.service.deps import JobsDep, SettingsDep
from api.service.problems import PROBLEM_RESPONSES, problem_response
from api.service.settings import Settings, enforce_limits

log = logging.getLogger(__name__)

router = APIRouter(prefix="/jobs", tags=["jobs"])


def create_job(manager: JobManager, body: bytes, content_type: str, settings: Settings) -> str:
    """Parse and check a job body (raising InvalidInputError or LimitExceededError), store the
    job and start it; return its id. Each request is parsed once, and given the service's
    limits (an omitted time limit is the default clamped to the maximum, as on /transform)."""

    def check(request: s.TransformRequest, prefix: str) -> None:
        enforce_limits(request, settings, prefix=prefix)

    items = parse_job_body(body, content_type, manager.max_requests, check)
    return manager.submit(items)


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


@router.post(
    "",
    status_code=202,
    response_model=s.JobCreated,
    responses={**PROBLEM_RESPONSES, 202: {"description": "Queued"}},
    openapi_extra=_BODY_DOC,
    summary="Queue a batch of requests",
)
async def post_job(request: Request, manager: JobsDep, settings: SettingsDep) -> JSONResponse:
    """Queue a job: ``{"requests": [...]}`` or JSON lines (``application/x-ndjson``). Answers at
    once; poll ``GET /jobs/{id}`` and read ``GET /jobs/{id}/results``."""
    body = await request.body()
    content_type = request.headers.get("content-type", "application/json")
    job_id = await run_in_threadpool(create_job, manager, body, content_type, settings)
    info = await run_in_threadpool(manager.info, job_id)
    total = info["total"] if info else 0
    return JSONResponse(
        {"id": job_id, "status": "queued", "total": total},
        status_code=202,
        headers={"Location": f"{router.prefix}/{job_id}"},
    )


@router.get(
    "/{job_id}",
    response_model=s.JobStatus,
    responses={404: PROBLEM_RESPONSES[422] | {"description": "No such job"}},
    summary="Progress and status of a job",
)
def get_job(job_id: str, manager: JobsDep) -> Any:
    """``status`` is queued, running, done or failed; ``counts`` per result status so far."""
    info = manager.info(job_id)
    return _not_found(job_id) if info is None else info


@router.get(
    "/{job_id}/results",
    responses={
        200: {"content": {NDJSON: {}}, "description": "One result line per finished request"},
        404: PROBLEM_RESPONSES[422] | {"description": "No such job"},
    },
    summary="The finished results of a job, as JSON lines",
)
def get_job_results(job_id: str, manager: JobsDep) -> Any:
    """Result lines in input order; while the job runs, those finished so far."""
    info = manager.info(job_id)
    if info is None:
        return _not_found(job_id)
    return StreamingResponse(
        manager.iter_results(job_id), media_type=NDJSON, headers={"X-Job-Status": info["status"]}
    )
