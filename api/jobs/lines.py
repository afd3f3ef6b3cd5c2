"""Batch input, parsed once: JSON lines (``formation batch``) or a ``POST /jobs`` body, each
request an item carrying its parsed :class:`~api.contract.schemas.TransformRequest`.

A line that is not a valid request is not an error of the whole batch: its item carries the
``invalid`` outcome instead of a request (written as that line's result), in ``formation batch``
and in ``POST /jobs`` (:mod:`api.jobs.intake`) alike. :func:`parse_requests` is the strict form
(any invalid request raises, naming the line and field) for callers that want all or nothing.
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from api.contract import schemas as s
from api.contract.convert import (
    MAX_JSON_DEPTH,
    TOO_DEEP,
    decode_json,
    json_depth,
    parse_request,
)
from api.outfile import is_stdio
from api.pipeline.errors import MalformedBodyError
from api.pipeline.outcome import outcome_for
from planner.errors import InvalidInputError

NDJSON = "application/x-ndjson"

_ID = re.compile(f"{s.ID_CHARACTER_SET}+")


@dataclass(frozen=True)
class BatchItem:
    """One input line: its 1-based number, id, the hash of its request (to notice a changed line
    on resume), and the parsed request, or the outcome of a line that is not a valid request."""

    line_no: int
    id: str
    input_hash: str
    request: s.TransformRequest | None
    invalid: s.PlanResponse | None = None


def _hash(obj: Any) -> str:
    text = obj if isinstance(obj, str) else json.dumps(obj, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _invalid(line_no: int, item_id: str, digest: str, exc: InvalidInputError) -> BatchItem:
    return BatchItem(line_no, item_id, digest, None, outcome_for(exc))


def id_problem(value: Any) -> str | None:
    """Why ``value`` cannot be a line's id (None if it can): a string of 1 to
    :data:`~api.contract.schemas.ID_MAX_LENGTH` characters from the safe set."""
    if not isinstance(value, str):
        return "must be a string"
    if not 1 <= len(value) <= s.ID_MAX_LENGTH:
        return f"must be 1 to {s.ID_MAX_LENGTH} characters long, not {len(value)}"
    if _ID.fullmatch(value) is None:
        return f"may contain only {s.ID_CHARACTERS}"
    return None


def parse_item(data: Any, line_no: int) -> BatchItem:
    """The item of one decoded line (any JSON value). Never raises. A line whose id is not
    valid is answered under its line number (a bad id is never echoed back)."""
    default_id = str(line_no)
    if not isinstance(data, dict):
        error = InvalidInputError("line", "a batch line must be a JSON object")
        return _invalid(line_no, default_id, _hash(data), error)
    raw_id = data.get("id")
    problem = None if raw_id is None else id_problem(raw_id)
    if problem is not None:
        return _invalid(line_no, default_id, _hash(data), InvalidInputError("id", problem))
    item_id = default_id if raw_id is None else raw_id
    fields = {k: v for k, v in data.items() if k != "id"}
    digest = _hash(fields)
    try:
        request = parse_request(fields)
    except InvalidInputError as exc:
        return _invalid(line_no, item_id, digest, exc)
    return BatchItem(line_no, item_id, digest, request)


def parse_line(text: str, line_no: int) -> BatchItem:
    """The item of one line of JSON text (see :func:`parse_item`); a line that is not JSON, or
    nests too deeply, is an invalid item naming ``line``."""
    try:
        data = decode_json(text, "line")
    except MalformedBodyError as exc:
        error = InvalidInputError("line", exc.reason)
        return _invalid(line_no, str(line_no), _hash(text.strip()), error)
    return parse_item(data, line_no)


def check_unique_ids(
    items: Sequence[BatchItem],
    label: Callable[[int], str] = lambda n: f"line {n}",
    suffix: str = "",
) -> None:
    """Raise InvalidInputError naming ``label(line) + suffix`` of the item whose id an earlier
    item already used."""
    first: dict[str, int] = {}
    for item in items:
        if item.id in first:
            raise InvalidInputError(
                f"{label(item.line_no)}{suffix}",
                f"duplicate id {item.id!r} (already used by {label(first[item.id])})",
            )
        first[item.id] = item.line_no


def parse_lines(lines: Iterable[str]) -> list[BatchItem]:
    """Items of JSON lines (1-based line numbers; blank lines skipped, still counted).
    Raises InvalidInputError for a duplicate id."""
    items = [parse_line(text, n) for n, text in enumerate(lines, start=1) if text.strip()]
    check_unique_ids(items)
    return items


def read_batch(path: str | Path) -> list[BatchItem]:
    """The items of a JSONL file (``-``: stdin); raises InvalidInputError if it cannot be
    read."""
    name = "stdin" if is_stdio(path) else str(path)
    try:
        if is_stdio(path):
            return parse_lines(sys.stdin.buffer.read().decode("utf-8").splitlines())
        with open(path, encoding="utf-8") as fh:
            return parse_lines(fh)
    except OSError as exc:
        raise InvalidInputError("input", f"cannot read {name}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise InvalidInputError("input", f"{name} is not UTF-8 text ({exc.reason})") from None


#: ``check(request, prefix)``: raises for a request past a limit, else the request to plan.
Check = Callable[[s.TransformRequest, str], s.TransformRequest]


def parse_requests(
    values: Sequence[tuple[int, Any]], label: Callable[[int], str], check: Check | None = None
) -> list[BatchItem]:
    """Strict parsing for the service: ``(line_no, decoded value)`` pairs, each of which must be
    a valid request (ids default to ``line_no``). Raises InvalidInputError naming
    ``label(line_no)`` and the field otherwise; ``check(request, prefix)`` may raise too (limits).
    """
    for n, data in values:
        # Whatever decoded the body, no request that nests this deep reaches the validators.
        if json_depth(data) > MAX_JSON_DEPTH:
            raise MalformedBodyError("body", f"{label(n)} is {TOO_DEEP}")
    items = [parse_item(data, n) for n, data in values]
    for k, item in enumerate(items):
        prefix = label(item.line_no)
        if item.invalid is not None:
            field = item.invalid.field or "line"
            reason = (item.invalid.reason or "").removeprefix(f"{field}: ")
            raise InvalidInputError(prefix if field == "line" else f"{prefix}.{field}", reason)
        if check is not None and item.request is not None:
            items[k] = replace(item, request=check(item.request, prefix + "."))
    check_unique_ids(items, label, ".id")
    return items


__all__ = [
    "NDJSON",
    "BatchItem",
    "check_unique_ids",
    "id_problem",
    "parse_item",
    "parse_line",
    "parse_lines",
    "parse_requests",
    "read_batch",
]
