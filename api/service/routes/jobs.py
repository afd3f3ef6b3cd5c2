"""``/jobs``: batch jobs in the service. The handlers only translate HTTP; the work is done by
:class:`api.jobs.batch.JobManager` (a background thread per job feeding a process pool, results kept
in SQLite by :class:`api.jobs.store.JobStore`), so the event loop never plans anything.

Configuration (environment): ``FORMATION_JOBS_DIR`` (default ``./.formation-jobs``),
``FORMATION_JOBS_WORKERS`` (default: CPU count), ``FORMATION_JOBS_MAX_REQUESTS`` (default 10000).
Jobs survive a restart: :func:`resume_jobs` (for the app's lifespan) restarts unfinished jobs, and
the router also does it on its first request if nobody called it.
"""

from __future__ import annotations

import logging
import os
from dataclasses import replace
from functools import lru_cache
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Request
from fastapi.responses import JSONResponse, StreamingResponse
from pydantic import BaseModel
from starlette.concurrency import run_in_threadpool

from api.contract.convert import parse_request
from api.contract.schemas import PlannerSpec
from api.jobs.batch import (
    MAX_JOB_REQUESTS_DEFAULT,
    NDJSON,
    BatchItem,
    BatchTooLargeError,
    JobManager,
    MalformedBodyError,
    parse_job_body,
)
from api.pipeline.errors import PROBLEM_RESPONSES, LimitExceededError, problem_response
from api.service.settings import Settings, SettingsDep, enforce_limits
from planner.errors import InvalidInputError

log = logging.getLogger(__name__)

JOBS_DIR_ENV = "FORMATION_JOBS_DIR"
JOBS_WORKERS_ENV = "FORMATION_JOBS_WORKERS"
JOBS_MAX_REQUESTS_ENV = "FORMATION_JOBS_MAX_REQUESTS"
DEFAULT_JOBS_DIR = ".formation-jobs"

router = APIRouter(prefix="/jobs", tags=["jobs"])


class JobCreated(BaseModel):
    id: str
    status: str
    total: int


class JobStatus(BaseModel):
    id: str
    status: str
    total: int
    done: int
    counts: dict[str, int]
    created: float
    updated: float
    error: str | None = None


@lru_cache
def get_job_manager() -> JobManager:
    """The process-wide job manager, configured from the environment (tests override this)."""
    workers = os.environ.get(JOBS_WORKERS_ENV)
    limit = os.environ.get(JOBS_MAX_REQUESTS_ENV)
    return JobManager(
        os.environ.get(JOBS_DIR_ENV) or DEFAULT_JOBS_DIR,
        workers=int(workers) if workers else None,
        max_requests=int(limit) if limit else MAX_JOB_REQUESTS_DEFAULT,
    )


def jobs_dir_exists() -> bool:
    """Whether the configured jobs directory exists (so there may be jobs to resume)."""
    return os.path.isdir(os.environ.get(JOBS_DIR_ENV) or DEFAULT_JOBS_DIR)


def resume_jobs() -> list[str]:
    """Restart the unfinished jobs of the jobs directory (call it from the app's lifespan)."""
    return get_job_manager().resume()


def shutdown_jobs() -> None:
    """Stop the jobs' threads and workers, if they were started (for the app's lifespan)."""
    if get_job_manager.cache_info().currsize:
        get_job_manager().shutdown()
        get_job_manager.cache_clear()


def _ready_manager(manager: Annotated[JobManager, Depends(get_job_manager)]) -> JobManager:
    manager.ensure_resumed()
    return manager


ManagerDep = Annotated[JobManager, Depends(_ready_manager)]


def create_job(manager: JobManager, body: bytes, content_type: str, settings: Settings) -> str:
    """Parse and check a job body (raising InvalidInputError or LimitExceededError), store the
    job and start it; return its id."""

    def check(request: dict[str, Any], prefix: str) -> None:
        enforce_limits(parse_request(request), settings, prefix=prefix)

    items = parse_job_body(body, content_type, manager.max_requests, check)
    return manager.submit([_with_time_limit(item, settings) for item in items])


def _with_time_limit(item: BatchItem, settings: Settings) -> BatchItem:
    """The item with an omitted ``planner.time_limit_s`` set to the default clamped to the
    configured maximum, as ``POST /transform`` does (the input hash stays the user's line's)."""
    request = item.request
    if request is None:
        return item
    planner = request.get("planner") or {}
    if "time_limit_s" in planner:
        return item
    default = PlannerSpec.model_fields["time_limit_s"].default
    limited = {**planner, "time_limit_s": min(default, settings.max_time_limit_s)}
    return replace(item, request={**request, "planner": limited})


def _not_found(job_id: str) -> JSONResponse:
    return problem_response(
        404, "not-found", "No such job", f"no job with id {job_id!r}",
        [{"field": "id", "reason": "no such job"}],
    )  # fmt: skip


def _field_problem(status: int, slug: str, title: str, field: str, reason: str) -> JSONResponse:
    return problem_response(
        status, slug, title, f"{field}: {reason}", [{"field": field, "reason": reason}]
    )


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
                            "description": "requests (CONTRACT.md), each with an optional 'id'",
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
    response_model=JobCreated,
    responses={**PROBLEM_RESPONSES, 202: {"description": "Queued"}},
    openapi_extra=_BODY_DOC,
    summary="Queue a batch of requests",
)
async def post_job(request: Request, manager: ManagerDep, settings: SettingsDep) -> JSONResponse:
    """Queue a job: ``{"requests": [...]}`` or JSON lines (``application/x-ndjson``). Answers at
    once; poll ``GET /jobs/{id}`` and read ``GET /jobs/{id}/results``."""
    body = await request.body()
    content_type = request.headers.get("content-type", "application/json")
    try:
        job_id = await run_in_threadpool(create_job, manager, body, content_type, settings)
    except MalformedBodyError as exc:
        return _field_problem(400, "malformed-json", "Malformed JSON", exc.field, exc.reason)
    except (BatchTooLargeError, LimitExceededError) as exc:
        return _field_problem(413, "limit-exceeded", "Limit exceeded", exc.field, exc.reason)
    except InvalidInputError as exc:
        return _field_problem(422, "invalid-input", "Invalid request", exc.field, exc.reason)
    info = await run_in_threadpool(manager.info, job_id)
    total = info["total"] if info else 0
    return JSONResponse(
        {"id": job_id, "status": "queued", "total": total},
        status_code=202,
        headers={"Location": f"{router.prefix}/{job_id}"},
    )


@router.get(
    "/{job_id}",
    response_model=JobStatus,
    responses={404: PROBLEM_RESPONSES[422] | {"description": "No such job"}},
    summary="Progress and status of a job",
)
def get_job(job_id: str, manager: ManagerDep) -> Any:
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
def get_job_results(job_id: str, manager: ManagerDep) -> Any:
    """Result lines in input order; while the job runs, those finished so far."""
    info = manager.info(job_id)
    if info is None:
        return _not_found(job_id)
    return StreamingResponse(
        manager.iter_results(job_id), media_type=NDJSON, headers={"X-Job-Status": info["status"]}
    )
