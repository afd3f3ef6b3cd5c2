"""Reading and writing for the commands: JSON in (a file or ``-`` for stdin), parsed once into
the contract's models, and the one encoding out."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from api.contract.encode import encode
from planner.errors import InvalidInputError


def load_json(path: str, what: str = "request") -> Any:
    """Read a JSON file (``-`` for stdin); raise InvalidInputError naming ``what`` on failure."""
    try:
        text = sys.stdin.read() if path == "-" else Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise InvalidInputError(what, f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise InvalidInputError(what, f"{path} is not UTF-8 text ({exc.reason})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidInputError(
            what, f"{path} is not valid JSON ({exc.msg} at line {exc.lineno})"
        ) from None
    except RecursionError:
        raise InvalidInputError(what, f"{path} is nested too deeply") from None


def dump(obj: Any) -> str:
    """Plain data (not a contract model) as indented JSON, never NaN or Infinity."""
    return json.dumps(obj, indent=2, allow_nan=False)


def show(model: BaseModel, exclude: set[str] | None = None) -> str:
    """A contract model as indented JSON, by the one encoding."""
    return encode(model, indent=2, exclude=exclude)
