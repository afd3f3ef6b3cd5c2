"""Python client of the service, on httpx: :class:`Client` (blocking) and :class:`AsyncClient`.

    with Client("http://127.0.0.1:8000") as client:
        plan = client.transform(request)          # a TransformPlan; plan.waypoints is (K+1, N, 2)

Connection failures (the server is not up yet, a refused or timed-out connect) are retried with
exponential backoff; nothing else is, since a POST that reached the server may have run. An
error answer is raised as a :class:`ServiceError` whose message names the field.
"""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import dataclass, field
from typing import Any

import httpx
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel

log = logging.getLogger(__name__)

DEFAULT_URL = "http://127.0.0.1:8000"
#: Connect quickly; reads wait for planning (the server answers within time_limit_s + grace).
DEFAULT_TIMEOUT = httpx.Timeout(120.0, connect=5.0)
RETRYABLE = (httpx.ConnectError, httpx.ConnectTimeout)


class ServiceError(Exception):
    """An error answer (RFC 9457 problem) of the service."""

    def __init__(
        self,
        status_code: int,
        title: str,
        detail: str,
        errors: list[dict[str, str]] | None = None,
        body: Any = None,
    ) -> None:
        self.status_code = status_code
        self.title = title
        self.detail = detail
        self.errors = errors or []
        self.body = body
        super().__init__(f"{status_code} {title}: {detail}")

    def __reduce__(self) -> tuple[Any, ...]:
        args = (self.status_code, self.title, self.detail, self.errors, self.body)
        return (type(self), args)


class InvalidRequest(ServiceError):
    """400 (malformed JSON) or 422 (a field is invalid; ``errors`` names it)."""


class LimitExceeded(ServiceError):
    """413: a configured limit (body size, robots, time limit) is exceeded."""


def error_from_response(response: httpx.Response) -> ServiceError:
    """The typed exception of an error answer (problem+json, or anything else)."""
    try:
        body = response.json()
    except ValueError:
        body = None
    if isinstance(body, dict):
        title = str(body.get("title") or response.reason_phrase)
        detail = str(body.get("detail") or body)
        errors = body.get("errors") if isinstance(body.get("errors"), list) else []
    else:
        title, detail, errors = response.reason_phrase, response.text[:500], []
    code = response.status_code
    cls = LimitExceeded if code == 413 else InvalidRequest if code in (400, 422) else ServiceError
    return cls(code, title, detail, errors, body)


def _array(value: Any, shape_tail: tuple[int, ...] = ()) -> NDArray[np.float64]:
    if value is None:
        return np.empty((0, *shape_tail))
    return np.asarray(value, dtype=float)


@dataclass(frozen=True)
class TransformPlan:
    """A plan answer: ``goals`` (N, 2) m, ``assignment`` (N,), ``times`` (K+1,) s, ``waypoints``
    (K+1, N, 2) m (empty arrays when the status has no plan); ``raw`` is the JSON as received."""

    status: str
    reason: str | None
    case: int | None
    goals: NDArray[np.float64]
    assignment: NDArray[np.int64]
    times: NDArray[np.float64]
    waypoints: NDArray[np.float64]
    metrics: dict[str, Any] = field(default_factory=dict)
    validation: dict[str, Any] = field(default_factory=dict)
    solver: dict[str, Any] = field(default_factory=dict)
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @staticmethod
    def from_json(data: dict[str, Any]) -> TransformPlan:
        assignment = data.get("assignment")
        return TransformPlan(
            status=str(data["status"]),
            reason=data.get("reason"),
            case=data.get("case"),
            goals=_array(data.get("goals"), (2,)),
            assignment=np.asarray(assignment if assignment is not None else [], dtype=np.int64),
            times=_array(data.get("times")),
            waypoints=_array(data.get("waypoints"), (0, 2)),
            metrics=dict(data.get("metrics") or {}),
            validation=dict(data.get("validation") or {}),
            solver=dict(data.get("solver") or {}),
            raw=data,
        )


def _payload(value: Any) -> Any:
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json", exclude_none=True)
    return value


def _request_body(request: Any, overrides: dict[str, Any]) -> dict[str, Any]:
    """The request as a dict; keyword arguments replace top-level fields (``planner=...``)."""
    body = dict(_payload(request))
    body.update({k: _payload(v) for k, v in overrides.items()})
    return body


def _validate_body(request: Any, plan: Any) -> dict[str, Any]:
    if isinstance(plan, TransformPlan):
        plan = {
            "times": plan.times.tolist(),
            "waypoints": plan.waypoints.tolist(),
            "goals": plan.goals.tolist(),
        }
    return {"request": _payload(request), "plan": _payload(plan)}


def _decode(response: httpx.Response) -> Any:
    if response.status_code >= 400:
        raise error_from_response(response)
    return response.json()


class Client:
    """Blocking client. ``retries`` is how many times a failed connection is retried."""

    def __init__(
        self,
        base_url: str = DEFAULT_URL,
        timeout: float | httpx.Timeout = DEFAULT_TIMEOUT,
        retries: int = 3,
        backoff_s: float = 0.2,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        self.retries = retries
        self.backoff_s = backoff_s
        self._http = httpx.Client(base_url=base_url, timeout=timeout, transport=transport)

    def _send(self, method: str, path: str, body: Any = None) -> Any:
        for attempt in range(self.retries + 1):
            try:
                response = self._http.request(method, path, json=body)
            except RETRYABLE as exc:
                if attempt == self.retries:
                    raise
                delay = self.backoff_s * 2**attempt
                log.info("%s %s: %s; retrying in %.2f s", method, path, exc, delay)
                time.sleep(delay)
                continue
            return _decode(response)
        raise AssertionError("unreachable")

    def transform(self, request: dict[str, Any] | BaseModel, **fields: Any) -> TransformPlan:
        """``POST /transform``; keyword arguments replace top-level request fields."""
        return TransformPlan.from_json(
            self._send("POST", "/transform", _request_body(request, fields))
        )

    def formations(self, polygon: dict[str, Any] | BaseModel | None = None, **params: Any) -> dict:
        """``POST /formations`` with PolygonParams (a dict, a model, or keywords n=, radius=...)."""
        return self._send("POST", "/formations", {**dict(_payload(polygon or {})), **params})  # type: ignore[no-any-return]

    def validate(self, request: dict[str, Any] | BaseModel, plan: Any) -> dict[str, Any]:
        """``POST /validate``: the integrator's report (and ``certificate``) of ``plan``, a
        TransformPlan or a dict with times, waypoints and goals."""
        return self._send("POST", "/validate", _validate_body(request, plan))  # type: ignore[no-any-return]

    def health(self) -> dict[str, Any]:
        return self._send("GET", "/healthz")  # type: ignore[no-any-return]

    def version(self) -> dict[str, Any]:
        return self._send("GET", "/version")  # type: ignore[no-any-return]

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class AsyncClient:
    """The same calls as :class:`Client`, awaitable."""

    def __init__(
        self,
        base_url: str = DEFAULT_URL,
        timeout: float | httpx.Timeout = DEFAULT_TIMEOUT,
        retries: int = 3,
        backoff_s: float = 0.2,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        self.retries = retries
        self.backoff_s = backoff_s
        self._http = httpx.AsyncClient(base_url=base_url, timeout=timeout, transport=transport)

    async def _send(self, method: str, path: str, body: Any = None) -> Any:
        for attempt in range(self.retries + 1):
            try:
                response = await self._http.request(method, path, json=body)
            except RETRYABLE as exc:
                if attempt == self.retries:
                    raise
                delay = self.backoff_s * 2**attempt
                log.info("%s %s: %s; retrying in %.2f s", method, path, exc, delay)
                await asyncio.sleep(delay)
                continue
            return _decode(response)
        raise AssertionError("unreachable")

    async def transform(self, request: dict[str, Any] | BaseModel, **fields: Any) -> TransformPlan:
        body = _request_body(request, fields)
        return TransformPlan.from_json(await self._send("POST", "/transform", body))

    async def formations(
        self, polygon: dict[str, Any] | BaseModel | None = None, **params: Any
    ) -> dict[str, Any]:
        return await self._send("POST", "/formations", {**dict(_payload(polygon or {})), **params})  # type: ignore[no-any-return]

    async def validate(self, request: dict[str, Any] | BaseModel, plan: Any) -> dict[str, Any]:
        return await self._send("POST", "/validate", _validate_body(request, plan))  # type: ignore[no-any-return]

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


__all__ = [
    "AsyncClient",
    "Client",
    "InvalidRequest",
    "LimitExceeded",
    "ServiceError",
    "TransformPlan",
]
