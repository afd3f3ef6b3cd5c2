"""The exceptions of error answers (RFC 9457 problem+json) of the service."""

from __future__ import annotations

from typing import Any

import httpx


class ServiceError(Exception):
    """An error answer of the service: ``status_code``, ``title``, ``detail``, ``errors`` (a list
    of ``{"field": ..., "reason": ...}``) and the decoded ``body`` (None when it was not JSON)."""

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


class Unauthorized(ServiceError):
    """401 or 403: the service requires a bearer token (``token=``) and got none or a wrong one."""


def _error_class(status_code: int) -> type[ServiceError]:
    if status_code == 413:
        return LimitExceeded
    if status_code in (400, 422):
        return InvalidRequest
    if status_code in (401, 403):
        return Unauthorized
    return ServiceError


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
    return _error_class(code)(code, title, detail, errors, body)
