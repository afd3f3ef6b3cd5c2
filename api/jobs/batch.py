"""Batch execution: many requests, one plan each, durable and resumable.

Shared by ``formation batch IN.jsonl --out OUT.jsonl`` (this module's CLI) and the service's
``/jobs`` routes (:class:`JobManager`, used by ``api.service.routes.jobs``). The pieces:

- :func:`parse_lines` / :func:`parse_requests` turn input lines into :class:`BatchItem` values
  (id, input hash, the request, or the "invalid" result of a line that is not a valid request);
- :func:`solve` is the one function that runs in a worker: ``api.pipeline.run.run_request`` wrapped so
  that it never raises (an invalid request becomes status ``invalid``, anything else ``error``);
- :class:`LocalRunner` (a ``ProcessPoolExecutor``) and :class:`DaskRunner` (a Dask distributed
  cluster) run the items and yield results as they finish;
- :func:`run_batch` records each result in SQLite as it finishes (``api.jobs.store``), skips what a
  previous run already did, and rewrites OUT.jsonl atomically from the database at the end.
"""

from __future__ import annotations

import argparse
import atexit
import concurrent.futures as cf
import hashlib
import json
import logging
import math
import multiprocessing
import os
import shutil
import sys
import threading
import time
import uuid
import weakref
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar

from planner.errors import InvalidInputError

log = logging.getLogger(__name__)

#: Environment variable naming a Dask scheduler (``tcp://host:port``) for ``formation batch``.
SCHEDULER_ENV = "FORMATION_DASK_SCHEDULER"
#: How many times a local pool whose worker died is replaced before the lines still pending on it
#: are given up as errors (a line that crashes its worker every time must not stall the batch).
MAX_POOL_RESTARTS = 2
#: One BLAS thread per worker, locally as on Dask (whose nanny sets the same): the workers are
#: the parallelism, and the same arithmetic in both places keeps plans identical.
_WORKER_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}

#: Changed lines named one by one in the log before the rest are only counted.
MAX_CHANGED_LOGGED = 20

K = TypeVar("K")


# --------------------------------------------------------------------------- input lines


@dataclass(frozen=True)
class BatchItem:
    """One input line. ``request`` is the request to run (without ``id``); ``invalid`` is
    ``(field, reason)`` for a line that is not a valid request (then ``request`` is None)."""

    line_no: int
    id: str
    input_hash: str
    request: dict[str, Any] | None
    invalid: tuple[str, str] | None = None

    def early_result(self) -> dict[str, Any] | None:
        """The result of a line known without running it (an invalid line), else None."""
        if self.invalid is None:
            return None
        return invalid_result(*self.invalid)


def _hash(obj: Any) -> str:
    text = obj if isinstance(obj, str) else json.dumps(obj, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def invalid_result(field_name: str, reason: str) -> dict[str, Any]:
    return {
        "status": "invalid",
        "reason": f"{field_name}: {reason}",
        "field": field_name,
        "metrics": {},
    }


def error_result(reason: str) -> dict[str, Any]:
    return {"status": "error", "reason": reason, "metrics": {}}


def parse_item(data: Any, line_no: int) -> BatchItem:
    """A batch item from one decoded line (``data``, any JSON value). Never raises: a line that
    is not a valid request comes back with ``invalid`` set."""
    from api.contract import schemas as s
    from api.contract.convert import parse_request

    default_id = str(line_no)
    if not isinstance(data, dict):
        return BatchItem(
            line_no, default_id, _hash(data), None, ("line", "a batch line must be a JSON object")
        )
    raw_id = data.get("id")
    if raw_id is not None and not isinstance(raw_id, str):
        return BatchItem(line_no, default_id, _hash(data), None, ("id", "must be a string"))
    item_id = default_id if raw_id is None else raw_id
    request = {k: v for k, v in data.items() if k != "id"}
    digest = _hash(request)
    try:
        parse_request(data, s.BatchLine)
    except InvalidInputError as exc:
        return BatchItem(line_no, item_id, digest, None, (exc.field, exc.reason))
    return BatchItem(line_no, item_id, digest, request)


def parse_line(text: str, line_no: int) -> BatchItem:
    """A batch item from one line of JSON text (see :func:`parse_item`)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        reason = f"not valid JSON ({exc.msg} at column {exc.colno})"
        return BatchItem(line_no, str(line_no), _hash(text.strip()), None, ("line", reason))
    return parse_item(data, line_no)


def check_unique_ids(
    items: Sequence[BatchItem],
    label: Callable[[int], str] = lambda n: f"line {n}",
    suffix: str = "",
) -> None:
    """Raise InvalidInputError naming ``label(line) + suffix`` of the item whose id an earlier
    item already used."""
    first: dict[str, int] = {}
    for item in items:
        if item.id in first:
            raise InvalidInputError(
                f"{label(item.line_no)}{suffix}",
                f"duplicate id {item.id!r} (already used by {label(first[item.id])})",
            )
        first[item.id] = item.line_no


def parse_lines(lines: Iterable[str]) -> list[BatchItem]:
    """Batch items from JSON lines (1-based line numbers; blank lines skipped, still counted).
    Raises InvalidInputError for a duplicate id."""
    items = [parse_line(text, n) for n, text in enumerate(lines, start=1) if text.strip()]
    check_unique_ids(items)
    return items


def read_batch(path: str | Path) -> list[BatchItem]:
    """The items of a JSONL file; raises InvalidInputError if it cannot be read."""
    try:
        with open(path, encoding="utf-8") as fh:
            return parse_lines(fh)
    except OSError as exc:
        raise InvalidInputError("input", f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise InvalidInputError("input", f"{path} is not UTF-8 text ({exc.reason})") from None


# --------------------------------------------------------------------------- the worker side


def solve(request: dict[str, Any]) -> dict[str, Any]:
    """The plan response of one request, never raising: runs in the worker processes.

    An invalid request gives status ``invalid``, any exception status ``error``; a plan that is
    not JSON-serialisable (NaN, an odd type) is an ``error`` too, so the parent can always store it.
    """
    from api.pipeline.run import run_request

    try:
        plan = run_request(request)
    except InvalidInputError as exc:
        return invalid_result(exc.field, exc.reason)
    except Exception as exc:  # noqa: BLE001 - one bad line must never stop the batch
        log.exception("request failed")
        return error_result(f"{type(exc).__name__}: {exc}")
    plan = _json_safe(plan)
    try:
        json.dumps(plan, allow_nan=False)
    except (TypeError, ValueError) as exc:
        return error_result(f"the plan is not JSON-serialisable: {exc}")
    return plan


def _json_safe(value: Any) -> Any:
    """NaN and infinity as None (as the service answers them); numpy scalars as numbers."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if hasattr(value, "item") and hasattr(value, "dtype"):
        return (
            _json_safe(value.item())
            if getattr(value, "ndim", 1) == 0
            else _json_safe(value.tolist())
        )
    return value


def result_line(item_id: str, result: dict[str, Any]) -> dict[str, Any]:
    """A result line of CONTRACT.md: the plan (or failure) with the input line's id."""
    return {"id": item_id, **{k: v for k, v in result.items() if k != "id"}}


def _init_worker() -> None:
    # Pool workers never notice on their own that the batch process died (SIGKILL): they would
    # wait for work forever, and keep the forkserver alive with them. Exit with the parent.
    parent = multiprocessing.parent_process()
    if parent is not None:
        threading.Thread(target=_exit_with, args=(parent,), daemon=True).start()
    # Importing the planner here, once per worker, keeps it out of the first request's time.
    import api.pipeline.run  # noqa: F401
    import sim.integrator  # noqa: F401


def _exit_with(parent: Any) -> None:
    parent.join()  # returns when the parent process has ended
    os._exit(1)


# --------------------------------------------------------------------------- runners


class Runner(Protocol):
    def run(
        self, jobs: Sequence[tuple[K, dict[str, Any]]], stop: threading.Event | None = None
    ) -> Iterator[tuple[K, dict[str, Any]]]:
        """Run ``(key, request)`` pairs; yield ``(key, result)`` as each finishes."""
        ...

    def close(self) -> None: ...


class LocalRunner:
    """Runs requests on a local ``ProcessPoolExecutor`` (created on first use; replaced if a
    worker dies). Thread-safe: the service's job threads share one."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = max(1, workers or os.cpu_count() or 1)
        self._pool: cf.ProcessPoolExecutor | None = None
        self._lock = threading.Lock()
        self._closed = False

    def _get_pool(self) -> cf.ProcessPoolExecutor:
        with self._lock:
            if self._closed:
                raise RuntimeError("the runner is closed")
            if self._pool is None:
                for key, value in _WORKER_ENV.items():
                    os.environ.setdefault(key, value)
                # forkserver, not fork: the service forks from a process with threads running.
                ctx = multiprocessing.get_context("forkserver")
                ctx.set_forkserver_preload(["api.pipeline.run", "sim.integrator"])
                self._pool = cf.ProcessPoolExecutor(
                    self.workers, mp_context=ctx, initializer=_init_worker
                )
            return self._pool

    def _discard(self, pool: cf.ProcessPoolExecutor) -> None:
        with self._lock:
            if self._pool is pool:
                self._pool = None
        pool.shutdown(wait=False, cancel_futures=True)

    def run(
        self, jobs: Sequence[tuple[K, dict[str, Any]]], stop: threading.Event | None = None
    ) -> Iterator[tuple[K, dict[str, Any]]]:
        pending = list(jobs)
        for attempt in range(MAX_POOL_RESTARTS + 1):
            if not pending or (stop is not None and stop.is_set()):
                return
            pool = self._get_pool()
            futures: dict[cf.Future[dict[str, Any]], tuple[K, dict[str, Any]]] = {}
            try:
                for job in pending:
                    futures[pool.submit(solve, job[1])] = job
            except BrokenProcessPool:
                pass  # the jobs not submitted are retried below with the broken ones
            except RuntimeError:
                if self._closed:
                    return
                raise
            submitted = {id(j) for j in futures.values()}
            broken = [j for j in pending if id(j) not in submitted]
            for fut in cf.as_completed(futures):
                key, request = futures[fut]
                if fut.cancelled():
                    continue  # the runner is shutting down
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    broken.append((key, request))
                    continue
                except Exception as exc:  # noqa: BLE001 - e.g. a result that failed to unpickle
                    result = error_result(f"{type(exc).__name__}: {exc}")
                yield key, result
            if not broken:
                return
            log.warning(
                "a worker process died; retrying %d line(s) on a new pool (attempt %d of %d)",
                len(broken),
                attempt + 1,
                MAX_POOL_RESTARTS,
            )
            self._discard(pool)
            pending = broken
        for key, _ in pending:
            yield key, error_result("a worker process died while planning this line")

    def close(self) -> None:
        """Cancel what has not started, wait for what is running, stop the workers."""
        with self._lock:
            self._closed = True
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)


class DaskRunner:
    """Runs requests on an existing Dask distributed cluster (``Client(address)``)."""

    def __init__(self, address: str, timeout_s: float = 30.0) -> None:
        self.address = address
        self.timeout_s = timeout_s

    def run(
        self, jobs: Sequence[tuple[K, dict[str, Any]]], stop: threading.Event | None = None
    ) -> Iterator[tuple[K, dict[str, Any]]]:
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
                fut = client.submit(solve, request, key=f"formation-{run_id}-{n}", pure=False)
                keys[fut.key] = key
                futures.append(fut)
            for fut in as_completed(futures):
                try:
                    result = fut.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker, a lost scheduler, ...
                    result = error_result(f"{type(exc).__name__}: {exc}")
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
    return LocalRunner(workers)


# --------------------------------------------------------------------------- the CLI batch


@dataclass
class BatchSummary:
    total: int
    computed: int
    skipped: int
    counts: dict[str, int]
    elapsed_s: float
    out: str
    changed: list[str] = field(default_factory=list)

    def line(self) -> str:
        counts = ", ".join(f"{k} {v}" for k, v in sorted(self.counts.items())) or "nothing"
        return (
            f"batch: {self.total} lines ({counts}); {self.computed} computed, "
            f"{self.skipped} already done; {self.elapsed_s:.1f} s; wrote {self.out}"
        )


def write_output(items: Sequence[BatchItem], store: Any, out_path: Path) -> Counter[str]:
    """Rewrite OUT.jsonl from the store, in input order, atomically (temp file, fsync, replace).
    Returns the counts per status."""
    rows = store.results()
    counts: Counter[str] = Counter()
    tmp = out_path.with_name(f".{out_path.name}.{os.getpid()}.tmp")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            for item in items:
                row = rows[item.id]
                fh.write(row.result + "\n")
                counts[row.status] += 1
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, out_path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return counts


def run_batch(
    input_path: str | Path,
    out_path: str | Path,
    *,
    db_path: str | Path | None = None,
    runner: Runner | None = None,
    progress: bool = False,
) -> BatchSummary:
    """Run every line of ``input_path`` not already in the database; write ``out_path``.

    Raises InvalidInputError if the input cannot be read or repeats an id; every line's own
    failure is a result line instead.
    """
    from tqdm import tqdm

    from api.jobs.store import ResultStore

    t0 = time.perf_counter()
    out = Path(out_path)
    items = read_batch(input_path)
    store = ResultStore(db_path or str(out) + ".sqlite")
    done = store.done_hashes()
    changed = [it for it in items if it.id in done and done[it.id] != it.input_hash]
    for it in changed[:MAX_CHANGED_LOGGED]:
        log.warning(
            "line %d (id %r) changed since its stored result; recomputing it", it.line_no, it.id
        )
    if len(changed) > MAX_CHANGED_LOGGED:
        log.warning(
            "%d more lines changed since their stored results; recomputing them",
            len(changed) - MAX_CHANGED_LOGGED,
        )
    store.forget([it.id for it in changed])
    changed_ids = {it.id for it in changed}
    todo = [it for it in items if it.id not in done or it.id in changed_ids]
    skipped = len(items) - len(todo)
    if skipped:
        log.info("%d of %d lines already done in %s", skipped, len(items), store.path)

    runner = runner or LocalRunner()
    screen = shutil.get_terminal_size()
    bar = tqdm(
        total=len(items),
        initial=skipped,
        unit="plan",
        disable=not progress,
        file=sys.stderr,
        # tqdm hides its bar on a terminal that reports a 0x0 size (a bare pty); shutil falls back
        ncols=screen.columns,
        nrows=screen.lines,
        smoothing=0.1,
    )
    try:
        by_id = {it.id: it for it in todo}
        jobs: list[tuple[str, dict[str, Any]]] = []
        for it in todo:
            early = it.early_result()
            if early is not None:
                store.record(it.id, it.input_hash, it.line_no, result_line(it.id, early))
                bar.update()
            else:
                assert it.request is not None
                jobs.append((it.id, it.request))
        for item_id, result in runner.run(jobs):
            it = by_id[item_id]
            store.record(it.id, it.input_hash, it.line_no, result_line(it.id, result))
            bar.update()
    finally:
        bar.close()
        runner.close()
    counts = write_output(items, store, out)
    return BatchSummary(
        total=len(items),
        computed=len(todo),
        skipped=skipped,
        counts=dict(counts),
        elapsed_s=time.perf_counter() - t0,
        out=str(out),
        changed=sorted(changed_ids),
    )


def cmd_batch(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise InvalidInputError("--workers", "must be at least 1")
    runner = make_runner(args.workers, args.scheduler)
    summary = run_batch(
        args.input, args.out, db_path=args.db, runner=runner, progress=sys.stderr.isatty()
    )
    print(summary.line())
    return 0


def register(subparsers: Any) -> None:
    """Add ``formation batch`` to the CLI (api.cli.SUBCOMMAND_MODULES)."""
    p = subparsers.add_parser(
        "batch",
        help="plan every request of a JSONL file (resumable)",
        description=(
            "One request (CONTRACT.md) per input line, one plan per output line with the line's "
            "id. Results are kept in SQLite as they finish; run the same command again after an "
            "interruption and it continues where it stopped."
        ),
    )
    p.add_argument("input", help="input JSONL: one request per line, optional string 'id'")
    p.add_argument("--out", required=True, help="output JSONL, rewritten at the end in input order")
    p.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: CPU count)"
    )
    p.add_argument(
        "--scheduler",
        default=None,
        help=f"Dask scheduler address tcp://HOST:PORT (default: ${SCHEDULER_ENV}; local if unset)",
    )
    p.add_argument("--db", default=None, help="SQLite results file (default: OUT path + .sqlite)")
    p.set_defaults(func=cmd_batch)


# --------------------------------------------------------------------------- the service's jobs


MAX_JOB_REQUESTS_DEFAULT = 10_000
NDJSON = "application/x-ndjson"


Check = Callable[[dict[str, Any], str], None]


def parse_requests(
    values: Sequence[tuple[int, Any]], label: Callable[[int], str], check: Check | None = None
) -> list[BatchItem]:
    """Strict parsing for the service: ``(line_no, decoded value)`` pairs, each of which must be
    a valid request (ids default to ``line_no``). Raises InvalidInputError naming
    ``label(line_no)`` and the field otherwise; ``check(request, prefix)`` may raise too (limits).
    """
    items = [parse_item(data, n) for n, data in values]
    for item in items:
        prefix = label(item.line_no)
        if item.invalid is not None:
            sub, reason = item.invalid
            raise InvalidInputError(prefix if sub == "line" else f"{prefix}.{sub}", reason)
        if check is not None and item.request is not None:
            check(item.request, prefix + ".")
    check_unique_ids(items, label, ".id")
    return items


def parse_job_body(
    body: bytes, content_type: str, limit: int, check: Check | None = None
) -> list[BatchItem]:
    """The items of a ``POST /jobs`` body: ``{"requests": [...]}`` (JSON; ids default to the
    1-based position) or JSON lines (``application/x-ndjson``; ids default to the line number).

    Raises :class:`MalformedBodyError` for a body that is not JSON, :class:`BatchTooLargeError`
    past ``limit`` requests, InvalidInputError naming the field for anything else invalid.
    """
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError:
        raise MalformedBodyError("is not UTF-8 text") from None
    if content_type.split(";")[0].strip().lower() in (NDJSON, "application/jsonl"):
        values: list[tuple[int, Any]] = []
        for n, line in enumerate(text.splitlines(), start=1):
            if not line.strip():
                continue
            try:
                values.append((n, json.loads(line)))
            except json.JSONDecodeError as exc:
                raise MalformedBodyError(f"line {n} is not valid JSON ({exc.msg})") from None
        if not values:
            raise InvalidInputError("body", "no requests (every line is blank)")
        if len(values) > limit:
            raise BatchTooLargeError(len(values), limit)
        return parse_requests(values, lambda n: f"line {n}", check)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MalformedBodyError(f"not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(data, dict) or set(data) != {"requests"}:
        raise InvalidInputError("body", 'must be an object {"requests": [...]} and nothing else')
    requests = data["requests"]
    if not isinstance(requests, list) or not requests:
        raise InvalidInputError("requests", "must be a non-empty list of requests")
    if len(requests) > limit:
        raise BatchTooLargeError(len(requests), limit)
    values = list(enumerate(requests, start=1))
    return parse_requests(values, lambda n: f"requests[{n - 1}]", check)


class BatchTooLargeError(InvalidInputError):
    """More requests than the service accepts in one job (HTTP 413)."""

    def __init__(self, count: int, limit: int) -> None:
        super().__init__("requests", f"{count} requests; the limit is {limit} per job")
        self.limit = limit


class MalformedBodyError(InvalidInputError):
    """The body is not JSON at all (HTTP 400)."""

    def __init__(self, reason: str) -> None:
        super().__init__("body", reason)


class JobManager:
    """The service's batch jobs: stored in a :class:`api.jobs.store.JobStore`, each run by its own
    background thread that feeds one shared :class:`LocalRunner`.

    A job's results are recorded as they finish, so a stopped or killed service loses nothing;
    :meth:`resume` (called once, at startup or on the first request) restarts unfinished jobs.
    """

    def __init__(
        self,
        jobs_dir: str | Path,
        *,
        workers: int | None = None,
        max_requests: int = MAX_JOB_REQUESTS_DEFAULT,
        runner: Runner | None = None,
    ) -> None:
        from api.jobs.store import JobStore

        self.store = JobStore(jobs_dir)
        self.max_requests = max_requests
        self.runner: Runner = runner or LocalRunner(workers)
        self._threads: dict[str, threading.Thread] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._resumed = False
        _LIVE_MANAGERS.add(self)

    def submit(self, items: Sequence[BatchItem]) -> str:
        """Store a queued job with these (valid) items and start it; return its id."""
        from api.jobs.store import JobItem

        rows = [
            JobItem(it.line_no, it.id, it.input_hash, json.dumps(it.request, sort_keys=True))
            for it in items
        ]
        job_id = self.store.create(rows)
        log.info("job %s queued with %d requests", job_id, len(rows))
        self._start(job_id)
        return job_id

    def resume(self) -> list[str]:
        """Start every queued or running job of the store that has no thread; return their ids."""
        with self._lock:
            self._resumed = True
        started = [job_id for job_id in self.store.unfinished() if self._start(job_id)]
        if started:
            log.info("resumed %d unfinished job(s): %s", len(started), ", ".join(started))
        return started

    def ensure_resumed(self) -> None:
        """:meth:`resume` once per manager (the lazy alternative to calling it at startup)."""
        if not self._resumed:
            self.resume()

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
            jobs = [(item_id, json.loads(it.request)) for item_id, it in todo.items()]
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
        _LIVE_MANAGERS.discard(self)


_LIVE_MANAGERS: weakref.WeakSet[JobManager] = weakref.WeakSet()


def _stop_live_managers() -> None:
    # At interpreter exit concurrent.futures runs every queued call before letting the process
    # end, which for a big job means a service that will not stop. Unfinished jobs are resumed
    # on the next start instead, so cancel what is queued first.
    for manager in list(_LIVE_MANAGERS):
        manager.shutdown(timeout_s=5.0)


# threading's exit hooks run last-registered first, and concurrent.futures.process registered its
# own when it was imported above: this one runs before it. (Private API; atexit is the fallback,
# which runs too late to cancel but still stops the threads.)
getattr(threading, "_register_atexit", atexit.register)(_stop_live_managers)
