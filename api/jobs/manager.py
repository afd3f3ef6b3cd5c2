"""The service's batch jobs (``/jobs``): each job is stored before it is acknowledged (its requests
written to SQLite in batches as the body is parsed), run by the one scheduler of this server
(:mod:`api.jobs.scheduler`) through the one planning pool, and its results recorded as they
finish, so a stopped or killed service loses nothing and resumes unfinished jobs at its next
start. The queue is bounded (jobs and requests waiting, 429 past them), and finished jobs expire.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from api.contract import schemas as s
from api.jobs.lines import BatchItem
from api.jobs.runners import Pool, PoolRunner, result_line
from api.jobs.scheduler import Scheduler
from api.jobs.store import JobItem, JobStore

log = logging.getLogger(__name__)

#: Requests written to SQLite per transaction while a job body is parsed.
INSERT_BATCH = 200


@dataclass(frozen=True)
class JobLimits:
    """Bounds of the job queue (``FORMATION_*`` settings of the same names).

    ``max_requests`` per job; ``max_queued_jobs`` unfinished jobs and ``max_queued_requests``
    requests not yet planned, over every server on the folder; ``ttl_s`` how long a finished job
    is kept; ``lease_s`` how long a dead server's claims hold; ``window`` calls in flight per
    server (default two per pool worker).
    """

    max_requests: int = 10_000
    max_queued_jobs: int = 100
    max_queued_requests: int = 50_000
    ttl_s: float = 86_400.0
    lease_s: float = 30.0
    window: int | None = None


def _stored(request: s.TransformRequest | None) -> str:
    """The durable text of a parsed request, every default filled in, so a job resumed after an
    upgrade plans what was acknowledged; ``null`` for an input that is not a valid request."""
    return "null" if request is None else request.model_dump_json()


class JobManager:
    """The service's batch jobs: stored in a :class:`api.jobs.store.JobStore` under ``jobs_dir``
    and run by one :class:`~api.jobs.scheduler.Scheduler` on ``pool`` (a
    :class:`~api.pipeline.pool.PlanningPool`, or a :class:`PoolRunner`'s, which is closed with the
    manager when the runner owns it).

    The scheduler starts with the first job, or with :meth:`resume` (the app's lifespan calls it
    at startup), and runs every unfinished job of the folder, whoever queued it.
    """

    def __init__(
        self,
        jobs_dir: str | Path,
        pool: Pool | PoolRunner,
        limits: JobLimits | None = None,
        *,
        max_requests: int | None = None,
    ) -> None:
        self.limits = limits or JobLimits()
        if max_requests is not None:
            self.limits = replace(self.limits, max_requests=max_requests)
        self.store = JobStore(jobs_dir)
        self._runner = pool if isinstance(pool, PoolRunner) else None
        self.pool: Pool = pool.pool if isinstance(pool, PoolRunner) else pool
        self.scheduler = Scheduler(
            self.store,
            self.pool,
            window=self.limits.window,
            lease_s=self.limits.lease_s,
            ttl_s=self.limits.ttl_s,
        )

    @property
    def max_requests(self) -> int:
        return self.limits.max_requests

    def submit(self, items: Iterable[BatchItem], total: int | None = None) -> str:
        """Store a queued job with these items and return its id; the scheduler runs it. An item
        that is not a valid request is stored with its ``invalid`` result at once.

        ``items`` may be a lazy iterator (``total`` is then its length, needed up front to check
        the queue limits): they are written in batches as they come, and if the iterator raises
        (a repeated id), the job is deleted and the exception goes on. Raises QueueFullError
        when the queue is full, before anything is stored.
        """
        if total is None:
            assert isinstance(items, Sequence), "give total with a lazy iterator of items"
            total = len(items)
        limits = self.limits
        job_id = self.store.reserve(
            total, max_jobs=limits.max_queued_jobs, max_requests=limits.max_queued_requests
        )
        try:
            batch: list[JobItem] = []
            answered: list[tuple[JobItem, s.PlanResponse]] = []
            for it in items:
                row = JobItem(it.line_no, it.id, it.input_hash, _stored(it.request))
                if it.invalid is not None:
                    answered.append((row, result_line(it.id, it.invalid)))
                else:
                    batch.append(row)
                if len(batch) + len(answered) >= INSERT_BATCH:
                    self.store.add_items(job_id, batch, answered)
                    batch, answered = [], []
            if batch or answered:
                self.store.add_items(job_id, batch, answered)
            stored = self.store.open(job_id)
        except BaseException:
            self.store.delete(job_id)
            raise
        log.info("job %s queued with %d requests", job_id, stored)
        if not self.scheduler.start():
            self.scheduler.wake()
        return job_id

    def resume(self) -> list[str]:
        """Start the scheduler, which runs every queued or running job of the store (those of
        a previous run included); return their ids."""
        unfinished = self.store.unfinished()
        if self.scheduler.start() and unfinished:
            log.info("resuming %d unfinished job(s): %s", len(unfinished), ", ".join(unfinished))
        return unfinished

    def info(self, job_id: str) -> dict[str, Any] | None:
        info = self.store.info(job_id)
        if info is None:
            return None
        out = info.to_dict()
        # A result the store refused (a full disk) is said here even if the error could not be
        # written to the store either.
        out["error"] = out["error"] or self.scheduler.storage_errors.get(job_id)
        return self._with_expiry(out)

    def _with_expiry(self, info: dict[str, Any]) -> dict[str, Any]:
        finished = info.get("finished")
        info["expires"] = None if finished is None else finished + self.limits.ttl_s
        return info

    def list(
        self, limit: int, cursor: str | None = None
    ) -> tuple[list[dict[str, Any]], str | None]:
        """A page of jobs, newest first, and the cursor of the next page (None on the last).

        Raises ValueError for a cursor this service did not give."""
        before = decode_cursor(cursor) if cursor else None
        page = self.store.page(limit + 1, before)
        more = len(page) > limit
        page = page[:limit]
        next_cursor = encode_cursor(page[-1].created, page[-1].id) if more and page else None
        return [self._with_expiry(info.to_dict()) for info in page], next_cursor

    def delete(self, job_id: str) -> bool:
        """Cancel a job (its requests not yet run never run; a running one stops its worker)
        and delete its inputs and results. False if there is no such job."""
        if self.store.info(job_id) is None or not self.store.delete(job_id):
            return False
        cancelled = self.scheduler.cancel_job(job_id)
        log.info("job %s deleted (%d call(s) in flight cancelled)", job_id, cancelled)
        return True

    def iter_results(self, job_id: str) -> Iterator[str]:
        """The finished result lines of a job, in input order, newline-terminated."""
        for text in self.store.iter_results(job_id):
            yield text + "\n"

    def wait(self, job_id: str, timeout_s: float | None = None, poll_s: float = 0.05) -> bool:
        """Wait until a job is done, failed or gone (tests, tools); False on timeout."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            info = self.store.info(job_id)
            if info is None or info.status in ("done", "failed"):
                return True
            if deadline is not None and time.monotonic() >= deadline:
                return False
            time.sleep(poll_s)

    def shutdown(self, timeout_s: float | None = 30.0) -> None:
        """Stop the scheduler (calls in flight are cancelled and their claims given back, so the
        next start runs them) and the runner's pool if it owns one."""
        self.scheduler.stop(timeout_s)
        self.store.close()
        if self._runner is not None:
            self._runner.close()


def encode_cursor(created: float, job_id: str) -> str:
    """The opaque cursor of the page after the job (created, job_id)."""
    return f"{created!r}_{job_id}"


def decode_cursor(cursor: str) -> tuple[float, str]:
    """(created, job_id) of a cursor; ValueError if it is not one."""
    created, sep, job_id = cursor.rpartition("_")
    if not sep or not job_id:
        raise ValueError("not a cursor this service gave")
    value = float(created)
    # float() reads "nan" and "inf" too: no job was created then (`cursor=nan_x` was a 200).
    if not math.isfinite(value) or not all(c in "0123456789abcdef" for c in job_id):
        raise ValueError("not a cursor this service gave")
    return value, job_id


__all__ = ["INSERT_BATCH", "JobLimits", "JobManager", "decode_cursor", "encode_cursor"]
