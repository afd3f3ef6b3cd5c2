"""A ``POST /jobs`` body as a stream of validated items, so the job manager stores each request as
it is parsed (in batches) instead of holding the whole job in memory.

The body is counted first (and refused past the per-job limit before anything is parsed); then
:func:`job_items` yields one :class:`~api.jobs.lines.BatchItem` per request, raising
InvalidInputError (naming the line and field) or MalformedBodyError at the first bad one. The
rules are those of :func:`api.jobs.lines.parse_requests`: any invalid request refuses the job.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from api.contract.convert import NOT_UTF8, decode_json
from api.jobs.lines import NDJSON, BatchItem, Check, parse_requests
from api.pipeline.errors import LimitExceededError, MalformedBodyError
from planner.errors import InvalidInputError


def _values(body: bytes, content_type: str) -> tuple[int, Iterator[tuple[int, Any]], str]:
    """(count, lazily decoded ``(line_no, value)`` pairs, label format) of a body."""
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError:
        raise MalformedBodyError("body", NOT_UTF8) from None
    if content_type.split(";")[0].strip().lower() in (NDJSON, "application/jsonl"):
        lines = text.splitlines()
        count = sum(1 for line in lines if line.strip())
        if not count:
            raise InvalidInputError("body", "no requests (every line is blank)")
        pairs = (
            (n, decode_json(line, "body", f"line {n} is "))
            for n, line in enumerate(lines, start=1)
            if line.strip()
        )
        return count, pairs, "line {n}"
    data = decode_json(text)
    if not isinstance(data, dict) or set(data) != {"requests"}:
        raise InvalidInputError("body", 'must be an object {"requests": [...]} and nothing else')
    requests = data.pop("requests")
    if not isinstance(requests, list) or not requests:
        raise InvalidInputError("requests", "must be a non-empty list of requests")

    def consume() -> Iterator[tuple[int, Any]]:
        # Each decoded request is dropped from the list once it is handed out.
        for n in range(1, len(requests) + 1):
            value, requests[n - 1] = requests[n - 1], None
            yield n, value

    return len(requests), consume(), "requests[{m}]"


def job_items(
    body: bytes, content_type: str, limit: int, check: Check | None = None
) -> tuple[int, Iterator[BatchItem]]:
    """The number of requests in a job body and an iterator of its validated items.

    Raises at once MalformedBodyError (not JSON), InvalidInputError (no requests, wrong shape) or
    LimitExceededError (past ``limit`` requests); the iterator raises InvalidInputError for the
    first invalid request or repeated id, naming it, and ``check(request, prefix)`` may raise.
    """
    count, values, label_format = _values(body, content_type)
    if count > limit:
        raise LimitExceededError("requests", f"{count} requests; the limit is {limit} per job")

    def label(n: int) -> str:
        return label_format.format(n=n, m=n - 1)

    def items() -> Iterator[BatchItem]:
        first: dict[str, int] = {}
        for n, value in values:
            (item,) = parse_requests([(n, value)], label, check)
            if item.id in first:
                raise InvalidInputError(
                    f"{label(n)}.id",
                    f"duplicate id {item.id!r} (already used by {label(first[item.id])})",
                )
            first[item.id] = n
            yield item

    return count, items()


__all__ = ["job_items"]
