"""The HTTP service: :func:`create_app` builds the FastAPI app (``formation serve`` runs it with
uvicorn's ``factory=True``).

The app's lifespan starts the one planning pool (:mod:`api.pipeline.pool`) and the job manager
that feeds it; the event loop only waits on them, which keeps ``/healthz`` prompt while plans run.
Each resource has its router in :mod:`api.service.routes`; every error is answered from the one
table by :mod:`api.service.problems`.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

from api.contract.schemas import CONTRACT_VERSION
from api.jobs.manager import JobManager
from api.jobs.runners import PoolRunner
from api.pipeline.pool import PlanningPool
from api.service.middleware import BodyLimitMiddleware
from api.service.openapi_doc import problem_only_openapi
from api.service.problems import install_problem_handlers
from api.service.routes import formations, jobs, meta, transform, validate
from api.service.settings import Settings, get_settings

log = logging.getLogger(__name__)


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service. ``settings`` (default :func:`get_settings`) also overrides the dependency."""
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        pool = PlanningPool(settings.pool_size)
        pool.warm_up()
        manager = JobManager(
            settings.jobs_dir, PoolRunner(pool), max_requests=settings.jobs_max_requests
        )
        app.state.pool = pool
        app.state.jobs = manager
        log.info("planning pool of %d processes started", settings.pool_size)
        # Jobs survive a restart: pick up unfinished ones now.
        manager.resume()
        try:
            yield
        finally:
            manager.shutdown()
            pool.shutdown()

    app = FastAPI(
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
    app.dependency_overrides[get_settings] = lambda: settings
    app.add_middleware(BodyLimitMiddleware, settings=settings)
    install_problem_handlers(app)  # adds the outermost middleware: keep it last
    for module in (transform, formations, validate, meta, jobs):
        app.include_router(module.router)
    app.openapi = problem_only_openapi(app)  # type: ignore[method-assign]
    return app


__all__ = ["create_app"]
