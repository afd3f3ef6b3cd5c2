"""Request bodies decoded off the event loop, strictly and a few at a time.

Every JSON route of the service uses :class:`StrictJSONRoute`: its body is decoded by the one
strict decoder of the contract (:func:`api.contract.convert.decode_json`: UTF-8 without a BOM, no
duplicate keys, no number past what the contract holds) and validated against the route's body
model before FastAPI sees it, so the route gets the model as it is. A body past
:data:`SMALL_BODY_BYTES` is decoded and validated in a worker thread, at most
:data:`DECODE_SLOTS` at once per process: a 5 MB body decodes to about ten times its size, and
the event loop keeps answering ``/healthz`` meanwhile. ``POST /jobs`` decodes through the same
slots (:func:`decoding_slot`).
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable, Coroutine
from contextlib import asynccontextmanager
from typing import Any

from fastapi import Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute
from pydantic import BaseModel, ValidationError
from starlette.concurrency import run_in_threadpool

from api.contract.convert import decode_json

#: Bodies up to this size are decoded on the event loop (microseconds; a thread hop costs more).
SMALL_BODY_BYTES = 64 * 1024
#: Large bodies decoded at once per server process.
DECODE_SLOTS = 2

_slots: dict[int, asyncio.Semaphore] = {}


@asynccontextmanager
async def decoding_slot() -> AsyncIterator[None]:
    """One of the :data:`DECODE_SLOTS` of this event loop, held while a large body decodes."""
    loop = id(asyncio.get_running_loop())
    semaphore = _slots.setdefault(loop, asyncio.Semaphore(DECODE_SLOTS))
    async with semaphore:
        yield


def decode_body(body: bytes, model: type[BaseModel] | None) -> Any:
    """``body`` decoded (MalformedBodyError if it is not strict JSON) and, with ``model``,
    validated (RequestValidationError, as FastAPI raises it, if it is not one)."""
    data = decode_json(body)
    if model is None:
        return data
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        errors = [{**e, "loc": ("body", *e["loc"])} for e in exc.errors()]
        raise RequestValidationError(errors, body=data) from None


def _body_model(route: APIRoute) -> type[BaseModel] | None:
    field = route.body_field
    if field is None:
        return None
    annotation = getattr(field, "field_info", None)
    kind = getattr(annotation, "annotation", None)
    return kind if isinstance(kind, type) and issubclass(kind, BaseModel) else None


class StrictJSONRoute(APIRoute):
    """An :class:`APIRoute` whose JSON body is decoded and validated as the module says."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        if self.body_field is None:
            return handler
        model = _body_model(self)

        async def decoded(request: Request) -> Response:
            body = await request.body()
            media = request.headers.get("content-type", "").split(";")[0].strip().lower()
            if body and media == "application/json":
                if len(body) <= SMALL_BODY_BYTES:
                    value = decode_body(body, model)
                else:
                    async with decoding_slot():
                        value = await run_in_threadpool(decode_body, body, model)
                # What Starlette's Request.json() returns from now on: FastAPI takes the model
                # as it is (validating an instance of the model is a no-op).
                request._json = value
            return await handler(request)

        return decoded


__all__ = ["DECODE_SLOTS", "SMALL_BODY_BYTES", "StrictJSONRoute", "decode_body", "decoding_slot"]
