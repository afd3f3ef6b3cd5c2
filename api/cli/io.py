"""Reading and writing for the commands: JSON in (a file or ``-`` for stdin), parsed once into
the contract's models, and the one encoding out (a file by the rule of :mod:`api.outfile`, or
``-`` for stdout)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from api.contract.convert import decode_json, json_safe
from api.contract.encode import encode
from api.outfile import is_stdio, write_text, writes_to_stdout
from planner.errors import InvalidInputError

__all__ = ["dump", "load_json", "message_stream", "show", "write_text", "writes_to_stdout"]


def load_json(path: str, what: str = "request") -> Any:
    """Read a JSON file (``-`` for stdin); raise InvalidInputError naming ``what`` if it cannot
    be read, is not UTF-8 JSON, or nests too deeply."""
    name = "stdin" if is_stdio(path) else path
    try:
        data = sys.stdin.buffer.read() if is_stdio(path) else Path(path).read_bytes()
    except OSError as exc:
        raise InvalidInputError(what, f"cannot read {name}: {exc.strerror}") from None
    return decode_json(data, what, f"{name} is ")


def dump(obj: Any) -> str:
    """Plain data (not a contract model) as indented JSON; NaN and infinity become null, as in
    the one encoding, so no output is ever unreadable as JSON."""
    return json.dumps(json_safe(obj), indent=2, allow_nan=False)


def show(model: BaseModel, exclude: set[str] | None = None) -> str:
    """A contract model as indented JSON, by the one encoding (never NaN or Infinity)."""
    return encode(model, indent=2, exclude=exclude)


def message_stream(out: str | None) -> Any:
    """Where a command's own messages go when its output goes to ``out``: stderr when that is
    stdout (``-``, ``/dev/stdout``), else stdout."""
    return sys.stderr if out is not None and writes_to_stdout(out) else sys.stdout
