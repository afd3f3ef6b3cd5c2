"""RFC 9457 ``application/problem+json`` answers, and the app's exception handlers.

Every exception a route lets through is answered here from the one table in
:mod:`api.pipeline.errors`; nothing is re-raised into the server. An exception the table does not
know is a bug: 500, with an error id that is logged with the traceback.
"""

from __future__ import annotations

import json
import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.contract.convert import MAX_JSON_DEPTH, NOT_UTF8, TOO_DEEP, format_loc, json_depth
from api.contract.schemas import ProblemDetails
from api.pipeline.errors import (
    TABLE,
    MalformedBodyError,
    answer_for,
    field_of,
    internal_error,
    reason_of,
)
from planner.errors import InvalidInputError

log = logging.getLogger(__name__)

PROBLEM_JSON = "application/problem+json"
TYPE_BASE = "https://formation-planner.invalid/problems/"


def problem_response(
    status: int,
    slug: str,
    title: str,
    detail: str,
    errors: list[dict[str, str]] | None = None,
    headers: dict[str, str] | None = None,
    **extra: Any,
) -> JSONResponse:
    """An RFC 9457 problem: type, title, status, detail and ``errors`` [{field, reason}]."""
    body = {
        "type": TYPE_BASE + slug,
        "title": title,
        "status": status,
        "detail": detail,
        "errors": errors or [],
        **extra,
    }
    return JSONResponse(body, status_code=status, media_type=PROBLEM_JSON, headers=headers)


def problem_for(exc: BaseException, errors: list[dict[str, str]] | None = None) -> JSONResponse:
    """The problem answer of ``exc`` per the error table (500 with a logged id if unknown)."""
    answer = answer_for(exc)
    extra: dict[str, Any] = {}
    if answer.http_status == 500:
        exc = internal_error(exc)
        extra["error_id"] = exc.error_id
    field, reason = field_of(exc), reason_of(exc)
    items = errors or [{"field": field, "reason": reason}]
    more = f" (and {len(items) - 1} more)" if len(items) > 1 else ""
    detail = f"{items[0]['field']}: {items[0]['reason']}{more}"
    retry = getattr(exc, "retry_after_s", None) or answer.retry_after_s
    headers = dict(answer.headers)
    if retry is not None:
        headers["Retry-After"] = str(retry)
    return problem_response(
        answer.http_status, answer.slug, answer.title, detail, items, headers or None, **extra
    )


def problem_doc(description: str) -> dict[str, Any]:
    """An OpenAPI ``responses=`` entry: a problem+json answer described by ``description``."""
    return {
        "model": ProblemDetails,
        "description": description,
        "content": {PROBLEM_JSON: {"schema": {"$ref": "#/components/schemas/ProblemDetails"}}},
    }


#: OpenAPI ``responses=`` of every POST route: the problem answers it can give.
PROBLEM_RESPONSES: dict[int | str, dict[str, Any]] = {
    400: problem_doc(
        f"Malformed body: not JSON, not UTF-8 text, or nested deeper than {MAX_JSON_DEPTH} levels"
    ),
    413: problem_doc("A configured limit (body size, robots, time limit) is exceeded"),
    422: problem_doc("Invalid request: `errors` names each field and why"),
    500: problem_doc("A server bug: `error_id` names the logged error"),
    503: problem_doc("No planning process could take the request; retry after Retry-After"),
}


def _validation_errors(exc: RequestValidationError) -> list[dict[str, str]]:
    out = []
    for err in exc.errors():
        loc = tuple(err.get("loc", ()))
        if loc and loc[0] == "body":
            loc = loc[1:]
        out.append({"field": format_loc(loc), "reason": str(err.get("msg", "invalid"))})
    return out


async def _on_request_validation(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = exc.errors()
    bad_json = next((e for e in errors if e.get("type") == "json_invalid"), None)
    if bad_json is not None:
        ctx = bad_json.get("ctx") or {}
        where = bad_json.get("loc", ())
        pos = f" at character {where[1]}" if len(where) > 1 else ""
        reason = f"malformed JSON{pos}: {ctx.get('error', bad_json.get('msg', 'invalid'))}"
        return problem_for(MalformedBodyError("body", reason))
    if json_depth(exc.body) > MAX_JSON_DEPTH:
        # No valid request nests this deep: say so, rather than list what failed inside it.
        return problem_for(MalformedBodyError("body", TOO_DEEP))
    items = _validation_errors(exc) or [{"field": "body", "reason": "invalid"}]
    return problem_for(InvalidInputError(items[0]["field"], items[0]["reason"]), items)


#: FastAPI answers a body its JSON decoder fails on with anything but a JSONDecodeError as a bare
#: 400 "There was an error parsing the body", raised from that error: name what it was.
_UNDECODABLE: tuple[tuple[type[BaseException], str], ...] = (
    (UnicodeDecodeError, NOT_UTF8),
    (RecursionError, TOO_DEEP),
)


async def _on_http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    if exc.status_code == 400:
        for cause, reason in _UNDECODABLE:
            if isinstance(exc.__cause__, cause):
                return problem_for(MalformedBodyError("body", reason))
    detail = exc.detail if isinstance(exc.detail, str) else json.dumps(exc.detail)
    slug = {404: "not-found", 405: "method-not-allowed"}.get(exc.status_code, "http-error")
    headers = getattr(exc, "headers", None)
    if exc.status_code == 405:
        # Starlette names the methods of the first route on the path only (/jobs: GET or POST).
        headers = {**(headers or {}), "Allow": ", ".join(allowed_methods(request))}
    return problem_response(
        exc.status_code, slug, detail, f"{request.method} {request.url.path}: {detail}",
        headers=headers,
    )  # fmt: skip


def allowed_methods(request: Request) -> list[str]:
    """Every method some route of the app answers on the request's path (HEAD with GET)."""
    from starlette.routing import Match

    methods: set[str] = set()
    scope = {**request.scope, "method": "GET"}
    routes = list(request.app.router.routes)
    while routes:
        route = routes.pop()
        inner = getattr(route, "original_router", None)  # a router included (with prefix "")
        if inner is not None:
            routes.extend(inner.routes)
            continue
        match, _ = route.matches(scope)
        if match is not Match.NONE:
            methods |= set(getattr(route, "methods", None) or ())
    if "GET" in methods:
        methods.add("HEAD")
    return sorted(methods)


async def _on_exception(request: Request, exc: Exception) -> JSONResponse:
    return problem_for(exc)


class UnexpectedErrorMiddleware:
    """The outermost net: an exception no handler knows becomes a 500 problem with a logged error
    id, answered here rather than re-raised into the server (Starlette's own 500 handler would
    log it as an ASGI failure and re-raise it)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def watch(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, watch)
        except Exception as exc:  # noqa: BLE001 - the last place anything can be answered
            if started:
                internal_error(exc, "streaming a response")  # too late to answer: log it
                return
            await problem_for(exc)(scope, receive, send)


def install_problem_handlers(app: FastAPI) -> None:
    """Answer every exception as problem+json: the table's classes and validation errors by
    handlers, anything else by :class:`UnexpectedErrorMiddleware` (add it last, outermost)."""
    app.add_exception_handler(RequestValidationError, _on_request_validation)  # type: ignore[arg-type]
    app.add_exception_handler(StarletteHTTPException, _on_http)  # type: ignore[arg-type]
    for cls in TABLE:
        if issubclass(cls, Exception):
            app.add_exception_handler(cls, _on_exception)
    app.add_middleware(UnexpectedErrorMiddleware)


__all__ = [
    "PROBLEM_JSON",
    "PROBLEM_RESPONSES",
    "install_problem_handlers",
    "problem_doc",
    "problem_for",
    "problem_response",
]
