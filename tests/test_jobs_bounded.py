"""The job queue is bounded and shared: 429 with Retry-After past the queue limits, listing and
cancelling jobs, expiry of finished ones, one scheduler thread however many jobs, fairness
between jobs, and several servers on one jobs folder running every request exactly once.

Most tests drive the manager with :class:`GatedPool`, a stand-in for the planning pool that runs
calls only when its gate is open and counts the calls that really ran; the fairness, thread and
multi-server tests use real planning processes and real ``formation serve`` processes.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import os
import queue
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from api.contract import schemas as s
from api.jobs.lines import parse_requests
from api.jobs.manager import JobLimits, JobManager
from api.jobs.runners import PoolRunner
from tests.servers import ROOT, free_port
from tests.test_jobs import PROBLEM, make_app, requests_for_job, result_lines, wait_done


class GatedPool:
    """Runs calls in order on ``size`` threads once ``gate`` is set; ``ran`` counts each call
    that really ran, keyed by its request (a cancelled call never runs)."""

    def __init__(self, size: int = 1, *, open_gate: bool = True, ran: Counter[str] | None = None):
        self.size = size
        self.gate = threading.Event()
        if open_gate:
            self.gate.set()
        self.ran: Counter[str] = Counter() if ran is None else ran
        self._lock = threading.Lock()
        self._tasks: queue.Queue[Any] = queue.Queue()
        self._threads = [threading.Thread(target=self._work, daemon=True) for _ in range(size)]
        for thread in self._threads:
            thread.start()

    def submit(
        self, fn: Callable[[s.TransformRequest], s.PlanResponse], payload: s.TransformRequest,
        timeout_s: float,
    ) -> cf.Future[s.PlanResponse]:  # fmt: skip
        future: cf.Future[s.PlanResponse] = cf.Future()
        self._tasks.put((future, fn, payload))
        return future

    def _work(self) -> None:
        while True:
            task = self._tasks.get()
            if task is None:
                return
            future, fn, payload = task
            self.gate.wait()
            if not future.set_running_or_notify_cancel():
                continue
            with self._lock:
                self.ran[payload.model_dump_json()] += 1
            try:
                future.set_result(fn(payload))
            except Exception as exc:  # noqa: BLE001 - handed to the caller
                future.set_exception(exc)

    def close(self) -> None:
        self.gate.set()
        for _ in self._threads:
            self._tasks.put(None)


def rotations(count: int, start: int = 0) -> list[dict[str, Any]]:
    """``count`` quick requests, all different (so a counter keyed by request counts each)."""
    return [
        {
            "start": {"polygon": {"n": 4, "radius": 1.0}},
            "target": {"elementary": {"rotate_deg": 1.0 + 0.25 * k}},
            "planner": {"time_limit_s": 5.0},
        }
        for k in range(start, start + count)
    ]


@contextmanager
def manager_on(jobs_dir: Path, pool: Any, **limits: Any) -> Iterator[JobManager]:
    manager = JobManager(jobs_dir, pool, JobLimits(**limits))
    try:
        yield manager
    finally:
        manager.shutdown()
        if isinstance(pool, GatedPool):
            pool.close()


def rows(jobs_dir: Path, table: str, job_id: str) -> int:
    column = "id" if table == "jobs" else "job_id"
    with sqlite3.connect(jobs_dir / "jobs.sqlite") as conn:
        query = f"SELECT COUNT(*) FROM {table} WHERE {column} = ?"
        return int(conn.execute(query, (job_id,)).fetchone()[0])


def post(client: TestClient, requests: list[dict[str, Any]]) -> httpx.Response:
    return client.post("/jobs", json={"requests": requests})


def assert_queue_full(resp: httpx.Response, field: str) -> None:
    assert resp.status_code == 429, resp.text
    assert resp.headers["content-type"].startswith(PROBLEM)
    assert int(resp.headers["retry-after"]) >= 1
    problem = resp.json()
    assert problem["type"].endswith("/queue-full")
    assert problem["errors"][0]["field"] == field


def test_past_max_queued_jobs_is_429_with_retry_after(tmp_path: Path) -> None:
    pool = GatedPool(open_gate=False)
    with manager_on(tmp_path / "jobs", pool, max_queued_jobs=2) as manager:
        client = TestClient(make_app(manager))
        first = post(client, rotations(1)).json()["id"]
        assert post(client, rotations(1, 1)).status_code == 202
        assert_queue_full(post(client, rotations(1, 2)), "jobs")
        listed = client.get("/jobs").json()["jobs"]
        assert len(listed) == 2  # the refused job was never stored
        pool.gate.set()  # the queued jobs run and finish: room again
        wait_done(client, first)
        deadline = time.monotonic() + 30
        while (resp := post(client, rotations(1, 3))).status_code == 429:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert resp.status_code == 202


def test_past_max_queued_requests_is_429_and_a_job_too_big_for_the_queue_413(
    tmp_path: Path,
) -> None:
    pool = GatedPool(open_gate=False)
    with manager_on(tmp_path / "jobs", pool, max_queued_requests=10) as manager:
        client = TestClient(make_app(manager))
        assert post(client, rotations(6)).status_code == 202
        assert_queue_full(post(client, rotations(5, 6)), "requests")
        assert post(client, rotations(4, 6)).status_code == 202  # exactly 10 waiting
        too_big = post(client, rotations(11))
        assert too_big.status_code == 413 and too_big.json()["errors"][0]["field"] == "requests"


def test_a_refused_body_stores_nothing(tmp_path: Path) -> None:
    pool = GatedPool(open_gate=False)
    jobs_dir = tmp_path / "jobs"
    with manager_on(jobs_dir, pool, max_queued_jobs=1) as manager:
        client = TestClient(make_app(manager))
        body = rotations(450)  # more than one insert batch is stored before the bad one
        body[3]["id"] = body[440]["id"] = "twice"  # a repeated id refuses the whole job
        resp = post(client, body)
        assert resp.status_code == 422 and resp.json()["errors"][0]["field"] == "requests[440].id"
        with sqlite3.connect(jobs_dir / "jobs.sqlite") as conn:
            assert conn.execute("SELECT COUNT(*) FROM job_items").fetchone()[0] == 0
            assert conn.execute("SELECT COUNT(*) FROM jobs").fetchone()[0] == 0
        assert post(client, rotations(1)).status_code == 202  # its reservation was given back


def test_jobs_are_listed_newest_first_a_page_at_a_time(tmp_path: Path) -> None:
    pool = GatedPool(open_gate=False)
    with manager_on(tmp_path / "jobs", pool) as manager:
        client = TestClient(make_app(manager))
        made = [post(client, rotations(1, k)).json()["id"] for k in range(5)]
        seen: list[str] = []
        cursor = None
        pages = 0
        while True:
            params: dict[str, Any] = {"limit": 2, **({"cursor": cursor} if cursor else {})}
            page = client.get("/jobs", params=params)
            assert page.status_code == 200, page.text
            body = page.json()
            assert len(body["jobs"]) <= 2
            assert all(job["status"] in ("queued", "running") for job in body["jobs"])
            seen += [job["id"] for job in body["jobs"]]
            pages += 1
            cursor = body["next_cursor"]
            if cursor is None:
                break
        assert seen == made[::-1] and pages == 3
        bad = client.get("/jobs", params={"cursor": "nonsense"})
        assert bad.status_code == 422 and bad.json()["errors"][0]["field"] == "cursor"


def test_delete_cancels_a_running_job_and_removes_it(tmp_path: Path) -> None:
    pool = GatedPool(open_gate=False)
    jobs_dir = tmp_path / "jobs"
    with manager_on(jobs_dir, pool) as manager:
        client = TestClient(make_app(manager))
        doomed = rotations(20)
        job_id = post(client, doomed).json()["id"]
        deadline = time.monotonic() + 10  # wait until the scheduler has claimed its first calls
        while client.get(f"/jobs/{job_id}").json()["status"] != "running":
            assert time.monotonic() < deadline
            time.sleep(0.02)
        assert client.delete(f"/jobs/{job_id}").status_code == 204
        for path in (f"/jobs/{job_id}", f"/jobs/{job_id}/results"):
            assert client.get(path).status_code == 404
        assert client.delete(f"/jobs/{job_id}").status_code == 404
        assert [rows(jobs_dir, t, job_id) for t in ("jobs", "job_items", "job_results")] == [0] * 3
        # Open the gate: another job runs, and none of the deleted job's requests ever does.
        pool.gate.set()
        other = post(client, rotations(2, 100)).json()["id"]
        wait_done(client, other)
        assert sum(pool.ran.values()) == 2


def test_finished_jobs_expire_after_the_ttl(tmp_path: Path) -> None:
    jobs_dir = tmp_path / "jobs"
    with manager_on(jobs_dir, GatedPool(), ttl_s=0.5) as manager:
        client = TestClient(make_app(manager))
        job_id = post(client, rotations(2)).json()["id"]
        info = wait_done(client, job_id)
        assert info["expires"] == pytest.approx(info["finished"] + 0.5)
        deadline = time.monotonic() + 10
        while client.get(f"/jobs/{job_id}").status_code != 404:
            assert time.monotonic() < deadline, "the finished job never expired"
            time.sleep(0.05)
        assert [rows(jobs_dir, t, job_id) for t in ("jobs", "job_items", "job_results")] == [0] * 3


def test_a_small_job_is_not_stuck_behind_a_big_one(tmp_path: Path) -> None:
    with manager_on(tmp_path / "jobs", PoolRunner.local(2)) as manager:
        client = TestClient(make_app(manager))
        big = post(client, requests_for_job(200)).json()["id"]
        deadline = time.monotonic() + 60
        while client.get(f"/jobs/{big}").json()["done"] == 0:  # the pool has started
            assert time.monotonic() < deadline
            time.sleep(0.02)
        small = post(client, requests_for_job(1)).json()["id"]
        wait_done(client, small)
        progress = client.get(f"/jobs/{big}").json()
        assert progress["done"] < 100, progress
        # Cancelling the big job stops the pool's workers on it, and the pool keeps serving.
        assert client.delete(f"/jobs/{big}").status_code == 204
        after = post(client, requests_for_job(2)).json()["id"]
        assert wait_done(client, after)["counts"] == {"ok": 2}, result_lines(client, after)


def test_threads_do_not_grow_with_the_number_of_jobs(tmp_path: Path) -> None:
    with manager_on(tmp_path / "jobs", PoolRunner.local(1)) as manager:
        client = TestClient(make_app(manager))
        # Once one job ran, the scheduler and the pool's threads exist.
        wait_done(client, post(client, requests_for_job(1)).json()["id"])
        before = threading.active_count()
        ids = [post(client, requests_for_job(3)).json()["id"] for _ in range(20)]
        during = threading.active_count()
        for job_id in ids:
            wait_done(client, job_id)
        # One scheduler thread whatever the number of jobs (it was one thread per job); the one
        # more allowed is a worker thread of the test client's event loop.
        assert during <= before + 1 and threading.active_count() <= before + 1


def test_two_managers_on_one_folder_run_every_request_exactly_once(tmp_path: Path) -> None:
    jobs_dir = tmp_path / "jobs"
    ran: Counter[str] = Counter()
    requests = rotations(100)
    with (
        manager_on(jobs_dir, GatedPool(ran=ran)) as first,
        manager_on(jobs_dir, GatedPool(ran=ran)) as second,
    ):
        second.resume()  # a server that only runs what others queue
        items = parse_requests(list(enumerate(requests, start=1)), lambda n: f"r[{n}]")
        job_id = first.submit(items)
        assert first.wait(job_id, timeout_s=60)
    assert len(ran) == 100 and set(ran.values()) == {1}
    with sqlite3.connect(jobs_dir / "jobs.sqlite") as conn:
        per_id = conn.execute(
            "SELECT id, COUNT(*) FROM job_results WHERE job_id = ? GROUP BY id", (job_id,)
        ).fetchall()
        owners = conn.execute("SELECT COUNT(DISTINCT owner) FROM job_results").fetchone()[0]
    assert len(per_id) == 100 and {n for _, n in per_id} == {1}
    assert owners == 2  # both schedulers took part


def test_a_dead_servers_claims_are_run_once_its_lease_runs_out(tmp_path: Path) -> None:
    jobs_dir = tmp_path / "jobs"
    ran: Counter[str] = Counter()
    with manager_on(jobs_dir, GatedPool(ran=ran), lease_s=0.3) as manager:
        manager.scheduler.stop()  # queue without running: the job waits for a scheduler
        items = parse_requests(list(enumerate(rotations(6), start=1)), lambda n: f"r[{n}]")
        job_id = manager.submit(items)
        claims, _ = manager.store.claim("a-killed-server", 4, lease_s=0.3)
        assert len(claims) == 4
    with manager_on(jobs_dir, GatedPool(ran=ran), lease_s=0.3) as survivor:
        survivor.resume()
        assert survivor.wait(job_id, timeout_s=30)
        info = survivor.info(job_id)
    assert info is not None and info["status"] == "done" and info["done"] == 6
    assert len(ran) == 6 and set(ran.values()) == {1}


# --- real servers -------------------------------------------------------------------------------


@contextmanager
def served(jobs_dir: Path, **settings: str) -> Iterator[tuple[subprocess.Popen[bytes], str]]:
    """A real ``formation serve`` app (uvicorn subprocess) on ``jobs_dir``; (process, url)."""
    port = free_port()
    env = {
        **os.environ,
        "FORMATION_JOBS_DIR": str(jobs_dir),
        **{f"FORMATION_{k.upper()}": v for k, v in settings.items()},
    }
    cmd = [
        sys.executable, "-m", "uvicorn", "api.service.app:create_app", "--factory",
        "--host", "127.0.0.1", "--port", str(port), "--log-level", "warning",
    ]  # fmt: skip
    server = subprocess.Popen(cmd, cwd=ROOT, env=env)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(url + "/healthz", timeout=1.0).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if server.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"the server did not start (exit code {server.poll()})")
            time.sleep(0.1)
        yield server, url
    finally:
        if server.poll() is None:
            server.terminate()
            try:
                server.wait(timeout=15)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait()


def test_two_real_servers_share_one_folder_and_survive_one_being_killed(tmp_path: Path) -> None:
    jobs_dir = tmp_path / "jobs"
    settings = {"pool_size": "1", "jobs_lease_s": "2"}
    with (
        served(jobs_dir, **settings) as (victim, first),
        served(jobs_dir, **settings) as (_, second),
    ):
        created = httpx.post(first + "/jobs", json={"requests": requests_for_job(120)}, timeout=30)
        assert created.status_code == 202, created.text
        job_id = created.json()["id"]
        deadline = time.monotonic() + 60
        while httpx.get(f"{second}/jobs/{job_id}").json()["done"] < 20:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        victim.send_signal(signal.SIGKILL)  # its claims stay in the file until their leases end
        victim.wait()
        while (info := httpx.get(f"{second}/jobs/{job_id}").json())["status"] != "done":
            assert time.monotonic() < deadline + 60, info
            time.sleep(0.1)
        lines = [r["id"] for r in result_lines_of(second, job_id)]
    assert info["done"] == 120 and lines == [str(k) for k in range(1, 121)]
    with sqlite3.connect(jobs_dir / "jobs.sqlite") as conn:
        owners = conn.execute(
            "SELECT COUNT(DISTINCT owner) FROM job_results WHERE job_id = ?", (job_id,)
        ).fetchone()[0]
    assert owners == 2


def result_lines_of(url: str, job_id: str) -> list[dict[str, Any]]:
    resp = httpx.get(f"{url}/jobs/{job_id}/results", timeout=30)
    assert resp.status_code == 200
    return [json.loads(line) for line in resp.text.splitlines() if line.strip()]


def test_a_jobs_file_of_the_first_version_is_upgraded_in_place(tmp_path: Path) -> None:
    jobs_dir = tmp_path / "jobs"
    jobs_dir.mkdir()
    old_schema = """
    CREATE TABLE jobs (id TEXT PRIMARY KEY, status TEXT NOT NULL, total INT NOT NULL,
        created REAL NOT NULL, updated REAL NOT NULL, error TEXT);
    CREATE TABLE job_items (job_id TEXT NOT NULL, line_no INT NOT NULL, id TEXT NOT NULL,
        input_hash TEXT NOT NULL, request TEXT NOT NULL, PRIMARY KEY (job_id, line_no),
        UNIQUE (job_id, id));
    CREATE TABLE job_results (job_id TEXT NOT NULL, id TEXT NOT NULL, input_hash TEXT NOT NULL,
        line_no INT NOT NULL, result TEXT NOT NULL, status TEXT NOT NULL,
        PRIMARY KEY (job_id, id));
    """
    items = parse_requests(list(enumerate(rotations(3), start=1)), lambda n: f"r[{n}]")
    with sqlite3.connect(jobs_dir / "jobs.sqlite") as conn:
        conn.executescript(old_schema)
        conn.execute("INSERT INTO jobs VALUES ('old', 'running', 3, 1.0, 1.0, NULL)")
        conn.executemany(
            "INSERT INTO job_items VALUES ('old', ?, ?, ?, ?)",
            [
                (it.line_no, it.id, it.input_hash, str(it.request and it.request.model_dump_json()))
                for it in items
            ],
        )
        conn.execute("INSERT INTO job_results VALUES ('old', '1', 'h', 1, '{\"id\": \"1\"}', 'ok')")
    ran: Counter[str] = Counter()
    with manager_on(jobs_dir, GatedPool(ran=ran)) as manager:
        assert manager.resume() == ["old"]
        assert manager.wait("old", timeout_s=30)
        info = manager.info("old")
    assert info is not None and info["status"] == "done" and info["done"] == 3
    assert len(ran) == 2  # the line done before the upgrade is not planned again
