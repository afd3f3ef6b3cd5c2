"""The one table from an exception to every answer the edge gives: an HTTP status and problem
type, a plan status (``POST /transform`` and batch lines), and a CLI exit code.

Every way in (the service's routes and handlers, the CLI, batch and jobs) looks an exception up
here with :func:`answer_for`, so the same failure is answered the same way everywhere. The planner's
own exceptions (``planner.errors``) pickle with their fields, so they cross the process pool as
themselves; the exceptions defined here are those of the edge (limits, bodies, the pool).

An exception that is not in the table is a bug: it answers 500 with an error id that is also
logged (:class:`InternalError`), never a 4xx that blames the client.
"""

from __future__ import annotations

import logging
import uuid
from dataclasses import dataclass
from typing import Any

from pebble import ProcessExpired

from planner.errors import (
    FieldError,
    InfeasibleError,
    InvalidInputError,
    PlannerError,
    SolverError,
    TimeLimitError,
    UnavailableError,
)

log = logging.getLogger(__name__)

#: CLI exit codes: a plan that is not ok, and input the command cannot use.
EXIT_NOT_OK = 1
EXIT_BAD_INPUT = 2


class LimitExceededError(FieldError):
    """A request goes past a configured limit of the service (robots, time limit, body size)."""


class MalformedBodyError(InvalidInputError):
    """The body is not JSON at all (or not UTF-8, or nested too deeply)."""


class PoolUnavailableError(Exception):
    """The planning pool could not run the call: its worker died, or it waited too long for one.
    Not the request's fault; retrying is safe."""

    def __init__(self, reason: str, retry_after_s: int = 1) -> None:
        self.reason = reason
        self.retry_after_s = retry_after_s
        super().__init__(reason)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.reason, self.retry_after_s))


class QueueFullError(LimitExceededError):
    """The service's job queue is full (queued jobs or queued requests past their configured
    limit): the job is refused, not stored, and retrying later is safe."""

    def __init__(self, field: str, reason: str, retry_after_s: int = 10) -> None:
        super().__init__(field, reason)
        self.retry_after_s = retry_after_s


class StorageError(Exception):
    """The job store could not be read or written (locked past its timeout, damaged, I/O
    error): not the request's fault; retrying later may succeed. ``path`` names the file."""

    field = "jobs"

    def __init__(self, path: str, reason: str, retry_after_s: int = 5) -> None:
        self.path = path
        self.reason = reason  # what a client is told: the server's paths are not its business
        self.retry_after_s = retry_after_s
        super().__init__(f"{path}: {reason}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.path, self.reason, self.retry_after_s))


class StorageFullError(StorageError):
    """The disk under the job store is full: nothing new is stored until space returns."""


class UnauthorizedError(FieldError):
    """No valid bearer token where the service requires one (``FORMATION_API_TOKENS``)."""


class UnsupportedMediaTypeError(FieldError):
    """A body of a media type the route does not read (it must be JSON)."""


class InternalError(Exception):
    """An unexpected exception (a bug), logged with ``error_id`` where it happened."""

    def __init__(self, error_id: str, summary: str) -> None:
        self.error_id = error_id
        self.summary = summary
        super().__init__(f"internal error {error_id}: {summary}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.error_id, self.summary))


def internal_error(exc: BaseException, where: str = "answering a request") -> InternalError:
    """``exc`` logged with a new error id, as the :class:`InternalError` that reports it."""
    if isinstance(exc, InternalError):
        return exc
    error_id = uuid.uuid4().hex[:12]
    log.error("internal error %s while %s", error_id, where, exc_info=exc)
    return InternalError(error_id, type(exc).__name__)


@dataclass(frozen=True)
class Answer:
    """How one kind of exception is answered.

    ``http_status``/``slug``/``title``: the problem+json answer. ``status``: the status of the plan
    (or batch line) that reports it. ``as_plan``: ``POST /transform`` answers it as a 200 plan with
    that status (a well-formed request with no safe plan) instead of a problem. ``exit_code``: the
    CLI's. ``retry_after_s``: the Retry-After header, where retrying may succeed. ``headers``:
    headers every such answer carries (the challenge of a 401).
    """

    http_status: int
    slug: str
    title: str
    status: str
    as_plan: bool = False
    exit_code: int = EXIT_BAD_INPUT
    retry_after_s: int | None = None
    headers: tuple[tuple[str, str], ...] = ()


#: THE table. Looked up along the exception's MRO, so a subclass may have its own row.
TABLE: dict[type[BaseException], Answer] = {
    InvalidInputError: Answer(422, "invalid-input", "Invalid request", "invalid"),
    MalformedBodyError: Answer(400, "malformed-body", "Malformed body", "invalid"),
    LimitExceededError: Answer(413, "limit-exceeded", "Limit exceeded", "invalid"),
    PlannerError: Answer(422, "planner-error", "The planner rejected the request", "invalid"),
    InfeasibleError: Answer(
        422, "infeasible", "No safe plan exists", "infeasible", as_plan=True, exit_code=EXIT_NOT_OK
    ),
    SolverError: Answer(
        503, "solver-error", "A numerical solver failed", "solver_error", as_plan=True,
        exit_code=EXIT_NOT_OK, retry_after_s=1,
    ),
    TimeLimitError: Answer(
        503, "time-limit", "Time limit reached", "time_limit", as_plan=True,
        exit_code=EXIT_NOT_OK, retry_after_s=1,
    ),
    PoolUnavailableError: Answer(
        503, "unavailable", "Planning is unavailable; retry", "error", exit_code=EXIT_NOT_OK,
        retry_after_s=1,
    ),
    ProcessExpired: Answer(
        503, "unavailable", "A planning process died; retry", "error", exit_code=EXIT_NOT_OK,
        retry_after_s=1,
    ),
    QueueFullError: Answer(
        429, "queue-full", "Too many queued jobs; retry later", "error", exit_code=EXIT_NOT_OK,
        retry_after_s=10,
    ),
    StorageError: Answer(
        503, "storage-unavailable", "The job store is unavailable; retry", "error",
        exit_code=EXIT_NOT_OK, retry_after_s=5,
    ),
    StorageFullError: Answer(
        507, "insufficient-storage", "The job store's disk is full; retry later", "error",
        exit_code=EXIT_NOT_OK, retry_after_s=30,
    ),
    UnauthorizedError: Answer(
        401, "unauthorized", "A valid bearer token is required", "invalid",
        headers=(("WWW-Authenticate", 'Bearer realm="formation-planner"'),),
    ),
    UnsupportedMediaTypeError: Answer(
        415, "unsupported-media-type", "Unsupported media type", "invalid"
    ),
    UnavailableError: Answer(
        501, "unavailable-extra", "Not installed on this server", "error"
    ),
    InternalError: Answer(
        500, "internal-error", "Internal server error", "error", exit_code=EXIT_NOT_OK
    ),
}  # fmt: skip
UNEXPECTED = TABLE[InternalError]


def answer_for(exc: BaseException) -> Answer:
    """The table's row for ``exc``'s nearest class; :data:`UNEXPECTED` if it has none."""
    for cls in type(exc).__mro__:
        if cls in TABLE:
            return TABLE[cls]
    return UNEXPECTED


def field_of(exc: BaseException) -> str:
    """The request field an exception blames (``body`` when it names none)."""
    return getattr(exc, "field", None) or "body"


def reason_of(exc: BaseException) -> str:
    """What an exception says, in words for the user (no field prefix)."""
    if isinstance(exc, InternalError):
        return f"an internal error occurred (error id {exc.error_id}); it was logged"
    reason = getattr(exc, "reason", None)
    return str(reason or exc or type(exc).__name__)


__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_NOT_OK",
    "TABLE",
    "UNEXPECTED",
    "Answer",
    "InternalError",
    "LimitExceededError",
    "MalformedBodyError",
    "PoolUnavailableError",
    "QueueFullError",
    "StorageError",
    "StorageFullError",
    "UnauthorizedError",
    "UnsupportedMediaTypeError",
    "answer_for",
    "field_of",
    "internal_error",
    "reason_of",
]
