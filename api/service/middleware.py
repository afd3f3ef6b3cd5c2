"""ASGI middleware of the service, each one rule at the door: access (bearer tokens), requests
in flight, the body's media type and its size. Each answers through the one error table."""

from __future__ import annotations

import hmac
import logging
import time

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.pipeline.errors import (
    LimitExceededError,
    PoolUnavailableError,
    UnauthorizedError,
    UnsupportedMediaTypeError,
)
from api.service.problems import problem_for
from api.service.settings import Settings


class BodyLimitMiddleware:
    """Answer 413 for a body past ``max_body_bytes``: the declared Content-Length first, then the
    bytes actually received (a chunked body has no Content-Length).

    Bodies held at once, over every request of the process, are bounded by
    ``max_buffered_body_bytes``: a body is counted from its first byte (its whole declared length
    at once) until its request is answered, and one that would go past the budget is 503 with
    Retry-After. A client that disconnects mid-body is dropped here: the route never runs.
    """

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.limit = settings.max_body_bytes
        self.budget = settings.max_buffered_body_bytes
        self.held = 0

    def _reserve(self, size: int) -> bool:
        if self.held + size > self.budget:
            return False
        self.held += size
        return True

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        expected = int(declared) if declared is not None and declared.isdigit() else None
        if expected is not None and expected > self.limit:
            await self._too_large(scope, receive, send, expected)
            return
        reserved = 0
        try:
            if expected:
                if not self._reserve(expected):
                    await self._busy(scope, receive, send)
                    return
                reserved = expected
            chunks: list[bytes] = []
            size = 0
            more = True
            while more:
                message = await receive()
                if message["type"] != "http.request":
                    return  # the client went away before its body was whole: nothing to answer
                chunk = message.get("body", b"")
                size += len(chunk)
                if size > self.limit:
                    await self._too_large(scope, receive, send, size, at_least=True)
                    return
                if size > reserved:
                    if not self._reserve(size - reserved):
                        await self._busy(scope, receive, send)
                        return
                    reserved = size
                chunks.append(chunk)
                more = message.get("more_body", False)
            body = b"".join(chunks)
            del chunks
            replayed = False

            async def replay() -> Message:
                nonlocal replayed
                if not replayed:
                    replayed = True
                    return {"type": "http.request", "body": body, "more_body": False}
                return await receive()

            await self.app(scope, replay, send)
        finally:
            self.held -= reserved

    async def _busy(self, scope: Scope, receive: Receive, send: Send) -> None:
        reason = (
            f"{self.held} bytes of bodies are being received or answered "
            f"(FORMATION_MAX_BUFFERED_BODY_BYTES = {self.budget})"
        )
        await problem_for(PoolUnavailableError(reason))(scope, receive, send)

    async def _too_large(
        self, scope: Scope, receive: Receive, send: Send, size: int, at_least: bool = False
    ) -> None:
        got = f"at least {size}" if at_least else str(size)
        reason = f"at most {self.limit} bytes (FORMATION_MAX_BODY_BYTES), got {got}"
        await problem_for(LimitExceededError("body", reason))(scope, receive, send)


#: Paths anyone may reach: liveness for orchestrators, the documentation, the viewer page and
#: their assets (static pages; what they ask of the service needs a token like any request).
OPEN_PATHS = (
    "/healthz", "/docs", "/redoc", "/openapi.json", "/static-offline-docs", "/viewer",
)  # fmt: skip


def _is_open(path: str) -> bool:
    return any(path == p or path.startswith(p + "/") for p in OPEN_PATHS)


class AccessMiddleware:
    """With tokens configured, every request but the open paths needs
    ``Authorization: Bearer <token>`` (401 problem with ``WWW-Authenticate`` otherwise)."""

    def __init__(self, app: ASGIApp, tokens: tuple[str, ...]) -> None:
        self.app = app
        self.tokens = tuple(t.encode() for t in tokens)

    def _allowed(self, scope: Scope) -> bool:
        header = dict(scope.get("headers") or []).get(b"authorization", b"")
        scheme, _, token = header.partition(b" ")
        if scheme.lower() != b"bearer" or not token:
            return False
        # Compare with every token, in constant time per token: no timing hint of a prefix.
        return any([hmac.compare_digest(token.strip(), t) for t in self.tokens])

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not self.tokens or _is_open(scope["path"]):
            await self.app(scope, receive, send)
            return
        if self._allowed(scope):
            await self.app(scope, receive, send)
            return
        error = UnauthorizedError("authorization", "send 'Authorization: Bearer <token>'")
        await problem_for(error)(scope, receive, send)


#: Media types a POST body may have, per path prefix (anything else is 415).
BODY_TYPES: dict[str, tuple[str, ...]] = {
    "/jobs": ("application/json", "application/x-ndjson", "application/jsonl"),
    "": ("application/json",),
}


class MediaTypeMiddleware:
    """A POST body must say it is JSON (``application/json``, or JSON lines on ``/jobs``):
    anything else is 415. This is also what keeps other sites' pages from posting here, since a
    cross-site JSON request needs a CORS preflight that is refused unless origins are allowed."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        # POST only: no route takes PUT or PATCH, and those are 405 (with Allow), not 415.
        if scope["type"] != "http" or scope["method"] != "POST":
            await self.app(scope, receive, send)
            return
        raw = dict(scope.get("headers") or []).get(b"content-type", b"").decode("latin-1")
        media = raw.split(";")[0].strip().lower()
        path = scope["path"]
        allowed = next(types for prefix, types in BODY_TYPES.items() if path.startswith(prefix))
        if media in allowed:
            await self.app(scope, receive, send)
            return
        error = UnsupportedMediaTypeError(
            "content-type", f"got {media or 'none'!r}; send {' or '.join(allowed)}"
        )
        await problem_for(error)(scope, receive, send)


class InFlightMiddleware:
    """At most ``limit`` requests answered at once (the open paths aside), so memory stays
    bounded under load: past it, 503 with Retry-After at once. A request takes its slot only
    once its body is whole (this middleware runs inside :class:`BodyLimitMiddleware`), so clients
    that never finish a body hold no slot."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app = app
        self.limit = limit
        self.active = 0

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or _is_open(scope["path"]):
            await self.app(scope, receive, send)
            return
        if self.active >= self.limit:
            reason = f"{self.active} requests in flight (FORMATION_MAX_IN_FLIGHT = {self.limit})"
            await problem_for(PoolUnavailableError(reason))(scope, receive, send)
            return
        self.active += 1
        # When the request arrived, for its deadline (api.pipeline.deadline): Starlette's
        # ``request.state`` reads this dict.
        scope.setdefault("state", {})["arrived"] = time.monotonic()
        try:
            await self.app(scope, receive, send)
        finally:
            self.active -= 1


class HeadAsGetMiddleware:
    """``HEAD`` of any ``GET`` route (``HEAD /healthz`` was 405): the route answers it as a GET
    and the server sends the headers only (uvicorn drops the body of a HEAD answer)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] == "HEAD":
            scope = {**scope, "method": "GET"}
        await self.app(scope, receive, send)


#: Query parameters whose values never reach the access log (a token sent in the URL).
SECRET_PARAMS = ("token", "key", "secret", "password", "auth", "credential", "signature")


def redact_query(path: str) -> str:
    """``path`` with the values of secret-looking query parameters replaced by ``***``."""
    base, sep, query = path.partition("?")
    if not sep:
        return path
    parts = []
    for pair in query.split("&"):
        name, eq, _ = pair.partition("=")
        secret = any(word in name.lower() for word in SECRET_PARAMS)
        parts.append(f"{name}{eq}***" if secret and eq else pair)
    return base + "?" + "&".join(parts)


class RedactedAccessLog(logging.Filter):
    """On uvicorn's access log: the request line's query string redacted (:func:`redact_query`),
    so a token passed as ``?access_token=...`` is never written to a log."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if isinstance(args, tuple) and len(args) >= 3 and isinstance(args[2], str):
            record.args = (*args[:2], redact_query(args[2]), *args[3:])
        return True


def redact_access_log() -> None:
    """Install :class:`RedactedAccessLog` on uvicorn's access logger (once per process)."""
    logger = logging.getLogger("uvicorn.access")
    if not any(isinstance(f, RedactedAccessLog) for f in logger.filters):
        logger.addFilter(RedactedAccessLog())
