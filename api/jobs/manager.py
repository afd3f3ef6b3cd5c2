"""The service's batch jobs (``/jobs``): each job is stored before it is acknowledged, run by a
background thread through the one planning pool, and its results recorded as they finish, so a
stopped or killed service loses nothing and resumes unfinished jobs at its next start.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from api.contract import schemas as s
from api.contract.convert import parse_request_json
from api.jobs.lines import BatchItem
from api.jobs.runners import Runner, result_line
from api.jobs.store import JobItem, JobStore

log = logging.getLogger(__name__)


def _stored(request: s.TransformRequest | None) -> str:
    """The durable text of a parsed request, every default filled in, so a job resumed after an
    upgrade plans what was acknowledged."""
    assert request is not None
    return request.model_dump_json()


class JobManager:
    """The service's batch jobs: stored in a :class:`api.jobs.store.JobStore`, each run by its own
    background thread that feeds one shared :class:`LocalRunner`.

    A job's results are recorded as they finish, so a stopped or killed service loses nothing;
    :meth:`resume` (called once, at startup or on the first request) restarts unfinished jobs.
    """

    def __init__(self, jobs_dir: str | Path, runner: Runner, *, max_requests: int = 10_000) -> None:
        self.store = JobStore(jobs_dir)
        self.max_requests = max_requests
        self.runner = runner
        self._threads: dict[str, threading.Thread] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()

    def submit(self, items: Sequence[BatchItem]) -> str:
        """Store a queued job with these (valid) items and start it; return its id."""
        rows = [
            JobItem(it.line_no, it.id, it.input_hash, _stored(it.request))
            for it in items
            if it.request is not None
        ]
        job_id = self.store.create(rows)
        log.info("job %s queued with %d requests", job_id, len(rows))
        self._start(job_id)
        return job_id

    def resume(self) -> list[str]:
        """Start every queued or running job of the store that has no thread; return their ids."""
        started = [job_id for job_id in self.store.unfinished() if self._start(job_id)]
        if started:
            log.info("resumed %d unfinished job(s): %s", len(started), ", ".join(started))
        return started

    def _start(self, job_id: str) -> bool:
        with self._lock:
            if self._stop.is_set():
                return False
            thread = self._threads.get(job_id)
            if thread is not None and thread.is_alive():
                return False
            thread = threading.Thread(
                target=self._run_job, args=(job_id,), name=f"job-{job_id[:8]}", daemon=True
            )
            self._threads[job_id] = thread
        thread.start()
        return True

    def _run_job(self, job_id: str) -> None:
        try:
            self.store.set_status(job_id, "running")
            done = self.store.done_ids(job_id)
            todo = {it.id: it for it in self.store.items(job_id) if it.id not in done}
            # The durable form is text: read back, it is parsed (and so checked) again.
            jobs = [(item_id, parse_request_json(it.request)) for item_id, it in todo.items()]
            for item_id, result in self.runner.run(jobs, stop=self._stop):
                self.store.record(job_id, todo[item_id], result_line(item_id, result))
            if self._stop.is_set():
                log.info("job %s stopped with the service; it resumes on restart", job_id)
                return
            self.store.set_status(job_id, "done")
            log.info("job %s done", job_id)
        except Exception as exc:  # noqa: BLE001 - the job fails, the service does not
            if self._stop.is_set():
                return
            log.exception("job %s failed", job_id)
            self.store.set_status(job_id, "failed", error=f"{type(exc).__name__}: {exc}")

    def info(self, job_id: str) -> dict[str, Any] | None:
        info = self.store.info(job_id)
        return None if info is None else info.to_dict()

    def iter_results(self, job_id: str) -> Iterator[str]:
        """The finished result lines of a job, in input order, newline-terminated."""
        for text in self.store.iter_results(job_id):
            yield text + "\n"

    def wait(self, job_id: str, timeout_s: float | None = None) -> bool:
        """Wait for a job's thread to end (tests, shutdown); False if it is still running."""
        with self._lock:
            thread = self._threads.get(job_id)
        if thread is None:
            return True
        thread.join(timeout_s)
        return not thread.is_alive()

    def shutdown(self, timeout_s: float | None = 30.0) -> None:
        """Stop every job (running requests finish and are recorded) and the workers."""
        self._stop.set()
        self.runner.close()
        with self._lock:
            threads = list(self._threads.values())
        for thread in threads:
            thread.join(timeout_s)
