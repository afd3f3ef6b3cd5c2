"""Where batch requests run: the one planning pool (:class:`PoolRunner`), or an existing Dask
cluster (:class:`DaskRunner`) when one machine is not enough. Both run
:func:`api.pipeline.run.plan_line` (which never raises) and yield ``(key, PlanResponse)`` as each
request finishes, in any order.

On the pool, the requests in flight and the retry of a request whose worker died are
:class:`InFlight`'s, which the service's job scheduler (:mod:`api.jobs.scheduler`) uses too: one
retry loop for every batch.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import os
import threading
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Generic, Protocol, TypeVar

from pebble import ProcessExpired

from api.contract import schemas as s
from api.pipeline.deadline import REQUEST_GRACE_S
from api.pipeline.errors import PoolUnavailableError
from api.pipeline.outcome import outcome_for
from api.pipeline.pool import PlanningPool
from api.pipeline.run import plan_line
from planner.errors import TimeLimitError

log = logging.getLogger(__name__)

#: Environment variable naming a Dask scheduler (``tcp://host:port``) for ``formation batch``.
SCHEDULER_ENV = "FORMATION_DASK_SCHEDULER"
#: How often a request whose worker died is tried again before it is given up as an error (a
#: request that crashes its worker every time must not stall the batch).
MAX_RETRIES = 2

K = TypeVar("K")
Job = tuple[K, s.TransformRequest]


class Runner(Protocol):
    def run(
        self, jobs: Sequence[Job[K]], stop: threading.Event | None = None
    ) -> Iterator[tuple[K, s.PlanResponse]]:
        """Run ``(key, request)`` pairs; yield ``(key, response)`` as each finishes."""
        ...

    def close(self) -> None: ...


def result_line(item_id: str, result: s.PlanResponse) -> s.PlanResponse:
    """A result line: the plan (or failure) with the input line's id."""
    return result.model_copy(update={"id": item_id})


class Pool(Protocol):
    """What a runner needs of :class:`~api.pipeline.pool.PlanningPool`."""

    size: int

    def submit(
        self, fn: Callable[[s.TransformRequest], s.PlanResponse], payload: s.TransformRequest,
        timeout_s: float,
    ) -> cf.Future[s.PlanResponse]: ...  # fmt: skip


def submit_line(pool: Pool, request: s.TransformRequest) -> cf.Future[s.PlanResponse]:
    """Plan one batch request on ``pool``: its worker is stopped ``REQUEST_GRACE_S`` past its
    time limit."""
    return pool.submit(plan_line, request, request.planner.time_limit_s + REQUEST_GRACE_S)


def result_of(
    future: cf.Future[s.PlanResponse], request: s.TransformRequest, *, last_try: bool = True
) -> s.PlanResponse | None:
    """The result line of a finished :func:`submit_line` future: a worker that ran out of time
    is a ``time_limit`` line, any other failure the line of its exception. A worker that died is
    ``None`` (retry it) unless ``last_try``; then an ``error`` line."""
    try:
        return future.result()
    except ProcessExpired:
        if not last_try:
            return None
        return outcome_for(PoolUnavailableError("a worker process died while planning this line"))
    except TimeoutError:
        limit = request.planner.time_limit_s
        return outcome_for(TimeLimitError(f"no answer within planner.time_limit_s = {limit:g} s"))
    except Exception as exc:  # noqa: BLE001 - one line never stops the batch
        return outcome_for(exc)


T = TypeVar("T")


@dataclass
class _Call(Generic[T]):
    tag: T
    request: s.TransformRequest
    tries: int = 0


class InFlight(Generic[T]):
    """The batch requests in flight on a pool, each with its caller's ``tag``: the one retry
    loop of both batch engines (``formation batch``'s :class:`PoolRunner` and the service's
    :class:`~api.jobs.scheduler.Scheduler`).

    :meth:`finished` turns the futures that are done into ``(tag, result line)``: a request whose
    worker died is submitted again, up to :data:`MAX_RETRIES` times, before it is given up as an
    ``error`` line (:func:`result_of`). Thread-safe: another thread may :meth:`cancel`.
    """

    def __init__(self, pool: Pool, label: Callable[[T], str] = repr) -> None:
        self.pool = pool
        self.label = label
        self._calls: dict[cf.Future[s.PlanResponse], _Call[T]] = {}
        self._lock = threading.Lock()

    def __len__(self) -> int:
        with self._lock:
            return len(self._calls)

    def futures(self) -> set[cf.Future[s.PlanResponse]]:
        """The futures in flight now (to wait on)."""
        with self._lock:
            return set(self._calls)

    def submit(self, tag: T, request: s.TransformRequest) -> None:
        self._submit(_Call(tag, request))

    def _submit(self, call: _Call[T]) -> None:
        future = submit_line(self.pool, call.request)
        with self._lock:
            self._calls[future] = call

    def finished(self, done: Iterable[cf.Future[Any]]) -> list[tuple[T, s.PlanResponse]]:
        """The result lines of those of ``done`` that are this one's and were not cancelled,
        each with its tag; a request whose worker died is resubmitted instead (until its last
        try)."""
        out: list[tuple[T, s.PlanResponse]] = []
        for future in done:
            with self._lock:
                call = self._calls.pop(future, None)
            if call is None or future.cancelled():
                continue  # not one of ours (a wake-up), or cancelled
            result = result_of(future, call.request, last_try=call.tries >= MAX_RETRIES)
            if result is None:
                call.tries += 1
                log.warning(
                    "a worker died; retrying %s (try %d)", self.label(call.tag), call.tries + 1
                )
                self._submit(call)
                continue
            out.append((call.tag, result))
        return out

    def cancel(self, which: Callable[[T], bool] | None = None) -> int:
        """Cancel the calls whose tag ``which`` picks (every call without it; a running one
        stops its worker) and forget them. Returns how many were cancelled."""
        with self._lock:
            picked = [f for f, call in self._calls.items() if which is None or which(call.tag)]
            for future in picked:
                del self._calls[future]
        return sum(future.cancel() for future in picked)


class PoolRunner:
    """Runs requests on a :class:`PlanningPool`: the service's own, or one of its own for the
    CLI (``owns`` the pool then, and closes it)."""

    def __init__(self, pool: PlanningPool, *, owns: bool = False) -> None:
        self.pool = pool
        self.owns = owns
        self.window = 2 * pool.size

    @classmethod
    def local(cls, workers: int | None = None) -> PoolRunner:
        return cls(PlanningPool(max(1, workers or os.cpu_count() or 1)), owns=True)

    def run(
        self, jobs: Sequence[Job[K]], stop: threading.Event | None = None
    ) -> Iterator[tuple[K, s.PlanResponse]]:
        waiting = iter(range(len(jobs)))
        calls: InFlight[int] = InFlight(self.pool, label=lambda n: repr(jobs[n][0]))

        def top_up() -> None:
            # A window of a few calls per worker, not the whole batch: other callers of the
            # pool (the service's requests, other jobs) get a worker between this job's calls.
            while len(calls) < self.window:
                n = next(waiting, None)
                if n is None:
                    return
                calls.submit(n, jobs[n][1])

        top_up()
        try:
            while len(calls):
                done, _ = cf.wait(calls.futures(), timeout=0.5, return_when=cf.FIRST_COMPLETED)
                if stop is not None and stop.is_set():
                    return
                for n, result in calls.finished(done):
                    yield jobs[n][0], result
                top_up()
        finally:
            calls.cancel()

    def close(self) -> None:
        if self.owns:
            self.pool.shutdown()


class DaskRunner:
    """Runs requests on an existing Dask distributed cluster (``Client(address)``)."""

    def __init__(self, address: str, timeout_s: float = 30.0) -> None:
        self.address = address
        self.timeout_s = timeout_s

    def run(
        self, jobs: Sequence[Job[K]], stop: threading.Event | None = None
    ) -> Iterator[tuple[K, s.PlanResponse]]:
        from dask.distributed import Client, as_completed

        if not jobs:
            return
        run_id = uuid.uuid4().hex[:12]
        with Client(self.address, timeout=self.timeout_s) as client:
            keys: dict[str, K] = {}
            futures = []
            for n, (key, request) in enumerate(jobs):
                # pure=False and a fresh key per run: a result is computed for this run, never
                # served from another client's cache.
                fut = client.submit(plan_line, request, key=f"formation-{run_id}-{n}", pure=False)
                keys[fut.key] = key
                futures.append(fut)
            for fut in as_completed(futures):
                try:
                    result = fut.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker, a lost scheduler, ...
                    result = outcome_for(PoolUnavailableError(f"{type(exc).__name__}: {exc}"))
                yield keys[fut.key], result
                fut.release()
                if stop is not None and stop.is_set():
                    client.cancel(futures)
                    return

    def close(self) -> None:
        pass


def make_runner(workers: int | None = None, scheduler: str | None = None) -> Runner:
    """Dask when a scheduler address is given (or in FORMATION_DASK_SCHEDULER), else local."""
    address = scheduler or os.environ.get(SCHEDULER_ENV) or None
    if address:
        return DaskRunner(address)
    return PoolRunner.local(workers)


__all__ = [
    "MAX_RETRIES",
    "SCHEDULER_ENV",
    "DaskRunner",
    "InFlight",
    "Pool",
    "PoolRunner",
    "Runner",
    "make_runner",
    "result_line",
    "result_of",
    "submit_line",
]
