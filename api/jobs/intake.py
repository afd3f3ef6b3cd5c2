"""A ``POST /jobs`` body as a stream of validated items, so the job manager stores each request as
it is parsed (in batches) instead of holding the whole job in memory.

The body is counted first (and refused past the per-job limit before anything is parsed); then
:func:`job_items` yields one :class:`~api.jobs.lines.BatchItem` per request. A request that is not
valid (or past one of the service's limits) does not refuse the job: its item carries the
``invalid`` outcome, recorded as that line's result, as ``formation batch`` does. Only a body
that is not a job at all (not JSON, not ``{"requests": [...]}``, no requests, too many) or a
repeated id refuses it.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

from api.contract.convert import NOT_UTF8, check_encoding, decode_json
from api.jobs.lines import NDJSON, BatchItem, Check, parse_item, parse_line
from api.pipeline.errors import LimitExceededError, MalformedBodyError
from api.pipeline.outcome import outcome_for
from planner.errors import InvalidInputError


def _values(body: bytes, content_type: str) -> tuple[int, Iterator[BatchItem], str]:
    """(count, lazily parsed items, label format) of a body."""
    check_encoding(body)
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError:
        raise MalformedBodyError("body", NOT_UTF8) from None
    if content_type.split(";")[0].strip().lower() in (NDJSON, "application/jsonl"):
        lines = text.splitlines()
        count = sum(1 for line in lines if line.strip())
        if not count:
            raise InvalidInputError("body", "no requests (every line is blank)")
        parsed = (parse_line(line, n) for n, line in enumerate(lines, start=1) if line.strip())
        return count, parsed, "line {n}"
    data = decode_json(text)
    if not isinstance(data, dict) or set(data) != {"requests"}:
        raise InvalidInputError("body", 'must be an object {"requests": [...]} and nothing else')
    requests = data.pop("requests")
    if not isinstance(requests, list) or not requests:
        raise InvalidInputError("requests", "must be a non-empty list of requests")

    def consume() -> Iterator[BatchItem]:
        # Each decoded request is dropped from the list once it is parsed.
        for n in range(1, len(requests) + 1):
            value, requests[n - 1] = requests[n - 1], None
            yield parse_item(value, n)

    return len(requests), consume(), "requests[{m}]"


def job_items(
    body: bytes, content_type: str, limit: int, check: Check | None = None
) -> tuple[int, Iterator[BatchItem]]:
    """The number of requests in a job body and an iterator of its items, each a valid request
    or the outcome of an invalid one (``check(request, prefix)`` raising for a valid request
    makes its item invalid too).

    Raises at once MalformedBodyError (not JSON), InvalidInputError (no requests, wrong shape) or
    LimitExceededError (past ``limit`` requests); the iterator raises InvalidInputError for a
    repeated id, naming it.
    """
    count, values, label_format = _values(body, content_type)
    if count > limit:
        raise LimitExceededError("requests", f"{count} requests; the limit is {limit} per job")

    def label(n: int) -> str:
        return label_format.format(n=n, m=n - 1)

    def items() -> Iterator[BatchItem]:
        first: dict[str, int] = {}
        for item in values:
            n = item.line_no
            if item.id in first:
                raise InvalidInputError(
                    f"{label(n)}.id",
                    f"duplicate id {item.id!r} (already used by {label(first[item.id])})",
                )
            first[item.id] = n
            if check is not None and item.request is not None:
                try:
                    item = replace(item, request=check(item.request, ""))
                except (InvalidInputError, LimitExceededError) as exc:
                    item = replace(item, request=None, invalid=outcome_for(exc))
            yield item

    return count, items()


__all__ = ["job_items"]
