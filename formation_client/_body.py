"""Request bodies as plain JSON values, without depending on the service's models.

A request may be a dict (the JSON of the contract, sent as is), a dataclass (fields that are None
are left out), or any object with a pydantic-style ``model_dump`` method, such as the service's own
models (duck-typed, dumped with ``exclude_none``); numpy arrays and scalars inside become lists and
numbers.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from formation_client._plan import TransformPlan


def jsonable(value: Any) -> Any:
    """``value`` as JSON-ready dicts, lists, strings, numbers, booleans and None."""
    dump = getattr(value, "model_dump", None)
    if callable(dump) and not isinstance(value, type):
        return dump(mode="json", exclude_none=True)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = ((f.name, getattr(value, f.name)) for f in dataclasses.fields(value))
        return {name: jsonable(v) for name, v in fields if v is not None}
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    return value


def _object(value: Any, what: str) -> dict[str, Any]:
    body = jsonable(value)
    if not isinstance(body, dict):
        kind = type(value).__name__
        raise TypeError(f"{what} must be a dict, a dataclass or a model, not {kind}")
    return body


def request_body(request: Any, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The request as a dict; keyword arguments replace top-level fields (``planner=...``)."""
    body = _object(request, "the request")
    body.update({k: jsonable(v) for k, v in overrides.items()})
    return body


def formations_body(polygon: Any, params: Mapping[str, Any]) -> dict[str, Any]:
    """PolygonParams from a dict/model and keyword arguments (``n=``, ``radius=``...)."""
    body = _object(polygon if polygon is not None else {}, "the polygon")
    body.update({k: jsonable(v) for k, v in params.items()})
    return body


def plan_body(plan: Any) -> dict[str, Any]:
    """A plan to send back: a TransformPlan as the service wrote it, or a dict of the plan."""
    if isinstance(plan, TransformPlan):
        plan = plan.to_json()
    return _object(plan, "the plan")


def validate_body(request: Any, plan: Any) -> dict[str, Any]:
    """``{"request": ..., "plan": ...}``; ``plan`` is a TransformPlan or a dict of the plan."""
    return {"request": _object(request, "the request"), "plan": plan_body(plan)}


def export_body(plan: Any, format: str, request: Any, options: Mapping[str, Any]) -> dict[str, Any]:
    """``{"plan": ..., "format": ..., ...}``: options left as None are left out (the
    service's defaults), ``request`` only when given (``max_pieces`` needs it)."""
    body: dict[str, Any] = {"plan": plan_body(plan), "format": format}
    body.update({k: jsonable(v) for k, v in options.items() if v is not None})
    if request is not None:
        body["request"] = _object(request, "the request")
    return body


def fly_body(plan: Any, request: Any, options: Mapping[str, Any]) -> dict[str, Any]:
    """``{"plan": ..., "request": ..., ...}`` for ``POST /fly``: options left as None are the
    service's defaults, ``request`` only when given (without it ``radius`` is needed)."""
    body: dict[str, Any] = {"plan": plan_body(plan)}
    body.update({k: jsonable(v) for k, v in options.items() if v is not None})
    if request is not None:
        body["request"] = _object(request, "the request")
    return body


def job_body(requests: Iterable[Any]) -> dict[str, Any]:
    """``{"requests": [...]}``: each a request (dict, dataclass or model), optionally with an
    ``id``."""
    if isinstance(requests, Mapping) or isinstance(requests, str | bytes):
        raise TypeError("requests must be an iterable of requests (dicts, dataclasses or models)")
    return {"requests": [_object(r, "a request") for r in requests]}
