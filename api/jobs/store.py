"""SQLite storage for batch results: the durability layer under ``formation batch`` and ``/jobs``.

Two stores share one discipline. Every finished result is one ``INSERT OR IGNORE`` in its own
transaction, keyed by its id, so a process killed at any moment (SIGKILL included) leaves only
whole rows behind, a result is never written twice, and a restart skips what is already done.
The database runs in WAL mode so readers (progress, streaming results) never block the writer.

- :class:`ResultStore` is the CLI's file (``OUT.jsonl.sqlite`` by default), table ``results``.
- :class:`JobStore` is the service's file (``$FORMATION_JOBS_DIR/jobs.sqlite``): tables ``jobs``,
  ``job_items`` (each job's inputs, stored with the job in one transaction) and ``job_results``.

Connections are opened per operation: cheap for SQLite, and safe across the service's threads.
"""

from __future__ import annotations

import logging
import sqlite3
import time
import uuid
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from api.contract.encode import encode
from api.contract.schemas import PlanResponse

log = logging.getLogger(__name__)

#: Job states, in the order a job passes through them.
JOB_STATES = ("queued", "running", "done", "failed")


@contextmanager
def connect(path: Path) -> Iterator[sqlite3.Connection]:
    """An autocommit connection (each statement its own transaction unless BEGIN is issued)."""
    conn = sqlite3.connect(path, timeout=30.0, isolation_level=None)
    try:
        # NORMAL in WAL mode: a committed transaction survives a killed process; only a power
        # loss can roll back the last few, and never corrupts the file.
        conn.execute("PRAGMA synchronous=NORMAL")
        conn.execute("PRAGMA busy_timeout=30000")
        yield conn
    finally:
        conn.close()


def _init(path: Path, schema: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with connect(path) as conn:
        mode = conn.execute("PRAGMA journal_mode=WAL").fetchone()[0]
        if str(mode).lower() != "wal":
            log.warning("%s: SQLite refused WAL mode (got %s)", path, mode)
        conn.executescript(schema)


@dataclass(frozen=True)
class StoredResult:
    """One stored row: ``result`` is the canonical JSON text of the result line."""

    id: str
    input_hash: str
    line_no: int
    result: str
    status: str


_RESULTS_SCHEMA = """
CREATE TABLE IF NOT EXISTS results (
    id TEXT PRIMARY KEY,
    input_hash TEXT NOT NULL,
    line_no INT NOT NULL,
    result TEXT NOT NULL,
    status TEXT NOT NULL
);
"""


class ResultStore:
    """The results of one batch file, keyed by line id (the CLI's store)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        _init(self.path, _RESULTS_SCHEMA)

    def done_hashes(self) -> dict[str, str]:
        """``{id: input_hash}`` of every stored result."""
        with connect(self.path) as conn:
            return dict(conn.execute("SELECT id, input_hash FROM results").fetchall())

    def record(self, item_id: str, input_hash: str, line_no: int, result: PlanResponse) -> bool:
        """Store one result line in its own transaction; False if the id was already stored."""
        text = encode(result)
        with connect(self.path) as conn:
            cur = conn.execute(
                "INSERT OR IGNORE INTO results (id, input_hash, line_no, result, status) "
                "VALUES (?, ?, ?, ?, ?)",
                (item_id, input_hash, line_no, text, result.status),
            )
            return cur.rowcount == 1

    def forget(self, ids: Iterable[str]) -> None:
        """Delete the stored results of ``ids`` (their input changed), in one transaction."""
        with connect(self.path) as conn:
            conn.execute("BEGIN IMMEDIATE")
            conn.executemany("DELETE FROM results WHERE id = ?", [(i,) for i in ids])
            conn.execute("COMMIT")

    def results(self) -> dict[str, StoredResult]:
        with connect(self.path) as conn:
            rows = conn.execute(
                "SELECT id, input_hash, line_no, result, status FROM results"
            ).fetchall()
        return {r[0]: StoredResult(*r) for r in rows}

    def count(self) -> int:
        with connect(self.path) as conn:
            return int(conn.execute("SELECT COUNT(*) FROM results").fetchone()[0])


_JOBS_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    status TEXT NOT NULL,
    total INT NOT NULL,
    created REAL NOT NULL,
    updated REAL NOT NULL,
    error TEXT
);
CREATE TABLE IF NOT EXISTS job_items (
    job_id TEXT NOT NULL REFERENCES jobs(id),
    line_no INT NOT NULL,
    id TEXT NOT NULL,
    input_hash TEXT NOT NULL,
    request TEXT NOT NULL,
    PRIMARY KEY (job_id, line_no),
    UNIQUE (job_id, id)
);
CREATE TABLE IF NOT EXISTS job_results (
    job_id TEXT NOT NULL REFERENCES jobs(id),
    id TEXT NOT NULL,
    input_hash TEXT NOT NULL,
    line_no INT NOT NULL,
    result TEXT NOT NULL,
    status TEXT NOT NULL,
    PRIMARY KEY (job_id, id)
);
"""


@dataclass(frozen=True)
class JobItem:
    """One stored input of a job: ``request`` is the (validated) request's JSON text."""

    line_no: int
    id: str
    input_hash: str
    request: str


@dataclass(frozen=True)
class JobInfo:
    id: str
    status: str
    total: int
    done: int
    counts: dict[str, int]
    created: float
    updated: float
    error: str | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "status": self.status,
            "total": self.total,
            "done": self.done,
            "counts": self.counts,
            "created": self.created,
            "updated": self.updated,
            "error": self.error,
        }


class JobStore:
    """Jobs of the service, their inputs and their results, in ``<jobs_dir>/jobs.sqlite``."""

    def __init__(self, jobs_dir: str | Path) -> None:
        self.dir = Path(jobs_dir)
        self.path = self.dir / "jobs.sqlite"
        _init(self.path, _JOBS_SCHEMA)

    def create(self, items: list[JobItem]) -> str:
        """Store a new queued job with all its inputs in one transaction; return its id."""
        job_id = uuid.uuid4().hex
        now = time.time()
        with connect(self.path) as conn:
            conn.execute("BEGIN IMMEDIATE")
            conn.execute(
                "INSERT INTO jobs (id, status, total, created, updated) VALUES (?, ?, ?, ?, ?)",
                (job_id, "queued", len(items), now, now),
            )
            conn.executemany(
                "INSERT INTO job_items (job_id, line_no, id, input_hash, request) "
                "VALUES (?, ?, ?, ?, ?)",
                [(job_id, it.line_no, it.id, it.input_hash, it.request) for it in items],
            )
            conn.execute("COMMIT")
        return job_id

    def set_status(self, job_id: str, status: str, error: str | None = None) -> None:
        if status not in JOB_STATES:
            raise ValueError(f"unknown job status {status!r}")
        with connect(self.path) as conn:
            conn.execute(
                "UPDATE jobs SET status = ?, error = ?, updated = ? WHERE id = ?",
                (status, error, time.time(), job_id),
            )

    def items(self, job_id: str) -> list[JobItem]:
        with connect(self.path) as conn:
            rows = conn.execute(
                "SELECT line_no, id, input_hash, request FROM job_items "
                "WHERE job_id = ? ORDER BY line_no",
                (job_id,),
            ).fetchall()
        return [JobItem(*r) for r in rows]

    def done_ids(self, job_id: str) -> set[str]:
        with connect(self.path) as conn:
            rows = conn.execute("SELECT id FROM job_results WHERE job_id = ?", (job_id,))
            return {r[0] for r in rows.fetchall()}

    def record(self, job_id: str, item: JobItem, result: PlanResponse) -> bool:
        """Store one result line in its own transaction; False if it was already stored."""
        text = encode(result)
        with connect(self.path) as conn:
            cur = conn.execute(
                "INSERT OR IGNORE INTO job_results "
                "(job_id, id, input_hash, line_no, result, status) VALUES (?, ?, ?, ?, ?, ?)",
                (job_id, item.id, item.input_hash, item.line_no, text, result.status),
            )
            return cur.rowcount == 1

    def info(self, job_id: str) -> JobInfo | None:
        with connect(self.path) as conn:
            row = conn.execute(
                "SELECT id, status, total, created, updated, error FROM jobs WHERE id = ?",
                (job_id,),
            ).fetchone()
            if row is None:
                return None
            counts = dict(
                conn.execute(
                    "SELECT status, COUNT(*) FROM job_results WHERE job_id = ? GROUP BY status",
                    (job_id,),
                ).fetchall()
            )
        return JobInfo(
            id=row[0],
            status=row[1],
            total=row[2],
            done=sum(counts.values()),
            counts=dict(sorted(counts.items())),
            created=row[3],
            updated=row[4],
            error=row[5],
        )

    def unfinished(self) -> list[str]:
        """Ids of queued or running jobs, oldest first (the ones to resume after a restart)."""
        with connect(self.path) as conn:
            rows = conn.execute(
                "SELECT id FROM jobs WHERE status IN ('queued', 'running') ORDER BY created"
            ).fetchall()
        return [r[0] for r in rows]

    def iter_results(self, job_id: str, page: int = 200) -> Iterator[str]:
        """The stored result lines of a job in input order (whatever has finished so far).

        Reads page by page, each page on its own connection: the consumer (a streaming HTTP
        response) may resume the iterator on another thread, and no read stays open meanwhile.
        """
        last = 0
        while True:
            with connect(self.path) as conn:
                rows = conn.execute(
                    "SELECT line_no, result FROM job_results WHERE job_id = ? AND line_no > ? "
                    "ORDER BY line_no LIMIT ?",
                    (job_id, last, page),
                ).fetchall()
            for line_no, text in rows:
                last = line_no
                yield text
            if len(rows) < page:
                return
