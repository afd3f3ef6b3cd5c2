"""ASGI middleware of the service: the body-size limit, read before anything parses the body."""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.pipeline.errors import LimitExceededError
from api.service.problems import problem_for
from api.service.settings import Settings


class BodyLimitMiddleware:
    """Answer 413 for a body past ``max_body_bytes``: the declared Content-Length first, then the
    bytes actually received (a chunked body has no Content-Length)."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.limit = settings.max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            await self._too_large(scope, receive, send, int(declared))
            return
        chunks: list[bytes] = []
        size = 0
        more = True
        while more:
            message = await receive()
            if message["type"] != "http.request":
                break
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.limit:
                await self._too_large(scope, receive, send, size, at_least=True)
                return
            chunks.append(chunk)
            more = message.get("more_body", False)
        body = b"".join(chunks)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _too_large(
        self, scope: Scope, receive: Receive, send: Send, size: int, at_least: bool = False
    ) -> None:
        got = f"at least {size}" if at_least else str(size)
        reason = f"at most {self.limit} bytes (FORMATION_MAX_BODY_BYTES), got {got}"
        await problem_for(LimitExceededError("body", reason))(scope, receive, send)
