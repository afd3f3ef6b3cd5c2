"""The route handlers' dependencies, as ``Annotated`` aliases: settings, the planning pool and the
job manager (both made in the app's lifespan and kept on ``app.state``). All are coroutines:
FastAPI runs a plain function dependency in a worker thread, a hop per request for nothing."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from api.jobs.manager import JobManager
from api.pipeline.pool import PlanningPool
from api.service.settings import SettingsDep


async def get_pool(request: Request) -> PlanningPool:
    return request.app.state.pool  # type: ignore[no-any-return]


async def get_jobs(request: Request) -> JobManager:
    return request.app.state.jobs  # type: ignore[no-any-return]


PoolDep = Annotated[PlanningPool, Depends(get_pool)]
JobsDep = Annotated[JobManager, Depends(get_jobs)]

__all__ = ["JobsDep", "PoolDep", "SettingsDep", "get_jobs", "get_pool"]
