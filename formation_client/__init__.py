"""Python client of the formation-planner service (httpx and numpy only).

    from formation_client import Client

    with Client("http://127.0.0.1:8000", token=None) as client:
        plan = client.transform(request)          # a TransformPlan; plan.waypoints is (K+1, N, 2)
        report = client.validate(request, plan)   # the plan as it came back: checked again
        files = client.export(plan, "crazyswarm")["files"]
        job = client.submit_job([request, ...])   # a batch, planned in the background
        client.wait_for_job(job["id"])
        plans = client.job_results(job["id"])     # TransformPlans, each with its id

:class:`Client` blocks, :class:`AsyncClient` has the same calls awaitable. ``token`` is sent as
``Authorization: Bearer <token>``. Failed connections are retried with backoff; nothing else is.
Error answers raise :class:`ServiceError` (:class:`InvalidRequest` for 400/422,
:class:`LimitExceeded` for 413, :class:`Unauthorized` for 401/403) whose message names the field.

This package imports nothing of the service (``api``, ``planner``, ``sim``, pydantic), so projects
with their own ``api`` package can use it.
"""

from formation_client._client import DEFAULT_TIMEOUT, DEFAULT_URL, AsyncClient, Client
from formation_client._errors import (
    InvalidRequest,
    LimitExceeded,
    ServiceError,
    Unauthorized,
    error_from_response,
)
from formation_client._plan import Trajectory, TransformPlan

__all__ = [
    "DEFAULT_TIMEOUT",
    "DEFAULT_URL",
    "AsyncClient",
    "Client",
    "InvalidRequest",
    "LimitExceeded",
    "ServiceError",
    "Trajectory",
    "TransformPlan",
    "Unauthorized",
    "error_from_response",
]
