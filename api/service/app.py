"""The HTTP service: ``create_app()`` builds the FastAPI app (``formation serve`` runs it with
uvicorn's ``factory=True``). Planning is CPU-bound, so it runs in a process pool created in the
app's lifespan; the event loop only waits, which keeps ``/healthz`` prompt while plans run.

Routers live in ``api/routes_*.py``, one per resource; errors are mapped in ``api/errors.py``.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
from collections.abc import AsyncIterator, Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import asynccontextmanager
from typing import Annotated, Any

from fastapi import Depends, FastAPI, Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.contract.schemas import CONTRACT_VERSION
from api.pipeline.errors import (
    PROBLEM_JSON,
    LimitExceededError,
    install_error_handlers,
    problem_response,
    run_captured,
    unwrap,
)
from api.service.settings import Settings, get_settings
from planner.errors import TimeLimitError

log = logging.getLogger(__name__)


def _warm_worker() -> None:
    """Import the pipeline once per planning process so the first request does not pay for it."""
    import api.pipeline.run  # noqa: F401
    import sim.integrator  # noqa: F401
    from planner.trajectory import load_planners

    load_planners()


def _noop() -> None:
    return None


class PlanningPool:
    """A process pool for CPU-bound work with a wall-clock limit per call.

    Workers are started with ``spawn`` (forking a process that runs an event loop and threads is
    unsafe). A call past its limit is answered at once; its worker finishes in the background (the
    planner honours its own time limit). If every worker is stuck on abandoned calls, or a worker
    died, the pool is replaced.
    """

    def __init__(self, size: int) -> None:
        self.size = size
        self._abandoned: set[Future[Any]] = set()
        self._executor = self._new_executor()

    def _new_executor(self) -> ProcessPoolExecutor:
        context = multiprocessing.get_context("spawn")
        return ProcessPoolExecutor(
            max_workers=self.size, mp_context=context, initializer=_warm_worker
        )

    def warm_up(self) -> None:
        """Start every worker now (without waiting for them)."""
        for _ in range(self.size):
            self._executor.submit(_noop)

    async def run(self, fn: Callable[[Any], Any], payload: Any, timeout_s: float) -> Any:
        """``fn(payload)`` in a worker; raises what ``fn`` raised, TimeLimitError after
        ``timeout_s`` seconds, BrokenProcessPool if the worker died (the pool is then replaced).

        A call caught in a pool that was replaced under it (every worker stuck on abandoned
        calls, or another call's worker died) is not at fault: it is run again, once, on the new
        pool within what is left of ``timeout_s``, rather than failing with the old pool."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        for attempt in range(2):
            executor, future = self._submit(fn, payload)
            try:
                outcome = await asyncio.wait_for(
                    asyncio.wrap_future(future), max(0.0, deadline - loop.time())
                )
            except TimeoutError:
                self._abandon(future)
                raise TimeLimitError(f"no answer within {timeout_s:g} s") from None
            except BrokenProcessPool:
                if executor is self._executor:
                    self._replace("a planning process died")
                    raise
                if attempt:
                    raise
                continue
            except asyncio.CancelledError:
                # The old pool's shutdown cancelled our queued call, not our caller.
                task = asyncio.current_task()
                ours = task is not None and task.cancelling() > 0
                if ours or not future.cancelled() or executor is self._executor or attempt:
                    raise
                continue
            return unwrap(outcome)
        raise AssertionError("unreachable")  # pragma: no cover

    def _submit(
        self, fn: Callable[[Any], Any], payload: Any
    ) -> tuple[ProcessPoolExecutor, Future[Any]]:
        try:
            return self._executor, self._executor.submit(run_captured, fn, payload)
        except (BrokenProcessPool, RuntimeError):
            self._replace("the pool was broken")
            return self._executor, self._executor.submit(run_captured, fn, payload)

    def _abandon(self, future: Future[Any]) -> None:
        # wait_for cancelled the asyncio wrapper; a queued call is dropped, a running one is not.
        if future.done():
            return
        self._abandoned.add(future)
        future.add_done_callback(self._abandoned.discard)
        running = sum(1 for f in self._abandoned if f.running())
        log.warning("a call ran past its limit (%d of %d workers abandoned)", running, self.size)
        if running >= self.size:
            self._replace("every worker was stuck past its time limit")

    def _replace(self, why: str) -> None:
        log.warning("replacing the planning pool: %s", why)
        old = self._executor
        self._executor = self._new_executor()
        self._abandoned.clear()
        _terminate(old)

    def shutdown(self) -> None:
        _terminate(self._executor, wait=True)


def _terminate(executor: ProcessPoolExecutor, wait: bool = False) -> None:
    """Drop queued calls and stop the workers, even one still planning. ``wait`` joins them
    (at shutdown; never while serving, where it would block the event loop)."""
    processes = list((getattr(executor, "_processes", None) or {}).values())
    for process in processes:
        if process.is_alive():
            process.terminate()
    executor.shutdown(wait=wait, cancel_futures=True)


def get_pool(request: Request) -> PlanningPool:
    return request.app.state.pool  # type: ignore[no-any-return]


PoolDep = Annotated[PlanningPool, Depends(get_pool)]


class BodyLimitMiddleware:
    """Answer 413 for a body past ``max_body_bytes``: the declared Content-Length first, then the
    bytes actually received (a chunked body has no Content-Length)."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.limit = settings.max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            await self._too_large(scope, receive, send, int(declared))
            return
        chunks: list[bytes] = []
        size = 0
        more = True
        while more:
            message = await receive()
            if message["type"] != "http.request":
                break
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.limit:
                await self._too_large(scope, receive, send, size, at_least=True)
                return
            chunks.append(chunk)
            more = message.get("more_body", False)
        body = b"".join(chunks)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _too_large(
        self, scope: Scope, receive: Receive, send: Send, size: int, at_least: bool = False
    ) -> None:
        got = f"at least {size}" if at_least else str(size)
        reason = f"at most {self.limit} bytes (FORMATION_MAX_BODY_BYTES), got {got}"
        response = problem_response(
            413, "limit-exceeded", "Limit exceeded", f"body: {reason}",
            [{"field": "body", "reason": reason}],
        )  # fmt: skip
        await response(scope, receive, send)


def _problem_only_openapi(app: FastAPI) -> Callable[[], dict[str, Any]]:
    """``app.openapi`` with every error answer documented as the problem+json it really is:
    FastAPI lists application/json next to each ``responses=`` entry with a model, and documents
    validation errors as its own HTTPValidationError, which the handlers in api.pipeline.errors replace."""
    build = app.openapi
    problem_ref = {"$ref": "#/components/schemas/ProblemDetails"}

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            document = build()
            for path in document.get("paths", {}).values():
                for operation in path.values():
                    for code, answer in operation.get("responses", {}).items():
                        content = answer.get("content", {})
                        if code.startswith("4") and PROBLEM_JSON in content:
                            content.pop("application/json", None)
                        schema = content.get("application/json", {}).get("schema", {})
                        if code == "422" and schema.get("$ref", "").endswith("HTTPValidationError"):
                            answer["description"] = "Invalid request: `errors` names each field"
                            answer["content"] = {PROBLEM_JSON: {"schema": problem_ref}}
            schemas = document.get("components", {}).get("schemas", {})
            for name in ("HTTPValidationError", "ValidationError"):
                schemas.pop(name, None)
            app.openapi_schema = document
        return app.openapi_schema

    return openapi


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service. ``settings`` (default :func:`get_settings`) also overrides the dependency."""
    from api.service.routes import formations as routes_formations
    from api.service.routes import jobs as routes_jobs
    from api.service.routes import meta as routes_meta
    from api.service.routes import transform as routes_transform
    from api.service.routes import validate as routes_validate

    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        pool = PlanningPool(settings.pool_size)
        pool.warm_up()
        app.state.pool = pool
        log.info("planning pool of %d processes started", settings.pool_size)
        if routes_jobs.jobs_dir_exists():
            # Jobs survive a restart: pick up unfinished ones now rather than on the next request.
            routes_jobs.resume_jobs()
        try:
            yield
        finally:
            routes_jobs.shutdown_jobs()
            pool.shutdown()

    app = FastAPI(
        title="Formation planner",
        version=CONTRACT_VERSION,
        summary="Collision-free, certified transformations of robot swarm formations.",
        description=(
            "One JSON contract (shared/CONTRACT.md) for every way in. Invalid requests answer "
            "4xx `application/problem+json` naming the field; a well-formed request with no safe "
            "plan answers 200 with a non-ok `status` and a `reason`."
        ),
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.dependency_overrides[get_settings] = lambda: settings
    app.add_middleware(BodyLimitMiddleware, settings=settings)
    install_error_handlers(app)

    app.include_router(routes_transform.router)
    app.include_router(routes_formations.router)
    app.include_router(routes_validate.router)
    app.include_router(routes_meta.router)
    # --- Batch jobs: the /jobs router (api/routes_jobs.py, owned by the batch engineer). ---
    app.include_router(routes_jobs.router)
    app.openapi = _problem_only_openapi(app)  # type: ignore[method-assign]
    return app


__all__ = ["LimitExceededError", "PlanningPool", "PoolDep", "create_app", "get_pool"]
