"""The one scheduler of a server's batch jobs: a single thread that feeds the planning pool from
the job store, whatever the number of jobs.

It keeps a window of ``window`` calls in flight (a few per pool worker, so the service's own
``POST /transform`` calls still find a worker between them) and fills each free slot round-robin
over the unfinished jobs (:meth:`api.jobs.store.JobStore.claim`): one request of each job in
turn, so a 1-request job queued behind a 10,000-request one waits for one call, not for the whole
job. Requests are read from SQLite a few at a time as slots free up; nothing of a job is held in
memory but the calls in flight.

Several servers (``formation serve --workers N``, or several hosts on one shared folder) each run
a scheduler on the same store. A request is claimed by one of them under SQLite's write lock with
a lease the claimer renews while the call runs; a server that is killed stops renewing, and its
requests become claimable again once their leases run out. A result is recorded at most once
(the record and the input's ``done`` flag are one transaction), so no request is run twice by
two live servers, and none is lost with a dead one.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import os
import socket
import threading
import time
import uuid
from typing import Any

from api.contract import schemas as s
from api.contract.convert import parse_request_json
from api.jobs.runners import InFlight, Pool, result_line
from api.jobs.store import ClaimedItem, JobStore
from api.pipeline.errors import StorageError
from api.pipeline.outcome import outcome_for

log = logging.getLogger(__name__)

#: Longest sleep of an idle scheduler before it looks for work another server queued (s).
POLL_S = 0.5


def _describe(claim: ClaimedItem) -> str:
    return f"job {claim.job_id} line {claim.item.line_no}"


def new_owner() -> str:
    """A name for one scheduler, unique across processes and hosts (it marks its claims)."""
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


class Scheduler:
    """Runs the requests of every unfinished job in ``store`` on ``pool``, ``window`` at a time.

    ``lease_s``: how long a claim outlives its owner; leases are renewed every ``lease_s / 3``.
    ``ttl_s``: finished jobs are deleted (results included) this long after they finished.
    """

    def __init__(
        self,
        store: JobStore,
        pool: Pool,
        *,
        window: int | None = None,
        lease_s: float = 30.0,
        ttl_s: float = 86_400.0,
    ) -> None:
        self.store = store
        self.pool = pool
        self.window = window or 2 * pool.size
        self.lease_s = lease_s
        self.ttl_s = ttl_s
        self.owner = new_owner()
        self._calls: InFlight[ClaimedItem] = InFlight(pool, label=_describe)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._wake: cf.Future[None] = cf.Future()
        self._after: tuple[float, str] | None = None
        self._thread: threading.Thread | None = None
        # Results the store could not take (a full disk): kept, claims held, and recorded as
        # soon as it can; meanwhile nothing new is claimed, and each job says why it waits.
        self._unrecorded: list[tuple[ClaimedItem, s.PlanResponse]] = []
        self.storage_errors: dict[str, str] = {}
        self._last_storage_error = ""

    # --- control, from any thread ---------------------------------------------------------------

    def start(self) -> bool:
        """Start the scheduler thread (once; never after :meth:`stop`). True if it started now."""
        with self._lock:
            if self._stop.is_set() or self._thread is not None:
                return False
            self._thread = threading.Thread(target=self._loop, name="job-scheduler", daemon=True)
        self._thread.start()
        return True

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    def wake(self) -> None:
        """Look for work now (a job was queued)."""
        with self._lock:
            if not self._wake.done():
                self._wake.set_result(None)

    def cancel_job(self, job_id: str) -> int:
        """Cancel this server's calls of a (deleted) job; a running one stops its worker."""
        return self._calls.cancel(lambda claim: claim.job_id == job_id)

    def stop(self, timeout_s: float | None = 30.0) -> None:
        """Stop: cancel the calls in flight and give their claims back (another server, or this
        one's next start, runs them)."""
        self._stop.set()
        self.wake()
        thread = self._thread
        if thread is not None:
            thread.join(timeout_s)
        else:
            self.store.release(self.owner)

    # --- the thread -------------------------------------------------------------------------------

    def _loop(self) -> None:
        next_renew = next_sweep = 0.0
        sweep_every = min(60.0, max(0.1, self.ttl_s / 4))
        while not self._stop.is_set():
            try:
                now = time.monotonic()
                # Each step on its own: a store that refuses writes (a full disk) must not keep
                # the calls in flight from being collected.
                if now >= next_renew:
                    next_renew = now + self.lease_s / 3
                    self._guarded(self._renew)
                if now >= next_sweep:
                    next_sweep = now + sweep_every
                    self._guarded(self._expire)
                if self._unrecorded:
                    self._record_waiting()
                if not self._unrecorded:
                    self._guarded(self._fill)
                self._collect(timeout_s=min(POLL_S, max(0.0, next_renew - time.monotonic())))
            except Exception:  # noqa: BLE001 - the scheduler outlives any one failure
                log.exception("job scheduler: unexpected error; going on in 1 s")
                self._stop.wait(1.0)
        self._drain()

    def _guarded(self, step: Any) -> None:
        try:
            step()
        except StorageError as exc:
            if str(exc) != self._last_storage_error:
                log.warning("job scheduler: %s", exc)
            self._last_storage_error = str(exc)
            self._stop.wait(min(POLL_S, 0.2))
        else:
            self._last_storage_error = ""

    def _fill(self) -> None:
        free = self.window - len(self._calls)
        if free <= 0:
            return
        claims, self._after = self.store.claim(self.owner, free, self.lease_s, self._after)
        for n, claim in enumerate(claims):
            try:
                # The durable form is text: read back, it is parsed (and so checked) again.
                request = parse_request_json(claim.item.request)
            except Exception as exc:  # noqa: BLE001 - a stored line that no longer parses
                self._record(claim, outcome_for(exc))
                continue
            try:
                self._calls.submit(claim, request)
            except BaseException:
                # Not in flight, so not renewed: give the rest back rather than hold them.
                rest = [(c.job_id, c.item.line_no) for c in claims[n:]]
                self.store.release(self.owner, rest)
                raise

    def _collect(self, timeout_s: float) -> None:
        with self._lock:
            if self._wake.done():
                self._wake = cf.Future()
            waiting: set[cf.Future[Any]] = {self._wake, *self._calls.futures()}
        done, _ = cf.wait(waiting, timeout=timeout_s, return_when=cf.FIRST_COMPLETED)
        # The wake-up and a call of a deleted job are not in flight any more: no result.
        for claim, result in self._calls.finished(done):
            self._record(claim, result)

    def _record(self, claim: ClaimedItem, result: s.PlanResponse) -> None:
        line = result_line(claim.item.id, result)
        try:
            recorded = self.store.record(claim.job_id, claim.item, line, owner=self.owner)
        except StorageError as exc:
            # Before: the result was lost and its claim renewed forever (299/300 until a
            # restart). Now it waits here, its claim held, and the job says why.
            self._unrecorded.append((claim, result))
            self._note_error(claim.job_id, exc)
            return
        if claim.job_id in self.storage_errors:
            self._clear_error(claim.job_id)
        if not recorded:
            log.info(
                "job %s line %d: already recorded or deleted", claim.job_id, claim.item.line_no
            )

    def _record_waiting(self) -> None:
        """Record the results the store refused, oldest first, until it refuses again."""
        waiting, self._unrecorded = self._unrecorded, []
        for n, (claim, result) in enumerate(waiting):
            self._record(claim, result)
            if self._unrecorded:  # refused again: keep the rest, in order
                self._unrecorded.extend(waiting[n + 1 :])
                return

    def _note_error(self, job_id: str, exc: StorageError) -> None:
        reason = f"results wait to be stored: {exc.reason}"
        if self.storage_errors.get(job_id) != reason:
            log.warning("job %s: %s", job_id, exc)
        self.storage_errors[job_id] = reason
        try:  # the job's own record too, if the store takes that much
            self.store.set_error(job_id, reason)
        except StorageError:
            pass

    def _clear_error(self, job_id: str) -> None:
        try:
            self.store.set_error(job_id, None)
        except StorageError:
            return
        self.storage_errors.pop(job_id, None)

    def _renew(self) -> None:
        held = self.store.renew(self.owner, self.lease_s)
        # A claim not held any more: its job was deleted (by another server), or it expired.
        self._calls.cancel(lambda claim: (claim.job_id, claim.item.line_no) not in held)

    def _expire(self) -> None:
        for job_id in self.store.expired(self.ttl_s):
            if self.store.delete(job_id):
                log.info("job %s expired and was deleted", job_id)

    def _drain(self) -> None:
        self._calls.cancel()
        try:
            released = self.store.release(self.owner)
        except StorageError as exc:  # their leases run out instead, and they run again
            log.warning("job scheduler stopped; claims not given back: %s", exc)
            return
        if released:
            log.info("job scheduler stopped; %d claimed request(s) given back", released)


__all__ = ["POLL_S", "Scheduler", "new_owner"]
