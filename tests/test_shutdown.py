"""Shutdown (issue 23 items 7 and 8), against real ``formation serve`` processes: a request the
grace cuts off is a 503 problem with Retry-After, the server exits within the grace plus 2 s, and
with ``--workers N`` every process exits when the supervisor dies."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from typing import Any

import httpx

from tests.servers import ROOT, children, free_port, started_server, wait_healthy

PROBLEM = "application/problem+json"
#: Thirty robots swapping through the centre with the NLP: it plans until its 30 s limit.
_RING = [
    [3 * math.cos(2 * math.pi * k / 30), 3 * math.sin(2 * math.pi * k / 30)] for k in range(30)
]
SLOW = {
    "start": {"points": _RING},
    "target": {"points": [[-x, -y] for x, y in _RING]},
    "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
    "planner": {"method": "nlp", "assignment": "keep", "time_limit_s": 30.0},
}
GRACE_S = 1.0
#: What the machine may add to the bound on a loaded CI host (s).
SLACK_S = 3.0


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_a_request_cut_off_by_shutdown_is_503_with_retry_after(tmp_path) -> None:
    settings = {"pool_size": "1", "shutdown_grace_s": str(GRACE_S), "jobs_dir": str(tmp_path)}
    with started_server(cli=True, **settings) as server:
        slow = SLOW
        answers: list[Any] = []

        def post() -> None:
            try:
                answers.append(httpx.post(server.url + "/transform", json=slow, timeout=60))
            except httpx.HTTPError as exc:
                answers.append(exc)

        client = threading.Thread(target=post)
        client.start()
        time.sleep(1.5)  # the plan is running
        workers = children(server.process.pid)
        started = time.monotonic()
        server.process.send_signal(signal.SIGTERM)
        code = server.process.wait(timeout=60)
        took = time.monotonic() - started
        client.join(timeout=30)
    # Before: 15.1 s with a 10 s grace, and uvicorn's text/plain 500.
    (answer,) = answers
    assert isinstance(answer, httpx.Response), answer
    assert answer.status_code == 503 and answer.headers["content-type"] == PROBLEM, answer.text
    assert int(answer.headers["retry-after"]) >= 1
    assert "FORMATION_SHUTDOWN_GRACE_S" in answer.json()["detail"]
    assert code in (0, -signal.SIGTERM)
    assert took < GRACE_S + 2 + SLACK_S, f"exit took {took:.1f} s"
    time.sleep(0.5)
    assert [pid for pid in workers if _alive(pid)] == []


def test_every_worker_exits_when_the_supervisor_is_killed(tmp_path) -> None:
    port = free_port()
    env = {
        **os.environ, "FORMATION_POOL_SIZE": "1", "FORMATION_JOBS_DIR": str(tmp_path),
        "FORMATION_SHUTDOWN_GRACE_S": str(GRACE_S),
    }  # fmt: skip
    cmd = [sys.executable, "-m", "api.cli", "serve", "--port", str(port), "--workers", "2"]
    supervisor = subprocess.Popen(cmd, cwd=ROOT, env=env)
    url = f"http://127.0.0.1:{port}"
    processes: list[int] = []
    try:
        wait_healthy(supervisor, url, timeout_s=120)
        deadline = time.monotonic() + 60  # both workers up, each with its planning process
        while len(processes := children(supervisor.pid)) < 4 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert len(processes) >= 4, processes
        supervisor.send_signal(signal.SIGKILL)
        supervisor.wait(timeout=10)
        deadline = time.monotonic() + GRACE_S + 2 + SLACK_S
        while any(_alive(p) for p in processes) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = [p for p in processes if _alive(p)]
        # Before: every process still ran, and served the port 30 s later.
        assert left == [], f"{len(left)} of {len(processes)} processes still alive"
        try:
            httpx.get(url + "/healthz", timeout=2)
            served = True
        except httpx.TransportError:
            served = False
        assert not served
    finally:
        for pid in children(supervisor.pid) + processes:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if supervisor.poll() is None:
            supervisor.kill()
            supervisor.wait()
