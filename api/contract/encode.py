"""The one JSON encoding of everything the edge answers (plans, reports, result lines).

Pydantic writes the models; NaN and infinity become ``null`` (the contract never carries them),
so the service, the CLI, batch files and stored jobs hold byte-for-byte the same text.
"""

from __future__ import annotations

from pydantic import BaseModel


def encode(model: BaseModel, *, indent: int | None = None, exclude: set[str] | None = None) -> str:
    """``model`` as JSON text (``indent`` for people, none for machines), without the fields in
    ``exclude`` (``formation goals`` prints a plan without its trajectory)."""
    return model.model_dump_json(indent=indent, exclude=exclude)
