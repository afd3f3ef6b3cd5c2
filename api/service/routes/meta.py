"""``GET /healthz`` and ``GET /version``: the service itself."""

from __future__ import annotations

from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from typing import Any

from fastapi import APIRouter

from api.contract.schemas import CONTRACT_VERSION, HealthResponse, VersionResponse
from api.service.deps import PoolDep

router = APIRouter(tags=["service"])


@lru_cache
def service_version() -> dict[str, Any]:
    """Package and contract versions and the registered planners (imports them once)."""
    from planner.trajectory import available_methods, load_planners

    load_planners()
    try:
        package = version("formation-planner")
    except PackageNotFoundError:
        package = "unknown"
    return {
        "version": package,
        "contract_version": CONTRACT_VERSION,
        "planners": available_methods(),
    }


@router.get("/healthz", response_model=HealthResponse, summary="Liveness")
async def healthz(pool: PoolDep) -> dict[str, Any]:
    """Answers from the event loop, never waiting for the planning pool."""
    return {"status": "ok", "pool_size": pool.size}


@router.get("/version", response_model=VersionResponse, summary="Versions and planners")
def get_version() -> dict[str, Any]:
    # A plain def: the first call imports the planners, which must not block the event loop.
    return service_version()
