"""The HTTP service: :func:`create_app` builds the FastAPI app (``formation serve`` runs it with
uvicorn's ``factory=True``).

The app's lifespan starts the one planning pool (:mod:`api.pipeline.pool`) and the job manager
that feeds it; the event loop only waits on them, which keeps ``/healthz`` prompt while plans run.
Each resource has its router in :mod:`api.service.routes`; every error is answered from the one
table by :mod:`api.service.problems`.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi_offline import FastAPIOffline

from api.contract.schemas import CONTRACT_VERSION
from api.jobs.manager import JobLimits, JobManager
from api.pipeline.pool import PlanningPool, freeze_imports
from api.service.middleware import (
    AccessMiddleware,
    BodyLimitMiddleware,
    HeadAsGetMiddleware,
    InFlightMiddleware,
    MediaTypeMiddleware,
    redact_access_log,
)
from api.service.openapi_doc import problem_only_openapi
from api.service.problems import install_problem_handlers
from api.service.routes import (
    docs,
    export,
    fly,
    formations,
    jobs,
    meta,
    transform,
    validate,
    viewer,
)
from api.service.settings import Settings, get_settings
from api.service.supervision import exit_with_supervisor

log = logging.getLogger(__name__)

#: How long startup waits for the planning processes to be ready (s).
WARM_UP_S = 120.0
#: The longest the lifespan's own shutdown takes once uvicorn's grace is over (s).
SHUTDOWN_TAIL_S = 1.5


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service. ``settings`` (default :func:`get_settings`) is what its handlers get."""
    settings = settings or get_settings()
    redact_access_log()  # a token sent in a query string never reaches the access log

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        exit_with_supervisor()  # under `formation serve --workers N`: die with the supervisor
        pool = PlanningPool(settings.pool_size)
        # Workers import the planner before the service says it is up: no first request pays.
        await asyncio.get_running_loop().run_in_executor(None, pool.warm_up, WARM_UP_S)
        limits = JobLimits(
            max_requests=settings.jobs_max_requests,
            max_queued_jobs=settings.max_queued_jobs,
            max_queued_requests=settings.max_queued_requests,
            ttl_s=settings.jobs_ttl_s,
            lease_s=settings.jobs_lease_s,
        )
        manager = JobManager(settings.jobs_dir, pool, limits)
        app.state.pool = pool
        app.state.jobs = manager
        log.info("planning pool of %d processes started", settings.pool_size)
        # Jobs survive a restart: pick up unfinished ones now.
        manager.resume()
        freeze_imports()  # the service's own startup objects, as in each worker
        try:
            yield
        finally:
            # uvicorn already gave the requests in flight the grace period (and answered those
            # it cut off 503): what is left here is bounded by SHUTDOWN_TAIL_S, so the process
            # exits within the grace plus that. Unfinished jobs are durable and resume.
            manager.shutdown(timeout_s=SHUTDOWN_TAIL_S / 2)
            pool.shutdown(timeout_s=SHUTDOWN_TAIL_S / 2)

    # Docs from fastapi-offline's copies of Swagger UI and ReDoc (mounted by it), on pages of
    # our own (api.service.routes.docs) that load nothing from outside the service.
    app = FastAPIOffline(
        docs_url=None,
        redoc_url=None,
        title="Formation planner",
        version=CONTRACT_VERSION,
        summary="Collision-free, certified transformations of robot swarm formations.",
        description=(
            "One JSON contract (docs/contract.md) for every way in. Invalid requests answer "
            "4xx `application/problem+json` naming the field; a well-formed request with no safe "
            "plan answers 200 with a non-ok `status` and a `reason`."
        ),
        lifespan=lifespan,
    )
    app.state.settings = settings
    # Added innermost first: a request meets access, media type, the body's size (read whole),
    # then the in-flight bound: a slot is taken only once the body has arrived.
    app.add_middleware(HeadAsGetMiddleware)
    app.add_middleware(InFlightMiddleware, limit=settings.max_in_flight)
    app.add_middleware(BodyLimitMiddleware, settings=settings)
    app.add_middleware(MediaTypeMiddleware)
    app.add_middleware(AccessMiddleware, tokens=settings.tokens())
    if settings.origins():
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.origins(),
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["authorization", "content-type"],
        )
    install_problem_handlers(app)  # adds the outermost middleware: keep it last
    for module in (transform, formations, validate, export, fly, meta, jobs, viewer, docs):
        app.include_router(module.router)
    app.openapi = problem_only_openapi(app, settings)  # type: ignore[method-assign]
    return app


__all__ = ["create_app"]
