"""SQLite storage for batch results: the durability layer under ``formation batch`` and ``/jobs``.

Two stores share one discipline. Every finished result is one ``INSERT OR IGNORE`` in its own
transaction, keyed by its id, so a process killed at any moment (SIGKILL included) leaves only
whole rows behind, a result is never written twice, and a restart skips what is already done.
The database runs in WAL mode so readers (progress, streaming results) never block the writer.

- :class:`ResultStore` is the CLI's file (``OUT.jsonl.sqlite`` by default), table ``results``.
- :class:`JobStore` is the service's file (``$FORMATION_JOBS_DIR/jobs.sqlite``): tables ``jobs``,
  ``job_items`` (each job's inputs, stored in batches as the body is parsed, and each input's
  claim: owner and lease) and ``job_results``. A result and its input's ``done`` flag are one
  transaction, so every input is recorded exactly once whichever server ran it.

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
from api.pipeline.errors import (
    LimitExceededError,
    QueueFullError,
    StorageError,
    StorageFullError,
)

log = logging.getLogger(__name__)

#: Job states, in the order a job passes through them (``receiving``: its items are being
#: stored; no one sees or runs it yet).
JOB_STATES = ("receiving", "queued", "running", "done", "failed")


def storage_error(path: Path, exc: sqlite3.Error) -> StorageError:
    """The :class:`StorageError` (or :class:`StorageFullError`) that reports ``exc``."""
    text = str(exc)
    if "full" in text.lower() or getattr(exc, "sqlite_errorcode", None) == 13:  # SQLITE_FULL
        return StorageFullError(
            str(path), f"the disk is full ({text}); nothing new is stored until space returns", 30
        )
    if "locked" in text.lower() or "busy" in text.lower():
        return StorageError(str(path), f"the job store is busy ({text})", 1)
    return StorageError(str(path), f"the job store failed ({text})")


@contextmanager
def connect(path: Path) -> Iterator[sqlite3.Connection]:
    """An autocommit connection (each statement its own transaction unless BEGIN is issued).

    SQLite's own errors (a full disk, a lock held past the timeout, a damaged file, I/O) leave
    as :class:`StorageError`: the service answers them 507 or 503, never 500."""
    try:
        conn = sqlite3.connect(path, timeout=30.0, isolation_level=None)
    except sqlite3.Error as exc:
        raise storage_error(path, exc) from exc
    try:
        # NORMAL in WAL mode: a committed transaction survives a killed process; only a power
        # loss can roll back the last few, and never corrupts the file.
        conn.execute("PRAGMA synchronous=NORMAL")
        conn.execute("PRAGMA busy_timeout=30000")
        yield conn
    except (sqlite3.OperationalError, sqlite3.DatabaseError) as exc:
        if conn.in_transaction:
            try:
                conn.execute("ROLLBACK")
            except sqlite3.Error:
                pass
        raise storage_error(path, exc) from exc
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


_JOBS_TABLES = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    status TEXT NOT NULL,
    total INT NOT NULL,
    created REAL NOT NULL,
    updated REAL NOT NULL,
    error TEXT,
    done INT NOT NULL DEFAULT 0,
    finished REAL
);
CREATE TABLE IF NOT EXISTS job_items (
    job_id TEXT NOT NULL REFERENCES jobs(id),
    line_no INT NOT NULL,
    id TEXT NOT NULL,
    input_hash TEXT NOT NULL,
    request TEXT NOT NULL,
    done INT NOT NULL DEFAULT 0,
    owner TEXT,
    lease_until REAL,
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
    owner TEXT,
    PRIMARY KEY (job_id, id)
);
"""
#: Columns added since the first version of the file: (table, column, declaration).
_ADDED_COLUMNS = (
    ("jobs", "done", "INT NOT NULL DEFAULT 0"),
    ("jobs", "finished", "REAL"),
    ("job_items", "done", "INT NOT NULL DEFAULT 0"),
    ("job_items", "owner", "TEXT"),
    ("job_items", "lease_until", "REAL"),
    ("job_results", "owner", "TEXT"),
)
_JOBS_INDEXES = """
CREATE INDEX IF NOT EXISTS job_items_pending ON job_items (job_id, done, line_no);
CREATE INDEX IF NOT EXISTS job_items_owner ON job_items (owner) WHERE owner IS NOT NULL;
CREATE INDEX IF NOT EXISTS jobs_status ON jobs (status, created);
CREATE INDEX IF NOT EXISTS jobs_created ON jobs (created, id);
"""

#: A job still ``receiving`` after this long was left by a server killed while storing its body.
STALE_RECEIVING_S = 600.0
#: Jobs the scheduler plans from; ``receiving`` ones are being stored and count against limits.
_RUNNABLE = "('queued', 'running')"
_UNFINISHED = "('receiving', 'queued', 'running')"


@dataclass(frozen=True)
class JobItem:
    """One stored input of a job: ``request`` is the (validated) request's JSON text, or
    ``null`` for an input that is not a valid request (stored answered, never planned)."""

    line_no: int
    id: str
    input_hash: str
    request: str


@dataclass(frozen=True)
class ClaimedItem:
    """An input claimed by one scheduler (its ``owner``) until its lease runs out."""

    job_id: str
    item: JobItem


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
    finished: float | None = None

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
            "finished": self.finished,
        }


def _migrate(conn: sqlite3.Connection) -> None:
    """Add the columns a file made by an earlier version lacks (the older items' ``done`` flags
    are then set from their results)."""
    for table, column, decl in _ADDED_COLUMNS:
        have = {row[1] for row in conn.execute(f"PRAGMA table_info({table})")}
        if column not in have:
            conn.execute(f"ALTER TABLE {table} ADD COLUMN {column} {decl}")
            if (table, column) == ("job_items", "done"):
                conn.execute(
                    "UPDATE job_items SET done = 1 WHERE EXISTS (SELECT 1 FROM job_results r "
                    "WHERE r.job_id = job_items.job_id AND r.id = job_items.id)"
                )
            if (table, column) == ("jobs", "done"):
                conn.execute(
                    "UPDATE jobs SET done = (SELECT COUNT(*) FROM job_results r "
                    "WHERE r.job_id = jobs.id)"
                )
            if (table, column) == ("jobs", "finished"):
                conn.execute(
                    "UPDATE jobs SET finished = updated WHERE status IN ('done', 'failed')"
                )


class JobStore:
    """Jobs of the service, their inputs and their results, in ``<jobs_dir>/jobs.sqlite``.

    Several server processes may share one file. Each input is claimed by one scheduler at a time
    (:meth:`claim`, under SQLite's write lock) with a lease its owner renews (:meth:`renew`); a
    lease that runs out (its server was killed) makes the input claimable again. A result is
    recorded at most once (:meth:`record` marks the input done in the same transaction).
    """

    def __init__(self, jobs_dir: str | Path) -> None:
        self.dir = Path(jobs_dir)
        self.path = self.dir / "jobs.sqlite"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.check()
        with connect(self.path) as conn:
            # Pages of deleted jobs go back to the file system (:meth:`delete`); this takes
            # effect only in a new file (an older one keeps its mode until a VACUUM).
            conn.execute("PRAGMA auto_vacuum=INCREMENTAL")
            mode = conn.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                log.warning("%s: SQLite refused WAL mode (got %s)", self.path, mode)
            conn.execute("BEGIN IMMEDIATE")
            for statement in _JOBS_TABLES.split(";"):
                if statement.strip():
                    conn.execute(statement)
            _migrate(conn)
            for statement in _JOBS_INDEXES.split(";"):
                if statement.strip():
                    conn.execute(statement)
            conn.execute("COMMIT")
        # One connection held open for the store's life: when the last connection to a WAL file
        # closes, SQLite checkpoints and removes the WAL, which made every short-lived
        # operation's connection pay a checkpoint (10x slower claims and records).
        self._keeper: sqlite3.Connection | None = sqlite3.connect(
            self.path, check_same_thread=False
        )
        self._keeper.execute("SELECT COUNT(*) FROM jobs").fetchone()

    def check(self) -> None:
        """SQLite's ``quick_check`` of the file (a new file passes): raise StorageError naming
        the file when it is damaged, so the service refuses to start on it rather than answer
        500 later."""
        if not self.path.exists():
            return
        damaged = (
            "is damaged ({}); stop every server on it, move it aside (with its -wal and -shm "
            "files) and start again, or restore it from a copy"
        )
        try:
            with connect(self.path) as conn:
                rows = [r[0] for r in conn.execute("PRAGMA quick_check(5)").fetchall()]
        except StorageError as exc:
            raise StorageError(str(self.path), damaged.format(exc.reason)) from exc
        if rows != ["ok"]:
            raise StorageError(str(self.path), damaged.format("; ".join(map(str, rows))))

    def close(self) -> None:
        """Close the connection held open (the store keeps working, only slower)."""
        if self._keeper is not None:
            self._keeper.close()
            self._keeper = None

    # --- a job's life: reserve, add its items, open; or create all at once ----------------------

    def reserve(
        self, total: int, *, max_jobs: int | None = None, max_requests: int | None = None
    ) -> str:
        """A new job, ``receiving`` its ``total`` items (not yet run), counted against the limits
        at once so concurrent submissions (any process) cannot overshoot them; return its id.

        Raises QueueFullError (429) when ``max_jobs`` unfinished jobs exist or the requests not
        yet planned would go past ``max_requests``; LimitExceededError when ``total`` alone does.
        """
        if max_requests is not None and total > max_requests:
            raise LimitExceededError(
                "requests",
                f"{total} requests; at most {max_requests} may wait at once "
                "(FORMATION_MAX_QUEUED_REQUESTS)",
            )
        job_id = uuid.uuid4().hex
        now = time.time()
        with connect(self.path) as conn:
            conn.execute("BEGIN IMMEDIATE")
            try:
                jobs, pending = conn.execute(
                    f"SELECT COUNT(*), COALESCE(SUM(total - done), 0) FROM jobs "
                    f"WHERE status IN {_UNFINISHED}"
                ).fetchone()
                if max_jobs is not None and jobs >= max_jobs:
                    raise QueueFullError(
                        "jobs",
                        f"{jobs} unfinished jobs; at most {max_jobs} (FORMATION_MAX_QUEUED_JOBS)",
                    )
                if max_requests is not None and pending + total > max_requests:
                    raise QueueFullError(
                        "requests",
                        f"{pending} requests wait already and this job adds {total}; at most "
                        f"{max_requests} (FORMATION_MAX_QUEUED_REQUESTS)",
                    )
                conn.execute(
                    "INSERT INTO jobs (id, status, total, created, updated) VALUES (?, ?, ?, ?, ?)",
                    (job_id, "receiving", total, now, now),
                )
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")
        return job_id

    def add_items(
        self,
        job_id: str,
        items: Iterable[JobItem],
        answered: Iterable[tuple[JobItem, PlanResponse]] = (),
    ) -> None:
        """Store a batch of a receiving job's inputs, in one transaction; ``answered`` inputs
        (those that are not valid requests) are stored done, with their result line."""
        answered = list(answered)
        with connect(self.path) as conn:
            conn.execute("BEGIN IMMEDIATE")
            conn.executemany(
                "INSERT INTO job_items (job_id, line_no, id, input_hash, request) "
                "VALUES (?, ?, ?, ?, ?)",
                [(job_id, it.line_no, it.id, it.input_hash, it.request) for it in items],
            )
            conn.executemany(
                "INSERT INTO job_items (job_id, line_no, id, input_hash, request, done) "
                "VALUES (?, ?, ?, ?, ?, 1)",
                [(job_id, it.line_no, it.id, it.input_hash, it.request) for it, _ in answered],
            )
            conn.executemany(
                "INSERT INTO job_results (job_id, id, input_hash, line_no, result, status) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                [
                    (job_id, it.id, it.input_hash, it.line_no, encode(res), res.status)
                    for it, res in answered
                ],
            )
            if answered:
                conn.execute(
                    "UPDATE jobs SET done = done + ? WHERE id = ?", (len(answered), job_id)
                )
            conn.execute("COMMIT")

    def open(self, job_id: str) -> int:
        """A received job becomes ``queued`` (schedulers see it now), or ``done`` if every input
        is already answered; return its item count."""
        with connect(self.path) as conn:
            conn.execute("BEGIN IMMEDIATE")
            total, pending = conn.execute(
                "SELECT COUNT(*), COALESCE(SUM(1 - done), 0) FROM job_items WHERE job_id = ?",
                (job_id,),
            ).fetchone()
            now = time.time()
            if pending:
                conn.execute(
                    "UPDATE jobs SET status = 'queued', total = ?, updated = ? WHERE id = ?",
                    (total, now, job_id),
                )
            else:
                conn.execute(
                    "UPDATE jobs SET status = 'done', total = ?, updated = ?, finished = ? "
                    "WHERE id = ?",
                    (total, now, now, job_id),
                )
            conn.execute("COMMIT")
        return int(total)

    def create(self, items: list[JobItem]) -> str:
        """Store a new queued job with all its inputs (no limits); return its id."""
        job_id = self.reserve(len(items))
        self.add_items(job_id, items)
        self.open(job_id)
        return job_id

    def delete(self, job_id: str) -> bool:
        """Delete a job, its inputs and its results in one transaction; False if there was none."""
        with connect(self.path) as conn:
            conn.execute("BEGIN IMMEDIATE")
            conn.execute("DELETE FROM job_results WHERE job_id = ?", (job_id,))
            conn.execute("DELETE FROM job_items WHERE job_id = ?", (job_id,))
            cur = conn.execute("DELETE FROM jobs WHERE id = ?", (job_id,))
            conn.execute("COMMIT")
            # Give the freed pages back (executescript steps the pragma to its end), and the
            # WAL's: without a checkpoint it stays at its peak (101 MB seen) after every delete.
            conn.executescript("PRAGMA incremental_vacuum;")
            conn.execute("PRAGMA busy_timeout=1000")
            try:
                conn.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()
            except sqlite3.OperationalError:
                pass  # a reader in the way: the next delete (or SQLite's own checkpoint) does it
            return cur.rowcount == 1

    def expired(self, ttl_s: float, now: float | None = None) -> list[str]:
        """Ids of jobs finished more than ``ttl_s`` ago, and of receiving jobs left behind."""
        now = time.time() if now is None else now
        with connect(self.path) as conn:
            rows = conn.execute(
                "SELECT id FROM jobs WHERE (status IN ('done', 'failed') AND finished < ?) "
                "OR (status = 'receiving' AND updated < ?)",
                (now - ttl_s, now - STALE_RECEIVING_S),
            ).fetchall()
        return [r[0] for r in rows]

    def set_error(self, job_id: str, error: str | None) -> None:
        """Say (or, with None, stop saying) why a job waits, its status unchanged."""
        with connect(self.path) as conn:
            conn.execute(
                "UPDATE jobs SET error = ?, updated = ? WHERE id = ?", (error, time.time(), job_id)
            )

    def set_status(self, job_id: str, status: str, error: str | None = None) -> None:
        if status not in JOB_STATES:
            raise ValueError(f"unknown job status {status!r}")
        now = time.time()
        finished = now if status in ("done", "failed") else None
        with connect(self.path) as conn:
            conn.execute(
                "UPDATE jobs SET status = ?, error = ?, updated = ?, finished = ? WHERE id = ?",
                (status, error, now, finished, job_id),
            )

    # --- scheduling: claims with leases ---------------------------------------------------------

    def claim(
        self, owner: str, count: int, lease_s: float, after: tuple[float, str] | None = None
    ) -> tuple[list[ClaimedItem], tuple[float, str] | None]:
        """Claim up to ``count`` unclaimed inputs for ``owner`` until ``lease_s`` from now,
        round-robin over the runnable jobs (oldest first, starting after the job keyed
        ``after`` = (created, id)): one input of each job in turn, so no job waits behind a
        long one. Returns the claims (in order) and the key of the last job served.

        One write transaction: two schedulers (in any processes) never claim the same input.
        """
        if count <= 0:
            return [], after
        now = time.time()
        with connect(self.path) as conn:
            # An idle server asks often: a read first, so it takes the write lock only for work.
            if not conn.execute(
                f"SELECT 1 FROM jobs WHERE status IN {_RUNNABLE} LIMIT 1"
            ).fetchone():
                return [], after
            conn.execute("BEGIN IMMEDIATE")
            try:
                jobs = conn.execute(
                    f"SELECT created, id FROM jobs WHERE status IN {_RUNNABLE} ORDER BY created, id"
                ).fetchall()
                if after is not None:
                    later = [j for j in jobs if tuple(j) > after]
                    jobs = later + [j for j in jobs if tuple(j) <= after]
                candidates: list[tuple[tuple[float, str], list[int]]] = []
                for created, job_id in jobs:
                    lines = conn.execute(
                        "SELECT line_no FROM job_items WHERE job_id = ? AND done = 0 "
                        "AND (owner IS NULL OR lease_until < ?) ORDER BY line_no LIMIT ?",
                        (job_id, now, count),
                    ).fetchall()
                    if lines:
                        candidates.append(((created, job_id), [r[0] for r in lines]))
                chosen: list[tuple[str, int]] = []
                last = after
                depth = 0
                while len(chosen) < count and any(depth < len(c[1]) for c in candidates):
                    for key, lines_of in candidates:
                        if depth < len(lines_of) and len(chosen) < count:
                            chosen.append((key[1], lines_of[depth]))
                            last = key
                    depth += 1
                claims = []
                for job_id, line_no in chosen:
                    conn.execute(
                        "UPDATE job_items SET owner = ?, lease_until = ? "
                        "WHERE job_id = ? AND line_no = ?",
                        (owner, now + lease_s, job_id, line_no),
                    )
                    row = conn.execute(
                        "SELECT line_no, id, input_hash, request FROM job_items "
                        "WHERE job_id = ? AND line_no = ?",
                        (job_id, line_no),
                    ).fetchone()
                    claims.append(ClaimedItem(job_id, JobItem(*row)))
                for job_id in {job_id for job_id, _ in chosen}:
                    conn.execute(
                        "UPDATE jobs SET status = 'running', updated = ? "
                        "WHERE id = ? AND status = 'queued'",
                        (now, job_id),
                    )
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")
        return claims, last

    def renew(self, owner: str, lease_s: float) -> set[tuple[str, int]]:
        """Extend every lease ``owner`` holds; return the (job_id, line_no) it still holds (an
        input of a deleted job, or one another owner took over, is no longer among them)."""
        with connect(self.path) as conn:
            conn.execute("BEGIN IMMEDIATE")
            conn.execute(
                "UPDATE job_items SET lease_until = ? WHERE owner = ? AND done = 0",
                (time.time() + lease_s, owner),
            )
            rows = conn.execute(
                "SELECT job_id, line_no FROM job_items WHERE owner = ? AND done = 0", (owner,)
            ).fetchall()
            conn.execute("COMMIT")
        return {(r[0], r[1]) for r in rows}

    def release(self, owner: str, keys: Iterable[tuple[str, int]] | None = None) -> int:
        """Give up the unfinished claims of ``owner`` (all of them, a scheduler stopping, or those
        of ``keys`` = (job_id, line_no)); return how many."""
        free = "UPDATE job_items SET owner = NULL, lease_until = NULL WHERE owner = ? AND done = 0"
        with connect(self.path) as conn:
            if keys is None:
                return conn.execute(free, (owner,)).rowcount
            conn.execute("BEGIN IMMEDIATE")
            n = sum(
                conn.execute(free + " AND job_id = ? AND line_no = ?", (owner, *key)).rowcount
                for key in keys
            )
            conn.execute("COMMIT")
            return n

    def record(
        self, job_id: str, item: JobItem, result: PlanResponse, owner: str | None = None
    ) -> bool:
        """Store one result line and mark its input done, in one transaction (the job is done
        with its last one). False, and nothing stored, if the input is already done or gone (its
        job was deleted)."""
        text = encode(result)
        now = time.time()
        with connect(self.path) as conn:
            conn.execute("BEGIN IMMEDIATE")
            cur = conn.execute(
                "UPDATE job_items SET done = 1, owner = NULL, lease_until = NULL "
                "WHERE job_id = ? AND line_no = ? AND done = 0",
                (job_id, item.line_no),
            )
            if cur.rowcount != 1:
                conn.execute("ROLLBACK")
                return False
            conn.execute(
                "INSERT OR IGNORE INTO job_results "
                "(job_id, id, input_hash, line_no, result, status, owner) "
                "VALUES (?, ?, ?, ?, ?, ?, ?)",
                (job_id, item.id, item.input_hash, item.line_no, text, result.status, owner),
            )
            conn.execute("UPDATE jobs SET done = done + 1, updated = ? WHERE id = ?", (now, job_id))
            left = conn.execute(
                "SELECT 1 FROM job_items WHERE job_id = ? AND done = 0 LIMIT 1", (job_id,)
            ).fetchone()
            if left is None:
                conn.execute(
                    f"UPDATE jobs SET status = 'done', finished = ? "
                    f"WHERE id = ? AND status IN {_RUNNABLE}",
                    (now, job_id),
                )
            conn.execute("COMMIT")
        return True

    # --- reading ----------------------------------------------------------------------------------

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

    def _infos(self, conn: sqlite3.Connection, rows: list[Any]) -> list[JobInfo]:
        counts: dict[str, dict[str, int]] = {r[0]: {} for r in rows}
        if rows:
            marks = ",".join("?" * len(rows))
            for job_id, status, n in conn.execute(
                f"SELECT job_id, status, COUNT(*) FROM job_results WHERE job_id IN ({marks}) "
                "GROUP BY job_id, status",
                [r[0] for r in rows],
            ):
                counts[job_id][status] = n
        return [
            JobInfo(
                id=r[0],
                status=r[1],
                total=r[2],
                done=sum(counts[r[0]].values()),
                counts=dict(sorted(counts[r[0]].items())),
                created=r[3],
                updated=r[4],
                error=r[5],
                finished=r[6],
            )
            for r in rows
        ]

    _COLUMNS = "id, status, total, created, updated, error, finished"

    def info(self, job_id: str) -> JobInfo | None:
        """A job's progress; None if there is no such job (or it is still being received)."""
        with connect(self.path) as conn:
            row = conn.execute(
                f"SELECT {self._COLUMNS} FROM jobs WHERE id = ? AND status != 'receiving'",
                (job_id,),
            ).fetchone()
            return None if row is None else self._infos(conn, [row])[0]

    def page(self, limit: int, before: tuple[float, str] | None = None) -> list[JobInfo]:
        """Up to ``limit`` jobs, newest first, those older than the job keyed ``before``
        = (created, id) when given (keyset pagination: stable while jobs come and go)."""
        where, args = "status != 'receiving'", []
        if before is not None:
            where += " AND (created, id) < (?, ?)"
            args = [before[0], before[1]]
        with connect(self.path) as conn:
            rows = conn.execute(
                f"SELECT {self._COLUMNS} FROM jobs WHERE {where} "
                "ORDER BY created DESC, id DESC LIMIT ?",
                [*args, limit],
            ).fetchall()
            return self._infos(conn, rows)

    def unfinished(self) -> list[str]:
        """Ids of queued or running jobs, oldest first (the ones to resume after a restart)."""
        with connect(self.path) as conn:
            rows = conn.execute(
                f"SELECT id FROM jobs WHERE status IN {_RUNNABLE} ORDER BY created"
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
