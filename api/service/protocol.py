"""The service's HTTP/1.1 protocol: uvicorn's httptools protocol with the limits a server on an
open port needs, which uvicorn does not have (issue 23, the service under siege).

- **connections**: at most ``FORMATION_MAX_CONNECTIONS`` open at once; the next one is answered 503
  problem with Retry-After and closed before anything of it is read;
- **headers**: the request line and headers must arrive within ``FORMATION_HEADER_TIMEOUT_S`` of
  the connection opening (or of the first byte of the next request on a kept-alive connection) and
  within ``FORMATION_MAX_HEADER_BYTES``; otherwise 408 or 431 problem, and the connection is closed;
- **bodies**: a body must arrive within ``FORMATION_BODY_TIMEOUT_S`` of its headers, else 408
  problem and the connection is closed (the route sees a disconnect and is never run);
- **cut off**: a request whose task is cancelled (the graceful shutdown ran out) is answered 503
  problem with Retry-After, not uvicorn's text/plain 500.

``formation serve`` runs it (``http=GuardedProtocol``); bare uvicorn takes it as
``--http api.service.protocol:GuardedProtocol``. The limits are read from the settings once per
process. Answers written here are raw HTTP: the app never ran, so no middleware could answer.
"""

from __future__ import annotations

import asyncio
import json
import logging
from typing import Any

from uvicorn.config import Config
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol, RequestResponseCycle
from uvicorn.server import ServerState

from api.service.settings import Settings, get_settings

log = logging.getLogger(__name__)

PROBLEM_JSON = b"application/problem+json"
TYPE_BASE = "https://formation-planner.invalid/problems/"

_PHRASES = {
    408: "Request Timeout",
    431: "Request Header Fields Too Large",
    503: "Service Unavailable",
}


def problem_bytes(
    status: int, slug: str, title: str, field: str, reason: str, retry_after_s: int | None = None
) -> bytes:
    """A whole HTTP/1.1 response carrying an RFC 9457 problem, closing the connection."""
    body = json.dumps(
        {
            "type": TYPE_BASE + slug,
            "title": title,
            "status": status,
            "detail": f"{field}: {reason}",
            "errors": [{"field": field, "reason": reason}],
        }
    ).encode()
    lines = [
        f"HTTP/1.1 {status} {_PHRASES[status]}",
        f"content-type: {PROBLEM_JSON.decode()}",
        f"content-length: {len(body)}",
        "connection: close",
    ]
    if retry_after_s is not None:
        lines.append(f"retry-after: {retry_after_s}")
    return ("\r\n".join(lines) + "\r\n\r\n").encode() + body


def cut_off_response(grace_s: float) -> list[dict[str, Any]]:
    """The ASGI messages of the 503 a request gets when shutdown cuts it off."""
    reason = (
        f"the server is shutting down and this request outlasted the grace of {grace_s:g} s "
        "(FORMATION_SHUTDOWN_GRACE_S); retry"
    )
    raw = problem_bytes(503, "shutting-down", "The server is shutting down", "body", reason, 1)
    head, body = raw.split(b"\r\n\r\n", 1)
    headers = [tuple(line.split(b": ", 1)) for line in head.split(b"\r\n")[1:] if b": " in line]
    return [
        {"type": "http.response.start", "status": 503, "headers": headers},
        {"type": "http.response.body", "body": body, "more_body": False},
    ]


class GuardedProtocol(HttpToolsProtocol):
    """:class:`HttpToolsProtocol` with a connection limit, header and body timeouts, a header size
    limit, and a 503 problem for requests the shutdown cuts off (see the module)."""

    def __init__(
        self,
        config: Config,
        server_state: ServerState,
        app_state: dict[str, Any],
        _loop: asyncio.AbstractEventLoop | None = None,
        settings: Settings | None = None,
    ) -> None:
        super().__init__(config, server_state, app_state, _loop)
        self.settings = settings or get_settings()
        self.header_bytes = 0
        self.headers_done = False
        self.header_timer: asyncio.TimerHandle | None = None
        self.body_timer: asyncio.TimerHandle | None = None
        self.refused = False

    # The connection
    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        limit = self.settings.max_connections
        if len(self.connections) >= limit:
            # Refused before the base class counts it: nothing of it is read or kept.
            self.refused = True
            reason = f"{limit} connections open (FORMATION_MAX_CONNECTIONS); retry"
            transport.write(
                problem_bytes(503, "unavailable", "Too many connections", "connection", reason, 1)
            )
            transport.close()
            return
        super().connection_made(transport)
        self._arm_header_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        if self.refused:
            return
        self._cancel_timers()
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self.refused or self.parser is None:
            return
        if not self.headers_done:
            self.header_bytes += len(data)
        super().data_received(data)
        if not self.headers_done and self.header_bytes > self.settings.max_header_bytes:
            self._answer_and_close(
                431, "headers-too-large", "Request headers too large", "headers",
                f"at most {self.settings.max_header_bytes} bytes of request line and headers "
                f"(FORMATION_MAX_HEADER_BYTES), got at least {self.header_bytes}",
            )  # fmt: skip

    # Parser callbacks
    def on_message_begin(self) -> None:
        super().on_message_begin()
        self.headers_done = False
        if self.header_timer is None:  # the next request on a kept-alive connection
            self.header_bytes = 0
            self._arm_header_timer()

    def on_headers_complete(self) -> None:
        self.headers_done = True
        self.header_bytes = 0
        if self.header_timer is not None:
            self.header_timer.cancel()
            self.header_timer = None
        super().on_headers_complete()
        if self.cycle is not None and self.cycle.more_body:
            timeout = self.settings.body_timeout_s
            self.body_timer = self.loop.call_later(timeout, self._body_timed_out)

    def on_message_complete(self) -> None:
        if self.body_timer is not None:
            self.body_timer.cancel()
            self.body_timer = None
        super().on_message_complete()

    def _start_asgi_task(self, cycle: RequestResponseCycle, app: Any) -> None:
        super()._start_asgi_task(cycle, self._answer_cut_off(app))

    def _answer_cut_off(self, app: Any) -> Any:
        grace = self.settings.shutdown_grace_s

        async def guarded(scope: Any, receive: Any, send: Any) -> None:
            started = False

            async def watch(message: Any) -> None:
                nonlocal started
                if message["type"] == "http.response.start":
                    started = True
                await send(message)

            try:
                await app(scope, receive, watch)
            except asyncio.CancelledError:
                if started:
                    raise
                # Cancelled by the graceful shutdown running out: say so, in the problem format.
                for message in cut_off_response(grace):
                    await send(message)

        return guarded

    # Timeouts
    def _arm_header_timer(self) -> None:
        timeout = self.settings.header_timeout_s
        self.header_timer = self.loop.call_later(timeout, self._headers_timed_out)

    def _cancel_timers(self) -> None:
        for timer in (self.header_timer, self.body_timer):
            if timer is not None:
                timer.cancel()
        self.header_timer = self.body_timer = None

    def _headers_timed_out(self) -> None:
        self.header_timer = None
        if self.headers_done or self.transport.is_closing():
            return
        if self.header_bytes == 0 and self.cycle is not None:
            # An idle kept-alive connection: close it without an answer nobody asked for.
            self.transport.close()
            return
        self._answer_and_close(
            408, "request-timeout", "Request timeout", "headers",
            f"the request line and headers did not arrive within "
            f"{self.settings.header_timeout_s:g} s (FORMATION_HEADER_TIMEOUT_S)",
        )  # fmt: skip

    def _body_timed_out(self) -> None:
        self.body_timer = None
        cycle = self.cycle
        if cycle is None or not cycle.more_body or self.transport.is_closing():
            return
        self._answer_and_close(
            408, "request-timeout", "Request timeout", "body",
            f"the body did not arrive within {self.settings.body_timeout_s:g} s of the headers "
            "(FORMATION_BODY_TIMEOUT_S)",
        )  # fmt: skip

    def _answer_and_close(
        self, status: int, slug: str, title: str, field: str, reason: str
    ) -> None:
        """Write a problem and close, unless a response was already started; the request's task
        (if any) sees a disconnect and its answer is dropped."""
        cycle = self.cycle
        if cycle is None or not cycle.response_started:
            self.transport.write(problem_bytes(status, slug, title, field, reason))
            log.warning("%s: %s", field, reason)
        if cycle is not None:
            cycle.disconnected = True
            cycle.message_event.set()
        self._cancel_timers()
        self.transport.close()


__all__ = ["GuardedProtocol", "cut_off_response", "problem_bytes"]
