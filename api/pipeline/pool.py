"""The one process pool that plans: the service's requests and the batch jobs share it.

Planning is CPU-bound, so it runs in worker processes (pebble's ``ProcessPool``, started with
``spawn``: forking a process that runs an event loop and threads is unsafe). Pebble was chosen
over hand-written replacement logic and over loky because it does the two things this pool needs
per call: a time limit that *terminates* the worker running past it (a stuck plan never holds a
worker), and a worker that dies (a crash, the OOM killer) failing only its own call with
``ProcessExpired`` while the pool starts a replacement and keeps serving.

A call's time limit counts from when a worker starts it; the wait before that is bounded
separately (``queue_wait_s``), so a busy pool answers "retry" rather than eating the request's
planning time. Exceptions raised by a call cross the process boundary as themselves (the
planner's and the edge's exceptions pickle with their fields); an unexpected one is logged in the
worker with an error id and arrives as :class:`~api.pipeline.errors.InternalError`.
"""

from __future__ import annotations

import asyncio
import gc
import logging
import multiprocessing
import multiprocessing.resource_tracker
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any, TypeVar

from pebble import ProcessExpired, ProcessPool

from api.pipeline.errors import InternalError, PoolUnavailableError, internal_error
from planner.errors import FieldError, PlannerError, TimeLimitError

log = logging.getLogger(__name__)

T = TypeVar("T")
P = TypeVar("P")

#: One BLAS thread per worker: the workers are the parallelism (Dask's nanny sets the same), and
#: the same arithmetic everywhere keeps plans identical.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
#: Exceptions that are answers, not bugs: they cross the boundary unchanged.
EXPECTED = (PlannerError, FieldError, PoolUnavailableError, InternalError)


def _init_worker() -> None:
    # A worker must not outlive the server (SIGKILL leaves no one to stop it): exit with it.
    parent = multiprocessing.parent_process()
    if parent is not None:
        threading.Thread(target=_exit_with, args=(parent,), daemon=True, name="parent").start()
    # Import the pipeline once per worker, so no request pays for it.
    import api.pipeline.run  # noqa: F401
    import sim.integrator  # noqa: F401
    from planner.trajectory import load_planners

    load_planners()
    freeze_imports()


def freeze_imports() -> None:
    """Move everything alive now (modules, the planners, their tables) out of the garbage
    collector's generations: it is never garbage, and otherwise every full collection walks the
    whole import graph (numpy, scipy, CasADi, pydantic), about 1.5 ms of a 9 ms small request."""
    gc.collect()
    gc.freeze()


def _exit_with(parent: Any) -> None:
    parent.join()  # returns when the parent process has ended
    os._exit(1)


def _call(fn: Callable[[P], T], payload: P) -> T:
    """``fn(payload)`` in a worker; an unexpected exception is logged here, with its traceback,
    and raised as the InternalError that names its error id."""
    try:
        return fn(payload)
    except EXPECTED:
        raise
    except Exception as exc:  # noqa: BLE001 - a bug: log it where the traceback is
        raise internal_error(exc, "planning in a worker process") from None


def _timed_call(fn: Callable[[P], T], payload: P, submitted: float) -> tuple[T, float]:
    """:func:`_call`, and how long the call waited for this worker (s, wall clock)."""
    waited = max(0.0, time.time() - submitted)
    return _call(fn, payload), waited


def _noop() -> None:
    return None


class PlanningPool:
    """``size`` planning processes; :meth:`submit` for threads, :meth:`run` for the event loop."""

    def __init__(self, size: int) -> None:
        self.size = size
        for key, value in WORKER_ENV.items():
            os.environ.setdefault(key, value)
        self._pool = ProcessPool(
            max_workers=size, initializer=_init_worker, context=multiprocessing.get_context("spawn")
        )
        self._start_without_sigint()

    def _start_without_sigint(self) -> None:
        """Start the workers, and pebble's threads, so that no planning process ever sees a
        Ctrl-C. A terminal's Ctrl-C is SIGINT to the whole foreground process group; a worker
        still importing (before pebble's worker loop ignores SIGINT itself) would print a
        KeyboardInterrupt traceback of its own. The parent alone answers a Ctrl-C, then stops
        them.

        Two things are inherited by a spawned process: an ignored disposition (across exec) and
        the signal mask of the thread that starts it. The first workers are started here, by
        this thread, with SIGINT ignored (main thread only: elsewhere Python cannot set it)
        and blocked; pebble's manager threads are created in the same call, so they keep
        SIGINT blocked for good, and every worker they respawn later (after a call ran past
        its time limit, or died) starts with SIGINT blocked too. The blocked mask of those
        threads does not stop the parent from answering: the kernel hands a process's SIGINT
        to a thread that does not block it (the main thread). ``tests/test_api_pool.py`` reads
        the workers' masks from /proc."""
        # The resource tracker first: starting it unblocks SIGINT in the thread that starts it
        # (CPython's resource_tracker), which would undo the block below.
        multiprocessing.resource_tracker.ensure_running()
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            self._pool.schedule(_noop)  # starts every worker and pebble's threads, here
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            if main:
                signal.signal(signal.SIGINT, signal.SIG_DFL if previous is None else previous)

    def warm_up(self, wait_s: float | None = None) -> None:
        """Start every worker now; with ``wait_s``, wait (at most that long) until they answer."""
        futures = [self._pool.schedule(_noop) for _ in range(self.size)]
        if wait_s is not None:
            for future in futures:
                try:
                    future.result(timeout=wait_s)
                except Exception:  # noqa: BLE001 - warming is best effort
                    log.warning("a planning process did not start within %g s", wait_s)

    def submit(self, fn: Callable[[P], T], payload: P, timeout_s: float) -> Future[T]:
        """``fn(payload)`` on a worker, terminated ``timeout_s`` after it starts (the future then
        raises TimeoutError); a worker that dies fails the future with ProcessExpired."""
        return self._pool.schedule(_call, args=(fn, payload), timeout=timeout_s)

    async def run(
        self, fn: Callable[[P], T], payload: P, timeout_s: float, queue_wait_s: float
    ) -> tuple[T, float]:
        """``fn(payload)`` from the event loop, and how long it waited for a worker (s). Raises
        what ``fn`` raised; TimeLimitError when it ran ``timeout_s`` seconds; PoolUnavailableError
        when its worker died, or when no worker started it within ``queue_wait_s`` seconds (it
        is then withdrawn, never run)."""
        future: Future[tuple[T, float]] = self._pool.schedule(
            _timed_call, args=(fn, payload, time.time()), timeout=timeout_s
        )
        waiting = asyncio.wrap_future(future)
        try:
            done, _ = await asyncio.wait({waiting}, timeout=queue_wait_s)
            if not done and not future.running() and future.cancel():
                raise PoolUnavailableError(
                    f"every planning process was busy for {queue_wait_s:g} s; retry later",
                    retry_after_s=max(1, round(queue_wait_s)),
                )
            return await waiting
        except TimeoutError:
            raise TimeLimitError(f"no answer within {timeout_s:g} s of planning") from None
        except ProcessExpired as exc:
            log.warning("a planning process died: %s", exc)
            raise PoolUnavailableError("a planning process died; retry") from None
        except asyncio.CancelledError:
            future.cancel()  # the client went away: do not plan for nobody
            raise

    def shutdown(self, timeout_s: float = 10.0) -> None:
        """Drop queued calls, stop the workers (even one still planning) and wait for them, at
        most ``timeout_s`` (a worker left then exits on its own: it watches its parent)."""
        self._pool.stop()
        self._pool.join(timeout=timeout_s)


__all__ = ["WORKER_ENV", "PlanningPool", "freeze_imports"]
