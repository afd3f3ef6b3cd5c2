"""The outcome of a request that ended in an exception, as the typed plan response that reports
it (status, reason, field), per the one table in :mod:`api.pipeline.errors`."""

from __future__ import annotations

import logging

from api.contract import schemas as s
from api.contract.convert import failure_response
from api.pipeline.errors import EXIT_NOT_OK, answer_for, field_of, internal_error, reason_of

log = logging.getLogger(__name__)


def outcome_for(exc: BaseException) -> s.PlanResponse:
    """The plan response reporting ``exc``: the table's status, the reason and the field blamed.
    An exception the table does not know is logged with an error id first."""
    answer = answer_for(exc)
    if answer.status == "error" and answer.http_status == 500:
        exc = internal_error(exc)
    field = getattr(exc, "field", None)
    reason = reason_of(exc)
    if answer.status == "invalid" and field:
        reason = f"{field_of(exc)}: {reason}"
    log.info("answering %s: %s", answer.status, reason)
    return failure_response(answer.status, reason, field)


def exit_code(plan: s.PlanResponse) -> int:
    """The CLI's exit code of a plan response: 0 ok, else the table's code of its status."""
    return 0 if plan.status == "ok" else EXIT_NOT_OK
