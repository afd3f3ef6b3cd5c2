"""Storage faults under the job store (issue 23 items 6 and 9): a full disk is a 507 problem and
the job says why it waits, results are recorded once space returns without a restart, a damaged
file stops start-up naming it, and the WAL is given back after deletes.

The full disk is SQLite's own error (``database or disk is full``) raised at the store's
boundary (every write statement of :func:`api.jobs.store.connect`), while the test says so."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from api.jobs import store as store_module
from api.jobs.store import JobItem, JobStore
from api.pipeline.errors import StorageError, StorageFullError
from tests.servers import ROOT, free_port
from tests.test_jobs import make_app, result_lines
from tests.test_jobs_bounded import GatedPool, manager_on, rotations

WRITES = ("INSERT", "UPDATE", "DELETE", "BEGIN IMMEDIATE", "REPLACE")


class _FullDisk:
    """A connection whose writes fail as on a full disk while ``full`` is set."""

    def __init__(self, conn: sqlite3.Connection, full: threading.Event) -> None:
        self._conn = conn
        self._full = full

    def execute(self, sql: str, *args: Any) -> sqlite3.Cursor:
        if self._full.is_set() and sql.lstrip().upper().startswith(WRITES):
            raise sqlite3.OperationalError("database or disk is full")
        return self._conn.execute(sql, *args)

    def executemany(self, sql: str, *args: Any) -> sqlite3.Cursor:
        if self._full.is_set():
            raise sqlite3.OperationalError("database or disk is full")
        return self._conn.executemany(sql, *args)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._conn, name)


@pytest.fixture
def full_disk(monkeypatch: pytest.MonkeyPatch) -> threading.Event:
    full = threading.Event()
    real = store_module.connect.__wrapped__  # type: ignore[attr-defined]

    @contextmanager
    def connect(path: Path) -> Iterator[Any]:
        with contextmanager(real)(path) as conn:
            yield _FullDisk(conn, full)

    monkeypatch.setattr(store_module, "connect", connect)
    return full


def _wait(predicate: Any, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def test_a_full_disk_is_507_the_job_says_why_and_resumes_when_space_returns(
    tmp_path: Path, full_disk: threading.Event
) -> None:
    pool = GatedPool(open_gate=False)
    with manager_on(tmp_path, pool, lease_s=2.0) as manager:
        client = TestClient(make_app(manager))
        answer = client.post("/jobs", json={"requests": rotations(3)})
        assert answer.status_code == 202, answer.text
        job = answer.json()["id"]
        _wait(lambda: client.get(f"/jobs/{job}").json()["status"] == "running")
        full_disk.set()
        pool.gate.set()  # the plans finish while nothing can be stored
        _wait(lambda: bool(client.get(f"/jobs/{job}").json()["error"]))
        info = client.get(f"/jobs/{job}").json()
        # Before: the job stayed `running` with no error, and stopped at 2/3 until a restart.
        assert info["status"] == "running" and "disk is full" in info["error"], info
        refused = client.post("/jobs", json={"requests": rotations(1, start=10)})
        assert refused.status_code == 507, refused.text  # before: 500
        assert refused.headers["content-type"] == "application/problem+json"
        assert int(refused.headers["retry-after"]) >= 1
        assert refused.json()["errors"][0]["field"] == "jobs"
        time.sleep(3.0)  # past the lease: the results wait here, their claims held
        full_disk.clear()  # space returns
        _wait(lambda: client.get(f"/jobs/{job}").json()["status"] == "done")
        info = client.get(f"/jobs/{job}").json()
        assert info["done"] == 3 and info["error"] is None, info
        assert len(result_lines(client, job)) == 3
        assert sum(pool.ran.values()) == 3  # each request planned once
        again = client.post("/jobs", json={"requests": rotations(1, start=20)})
        assert again.status_code == 202


def test_a_damaged_store_stops_start_up_naming_the_file(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    store.create([JobItem(n, str(n), "h", "{}" + " " * 2000) for n in range(1, 200)])
    store.close()
    path = tmp_path / "jobs.sqlite"
    with sqlite3.connect(path) as conn:
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    data = bytearray(path.read_bytes())
    page = 4096
    for offset in range(3 * page, min(len(data), 12 * page)):  # trash some pages, not the header
        data[offset] = 0x5A
    path.write_bytes(bytes(data))
    with pytest.raises(StorageError) as raised:
        JobStore(tmp_path)
    assert str(path) in str(raised.value) and "damaged" in str(raised.value)
    # The service says so and exits, instead of a green /healthz and a 500 on GET /jobs.
    done = subprocess.run(
        [sys.executable, "-m", "api.cli", "serve", "--port", str(free_port())],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
        env={**__import__("os").environ, "FORMATION_JOBS_DIR": str(tmp_path),
             "FORMATION_POOL_SIZE": "1"},
    )  # fmt: skip
    assert done.returncode != 0
    assert str(path) in done.stderr and "damaged" in done.stderr


def test_the_wal_is_given_back_after_deletes(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    wal = tmp_path / "jobs.sqlite-wal"
    ids = [
        store.create([JobItem(n, str(n), "h", "x" * 4000) for n in range(1, 300)]) for _ in range(5)
    ]
    assert wal.stat().st_size > 1_000_000
    for job_id in ids:
        assert store.delete(job_id)
    # Before: the WAL stayed at its peak after every job was deleted.
    assert wal.stat().st_size < 100_000, wal.stat().st_size
    store.close()


def test_storage_errors_name_the_file_and_a_full_disk_is_its_own_kind(tmp_path: Path) -> None:
    full = store_module.storage_error(
        tmp_path, sqlite3.OperationalError("database or disk is full")
    )
    locked = store_module.storage_error(tmp_path, sqlite3.OperationalError("database is locked"))
    assert isinstance(full, StorageFullError) and not isinstance(locked, StorageFullError)
    assert str(tmp_path) in str(full) and str(tmp_path) not in full.reason
