"""Errors at the HTTP edge: the one table from planner exceptions to HTTP answers, RFC 9457
``application/problem+json`` bodies, the exception handlers of the app, and the small wrapper that
carries planner exceptions out of the planning processes (they do not survive pickling: their
``__init__`` takes ``(field, reason)`` but pickle replays only the message).

Every failure of a request answers a 4xx problem naming the field, or (for an instance that is
well formed but has no safe plan) a 200 plan with a non-ok ``status``; nothing answers 500.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

import numpy as np
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import JSONResponse

from api.contract.convert import format_loc
from api.contract.schemas import ProblemDetails
from planner.errors import (
    InfeasibleError,
    InvalidInputError,
    PlannerError,
    SolverError,
    TimeLimitError,
)

log = logging.getLogger(__name__)

PROBLEM_JSON = "application/problem+json"
TYPE_BASE = "https://formation-planner.invalid/problems/"


@dataclass(frozen=True)
class ErrorMapping:
    """How one planner exception is answered.

    ``plan_status``: on an endpoint that answers plans (``POST /transform``) the exception becomes
    a 200 plan with this status and the message as its ``reason``; None means always a problem.
    ``http_status``: the problem's status code everywhere else.
    """

    http_status: int
    slug: str
    title: str
    plan_status: str | None = None


#: THE table: planner exception -> HTTP answer. Looked up along the MRO, so order is irrelevant.
ERROR_TABLE: dict[type[BaseException], ErrorMapping] = {
    InvalidInputError: ErrorMapping(422, "invalid-input", "Invalid request"),
    InfeasibleError: ErrorMapping(422, "infeasible", "No safe plan exists", "infeasible"),
    SolverError: ErrorMapping(503, "solver-error", "A numerical solver failed", "solver_error"),
    TimeLimitError: ErrorMapping(503, "time-limit", "Time limit reached", "time_limit"),
    PlannerError: ErrorMapping(422, "planner-error", "The planner rejected the request"),
    # Not the request's fault: a planning process died (the pool is replaced); retrying is safe.
    BrokenProcessPool: ErrorMapping(503, "unavailable", "A planning process died; retry"),
}
UNEXPECTED = ErrorMapping(422, "unprocessable", "The request could not be processed")


def _problem_doc(description: str) -> dict[str, Any]:
    return {
        "model": ProblemDetails,
        "description": description,
        "content": {PROBLEM_JSON: {"schema": {"$ref": "#/components/schemas/ProblemDetails"}}},
    }


#: OpenAPI ``responses=`` of every POST route: the problem answers it can give.
PROBLEM_RESPONSES: dict[int | str, dict[str, Any]] = {
    400: _problem_doc("Malformed JSON"),
    413: _problem_doc("A configured limit (body size, robots, time limit) is exceeded"),
    422: _problem_doc("Invalid request: `errors` names each field and why"),
}


def mapping_for(exc: BaseException) -> ErrorMapping:
    """The table entry of ``exc``'s nearest class, :data:`UNEXPECTED` if none."""
    for cls in type(exc).__mro__:
        if cls in ERROR_TABLE:
            return ERROR_TABLE[cls]
    return UNEXPECTED


class LimitExceededError(Exception):
    """A request goes past a configured service limit (answered 413, the limit named)."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.field, self.reason))


def problem_response(
    status: int,
    slug: str,
    title: str,
    detail: str,
    errors: list[dict[str, str]] | None = None,
    headers: dict[str, str] | None = None,
) -> JSONResponse:
    """An RFC 9457 problem: type, title, status, detail and ``errors`` [{field, reason}]."""
    body = {
        "type": TYPE_BASE + slug,
        "title": title,
        "status": status,
        "detail": detail,
        "errors": errors or [],
    }
    return JSONResponse(body, status_code=status, media_type=PROBLEM_JSON, headers=headers)


def field_error_response(mapping: ErrorMapping, field: str, reason: str) -> JSONResponse:
    return problem_response(
        mapping.http_status,
        mapping.slug,
        mapping.title,
        f"{field}: {reason}",
        [{"field": field, "reason": reason}],
    )


def planner_error_response(exc: BaseException) -> JSONResponse:
    """The problem answer of a planner (or unexpected) exception per :data:`ERROR_TABLE`."""
    mapping = mapping_for(exc)
    field = getattr(exc, "field", None)
    reason = getattr(exc, "reason", None) or str(exc) or type(exc).__name__
    if mapping is UNEXPECTED:
        log.error("unexpected error answering a request", exc_info=exc)
        reason = f"{type(exc).__name__}: {reason}"
    return field_error_response(mapping, field or "body", reason)


def plan_for_error(exc: BaseException) -> dict[str, Any] | None:
    """A non-ok plan answering ``exc`` if the table says so (HTTP 200), else None."""
    mapping = mapping_for(exc)
    if mapping.plan_status is None:
        return None
    field = getattr(exc, "field", None)
    reason = str(exc) or mapping.title
    return {"status": mapping.plan_status, "reason": reason, "field": field, "metrics": {}}


# --- Carrying exceptions out of the planning processes ----------------------------------------


def run_captured(fn: Callable[[Any], Any], payload: Any) -> tuple[str, Any]:
    """Run ``fn(payload)`` in a worker; return ``("ok", result)`` with non-finite floats and numpy
    values made JSON-safe, or ``("error", (class name, field, reason, message))``.

    Executed inside the process pool, so it must stay a module-level function.
    """
    try:
        return "ok", json_safe(fn(payload))
    except BaseException as exc:  # noqa: BLE001 - everything must cross the process boundary
        if not isinstance(exc, PlannerError):
            log.exception("unexpected error in a planning process")
        field = getattr(exc, "field", None)
        reason = getattr(exc, "reason", None)
        return "error", (type(exc).__name__, field, reason, str(exc))


#: Names the parent rebuilds exceptions from (the worker sends names, not pickled objects).
_REBUILD: dict[str, Callable[[Any, Any, str], BaseException]] = {
    "InvalidInputError": lambda f, r, m: InvalidInputError(f or "body", r or m),
    "InfeasibleError": lambda f, r, m: InfeasibleError(f or "body", r or m),
    "SolverError": lambda f, r, m: SolverError("planner", "failed", m),
    "TimeLimitError": lambda f, r, m: TimeLimitError(m),
    "LimitExceededError": lambda f, r, m: LimitExceededError(f or "body", r or m),
}


class WorkerError(Exception):
    """An unexpected exception in a planning process, rebuilt by name and message."""

    def __init__(self, name: str, message: str) -> None:
        self.name = name
        super().__init__(f"{name}: {message}" if message else name)


def unwrap(outcome: tuple[str, Any]) -> Any:
    """The result of :func:`run_captured`, or its exception raised again in this process."""
    kind, value = outcome
    if kind == "ok":
        return value
    name, field, reason, message = value
    build = _REBUILD.get(name)
    if build is not None:
        raise build(field, reason, message)
    if name in {"PlannerError"}:
        raise PlannerError(message)
    raise WorkerError(name, message)


def json_safe(value: Any) -> Any:
    """``value`` with numpy arrays/scalars as lists/numbers and NaN/inf floats as None."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return value


# --- Exception handlers -------------------------------------------------------------------------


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
    if any(e.get("type") == "json_invalid" for e in errors):
        err = next(e for e in errors if e.get("type") == "json_invalid")
        ctx = err.get("ctx") or {}
        where = err.get("loc", ())
        pos = f" at character {where[1]}" if len(where) > 1 else ""
        reason = f"malformed JSON{pos}: {ctx.get('error', err.get('msg', 'invalid'))}"
        return problem_response(
            400, "malformed-json", "Malformed JSON", f"body: {reason}",
            [{"field": "body", "reason": reason}],
        )  # fmt: skip
    items = _validation_errors(exc)
    first = items[0] if items else {"field": "body", "reason": "invalid"}
    more = f" (and {len(items) - 1} more)" if len(items) > 1 else ""
    detail = f"{first['field']}: {first['reason']}{more}"
    m = ERROR_TABLE[InvalidInputError]
    return problem_response(m.http_status, m.slug, m.title, detail, items)


async def _on_limit(request: Request, exc: LimitExceededError) -> JSONResponse:
    return problem_response(
        413, "limit-exceeded", "Limit exceeded", str(exc),
        [{"field": exc.field, "reason": exc.reason}],
    )  # fmt: skip


async def _on_planner_error(request: Request, exc: PlannerError) -> JSONResponse:
    return planner_error_response(exc)


async def _on_http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    detail = exc.detail if isinstance(exc.detail, str) else json.dumps(exc.detail)
    slug = {404: "not-found", 405: "method-not-allowed"}.get(exc.status_code, "http-error")
    return problem_response(
        exc.status_code, slug, detail, f"{request.method} {request.url.path}: {detail}",
        headers=getattr(exc, "headers", None),
    )  # fmt: skip


async def _on_unexpected(request: Request, exc: Exception) -> JSONResponse:
    return planner_error_response(exc)


def install_error_handlers(app: FastAPI) -> None:
    """Route every exception to a problem+json answer."""
    app.add_exception_handler(RequestValidationError, _on_request_validation)  # type: ignore[arg-type]
    app.add_exception_handler(LimitExceededError, _on_limit)  # type: ignore[arg-type]
    app.add_exception_handler(PlannerError, _on_planner_error)  # type: ignore[arg-type]
    app.add_exception_handler(StarletteHTTPException, _on_http)  # type: ignore[arg-type]
    app.add_exception_handler(Exception, _on_unexpected)
