""":class:`Client` (blocking) and :class:`AsyncClient`, on httpx.

Connection failures (the server is not up yet, a refused or timed-out connect) are retried with
exponential backoff; nothing else is, since a POST that reached the server may have run.
"""

from __future__ import annotations

import asyncio
import logging
import time
from typing import Any

import httpx

from formation_client._body import formations_body, request_body, validate_body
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


def _decode(response: httpx.Response) -> Any:
    if response.status_code >= 400:
        raise error_from_response(response)
    return response.json()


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

    def _send(self, method: str, path: str, body: Any = None) -> Any:
        for attempt in range(self.retries + 1):
            try:
                response = self._http.request(method, path, json=body)
            except RETRYABLE as exc:
                if attempt == self.retries:
                    raise
                time.sleep(_retry_delay(method, path, exc, attempt, self.backoff_s))
                continue
            return _decode(response)
        raise AssertionError("unreachable")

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

    async def _send(self, method: str, path: str, body: Any = None) -> Any:
        for attempt in range(self.retries + 1):
            try:
                response = await self._http.request(method, path, json=body)
            except RETRYABLE as exc:
                if attempt == self.retries:
                    raise
                await asyncio.sleep(_retry_delay(method, path, exc, attempt, self.backoff_s))
                continue
            return _decode(response)
        raise AssertionError("unreachable")

    async def transform(self, request: Any, **fields: Any) -> TransformPlan:
        body = request_body(request, fields)
        return TransformPlan.from_json(await self._send("POST", "/transform", body))

    async def formations(self, polygon: Any = None, **params: Any) -> dict[str, Any]:
        return await self._send("POST", "/formations", formations_body(polygon, params))  # type: ignore[no-any-return]

    async def validate(self, request: Any, plan: Any) -> dict[str, Any]:
        return await self._send("POST", "/validate", validate_body(request, plan))  # type: ignore[no-any-return]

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
