""":class:`Client` (blocking) and :class:`AsyncClient`, on httpx.

Connection failures (the server is not up yet, a refused or timed-out connect) are retried with
exponential backoff; nothing else is, since a POST that reached the server may have run.
"""

from __future__ import annotations

import asyncio
import json
import logging
import time
from collections.abc import Iterable
from typing import Any
from urllib.parse import quote

import httpx

from formation_client._body import (
    export_body,
    fly_body,
    formations_body,
    job_body,
    request_body,
    validate_body,
)
from formation_client._errors import error_from_response
from formation_client._plan import TransformPlan

log = logging.getLogger("formation_client")

DEFAULT_URL = "http://127.0.0.1:8000"
#: Connect quickly; reads wait for planning (the server answers within time_limit_s + grace).
DEFAULT_TIMEOUT = httpx.Timeout(120.0, connect=5.0)
RETRYABLE = (httpx.ConnectError, httpx.ConnectTimeout)


def _headers(token: str | None) -> dict[str, str]:
    """``Authorization: Bearer <token>`` when a token is given, else no header."""
    if token is None:
        return {}
    if not isinstance(token, str) or not token or any(c.isspace() for c in token):
        raise ValueError("token must be a non-empty string without whitespace (or None)")
    return {"Authorization": f"Bearer {token}"}


def _checked(response: httpx.Response) -> httpx.Response:
    if response.status_code >= 400:
        raise error_from_response(response)
    return response


def _decode(response: httpx.Response) -> Any:
    """The JSON of an answer; None for one without a body (204)."""
    return response.json() if response.content else None


def _job(job_id: str) -> str:
    return "/jobs/" + quote(str(job_id), safe="")


def _list_params(limit: int | None, cursor: str | None) -> dict[str, Any]:
    return {k: v for k, v in (("limit", limit), ("cursor", cursor)) if v is not None}


def _result_lines(response: httpx.Response) -> list[TransformPlan]:
    """The plans of a job's JSON lines, in input order (each with its ``id``)."""
    return [
        TransformPlan.from_json(json.loads(line)) for line in response.text.splitlines() if line
    ]


#: Job states after which nothing changes.
FINISHED = ("done", "failed")


def _finished(status: dict[str, Any], job_id: str, deadline: float | None) -> bool:
    if status["status"] in FINISHED:
        return True
    if deadline is not None and time.monotonic() > deadline:
        raise TimeoutError(f"job {job_id} is still {status['status']} ({status['done']} done)")
    return False


def _retry_delay(method: str, path: str, exc: Exception, attempt: int, backoff_s: float) -> float:
    delay = backoff_s * 2**attempt
    log.info("%s %s: %s; retrying in %.2f s", method, path, exc, delay)
    return delay


class Client:
    """Blocking client of the service at ``base_url``.

    ``token``, when given, is sent as ``Authorization: Bearer <token>`` on every call (services
    configured with a token answer 401 without it, raised as :class:`Unauthorized`). ``retries`` is
    how many times a failed connection is retried, after ``backoff_s``, doubling each time.
    """

    def __init__(
        self,
        base_url: str = DEFAULT_URL,
        token: str | None = None,
        *,
        timeout: float | httpx.Timeout = DEFAULT_TIMEOUT,
        retries: int = 3,
        backoff_s: float = 0.2,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        self.retries = retries
        self.backoff_s = backoff_s
        self._http = httpx.Client(
            base_url=base_url, headers=_headers(token), timeout=timeout, transport=transport
        )

    def _request(
        self, method: str, path: str, body: Any = None, params: dict[str, Any] | None = None
    ) -> httpx.Response:
        for attempt in range(self.retries + 1):
            try:
                response = self._http.request(method, path, json=body, params=params)
            except RETRYABLE as exc:
                if attempt == self.retries:
                    raise
                time.sleep(_retry_delay(method, path, exc, attempt, self.backoff_s))
                continue
            return _checked(response)
        raise AssertionError("unreachable")

    def _send(
        self, method: str, path: str, body: Any = None, params: dict[str, Any] | None = None
    ) -> Any:
        return _decode(self._request(method, path, body, params))

    def transform(self, request: Any, **fields: Any) -> TransformPlan:
        """``POST /transform`` of ``request`` (a dict of the contract, a dataclass or a model);
        keyword arguments replace top-level request fields (``planner={...}``)."""
        return TransformPlan.from_json(
            self._send("POST", "/transform", request_body(request, fields))
        )

    def formations(self, polygon: Any = None, **params: Any) -> dict[str, Any]:
        """``POST /formations`` with PolygonParams (a dict, a model, or keywords n=, radius=...)."""
        return self._send("POST", "/formations", formations_body(polygon, params))  # type: ignore[no-any-return]

    def validate(self, request: Any, plan: Any) -> dict[str, Any]:
        """``POST /validate``: the integrator's report (and ``certificate``) of ``plan``, a
        TransformPlan or a dict with times, waypoints and goals."""
        return self._send("POST", "/validate", validate_body(request, plan))  # type: ignore[no-any-return]

    def export(
        self, plan: Any, format: str = "crazyswarm", *, request: Any = None, **options: Any
    ) -> dict[str, Any]:
        """``POST /export`` of a smooth ``plan`` (a TransformPlan or a dict of the plan):
        ``{"format", "files": {name: text}, "pieces", "makespan", "refit", "certificate",
        "warnings"}``. ``options`` are the request's other fields (``altitude=``, ``dt=``,
        ``max_pieces=``, ``takeoff=``, ``land=``, ...; see ExportRequest in openapi.json), those
        left None the service's defaults; ``max_pieces`` and ``takeoff`` need ``request``."""
        return self._send("POST", "/export", export_body(plan, format, request, options))  # type: ignore[no-any-return]

    def fly(
        self,
        plan: Any,
        request: Any = None,
        *,
        radius: float | None = None,
        vehicle: str | None = None,
        altitude: float | None = None,
    ) -> dict[str, Any]:
        """``POST /fly``: a smooth ``plan`` flown on a quadrotor model (a service with the
        ``flight`` extra; else a 501 ServiceError): tracking errors, the flown separation and
        ``recommended_margin``. ``request`` gives the radius, margin and obstacles; without it
        pass ``radius``."""
        options = {"radius": radius, "vehicle": vehicle, "altitude": altitude}
        return self._send("POST", "/fly", fly_body(plan, request, options))  # type: ignore[no-any-return]

    def submit_job(self, requests: Iterable[Any]) -> dict[str, Any]:
        """``POST /jobs`` of ``requests`` (each may carry an ``id``): ``{"id", "status",
        "total"}``, answered at once; the service plans them in the background."""
        return self._send("POST", "/jobs", job_body(requests))  # type: ignore[no-any-return]

    def job_status(self, job_id: str) -> dict[str, Any]:
        """``GET /jobs/{id}``: ``status``, ``done`` of ``total``, ``counts`` per plan status."""
        return self._send("GET", _job(job_id))  # type: ignore[no-any-return]

    def list_jobs(self, limit: int | None = None, cursor: str | None = None) -> dict[str, Any]:
        """``GET /jobs``: a page of jobs, newest first (``jobs``, ``next_cursor``)."""
        return self._send("GET", "/jobs", params=_list_params(limit, cursor))  # type: ignore[no-any-return]

    def job_results(self, job_id: str) -> list[TransformPlan]:
        """``GET /jobs/{id}/results``: the plans finished so far, in input order, each with
        its ``id``."""
        return _result_lines(self._request("GET", _job(job_id) + "/results"))

    def cancel_job(self, job_id: str) -> None:
        """``DELETE /jobs/{id}``: cancel the job and delete it with its results."""
        self._request("DELETE", _job(job_id))

    def wait_for_job(
        self, job_id: str, timeout_s: float | None = None, poll_s: float = 0.5
    ) -> dict[str, Any]:
        """Poll ``job_status`` every ``poll_s`` until the job is done or failed; its last
        status. Raises TimeoutError after ``timeout_s``."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not _finished(status := self.job_status(job_id), job_id, deadline):
            time.sleep(poll_s)
        return status

    def health(self) -> dict[str, Any]:
        """``GET /healthz``."""
        return self._send("GET", "/healthz")  # type: ignore[no-any-return]

    def version(self) -> dict[str, Any]:
        """``GET /version``: the service and contract versions and the planners."""
        return self._send("GET", "/version")  # type: ignore[no-any-return]

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class AsyncClient:
    """The same calls as :class:`Client` (and the same ``token``), awaitable."""

    def __init__(
        self,
        base_url: str = DEFAULT_URL,
        token: str | None = None,
        *,
        timeout: float | httpx.Timeout = DEFAULT_TIMEOUT,
        retries: int = 3,
        backoff_s: float = 0.2,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        self.retries = retries
        self.backoff_s = backoff_s
        self._http = httpx.AsyncClient(
            base_url=base_url, headers=_headers(token), timeout=timeout, transport=transport
        )

    async def _request(
        self, method: str, path: str, body: Any = None, params: dict[str, Any] | None = None
    ) -> httpx.Response:
        for attempt in range(self.retries + 1):
            try:
                response = await self._http.request(method, path, json=body, params=params)
            except RETRYABLE as exc:
                if attempt == self.retries:
                    raise
                await asyncio.sleep(_retry_delay(method, path, exc, attempt, self.backoff_s))
                continue
            return _checked(response)
        raise AssertionError("unreachable")

    async def _send(
        self, method: str, path: str, body: Any = None, params: dict[str, Any] | None = None
    ) -> Any:
        return _decode(await self._request(method, path, body, params))

    async def transform(self, request: Any, **fields: Any) -> TransformPlan:
        body = request_body(request, fields)
        return TransformPlan.from_json(await self._send("POST", "/transform", body))

    async def formations(self, polygon: Any = None, **params: Any) -> dict[str, Any]:
        return await self._send("POST", "/formations", formations_body(polygon, params))  # type: ignore[no-any-return]

    async def validate(self, request: Any, plan: Any) -> dict[str, Any]:
        return await self._send("POST", "/validate", validate_body(request, plan))  # type: ignore[no-any-return]

    async def export(
        self, plan: Any, format: str = "crazyswarm", *, request: Any = None, **options: Any
    ) -> dict[str, Any]:
        body = export_body(plan, format, request, options)
        return await self._send("POST", "/export", body)  # type: ignore[no-any-return]

    async def fly(
        self,
        plan: Any,
        request: Any = None,
        *,
        radius: float | None = None,
        vehicle: str | None = None,
        altitude: float | None = None,
    ) -> dict[str, Any]:
        options = {"radius": radius, "vehicle": vehicle, "altitude": altitude}
        body = fly_body(plan, request, options)
        return await self._send("POST", "/fly", body)  # type: ignore[no-any-return]

    async def submit_job(self, requests: Iterable[Any]) -> dict[str, Any]:
        return await self._send("POST", "/jobs", job_body(requests))  # type: ignore[no-any-return]

    async def job_status(self, job_id: str) -> dict[str, Any]:
        return await self._send("GET", _job(job_id))  # type: ignore[no-any-return]

    async def list_jobs(
        self, limit: int | None = None, cursor: str | None = None
    ) -> dict[str, Any]:
        params = _list_params(limit, cursor)
        return await self._send("GET", "/jobs", params=params)  # type: ignore[no-any-return]

    async def job_results(self, job_id: str) -> list[TransformPlan]:
        return _result_lines(await self._request("GET", _job(job_id) + "/results"))

    async def cancel_job(self, job_id: str) -> None:
        await self._request("DELETE", _job(job_id))

    async def wait_for_job(
        self, job_id: str, timeout_s: float | None = None, poll_s: float = 0.5
    ) -> dict[str, Any]:
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not _finished(status := await self.job_status(job_id), job_id, deadline):
            await asyncio.sleep(poll_s)
        return status

    async def health(self) -> dict[str, Any]:
        return await self._send("GET", "/healthz")  # type: ignore[no-any-return]

    async def version(self) -> dict[str, Any]:
        return await self._send("GET", "/version")  # type: ignore[no-any-return]

    async def aclose(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()
