"""The service as a process: signals, orphans, the door (tokens, media types, requests in
flight) and offline docs, against real servers started by the tests."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import httpx
import pytest

from formation_client import Client, Unauthorized
from tests.requests import POLYGON_TO_LINE
from tests.servers import ROOT, children, free_port, started_server

PROBLEM = "application/problem+json"


def test_sigkill_of_the_server_leaves_no_worker_behind() -> None:
    with started_server(pool_size="2") as server:
        workers = children(server.process.pid)
        assert len(workers) >= 2  # the planning processes (and spawn's resource tracker)
        server.process.send_signal(signal.SIGKILL)
        server.process.wait(timeout=10)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and any(_alive(pid) for pid in workers):
            time.sleep(0.1)
        left = [pid for pid in workers if _alive(pid)]
        for pid in left:  # do not leave them to the next test either
            os.kill(pid, signal.SIGKILL)
        assert left == [], f"{len(left)} worker(s) still alive 5 s after SIGKILL of the server"


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_sigterm_exits_within_the_grace_and_leaves_no_process(tmp_path) -> None:
    with started_server(cli=True, pool_size="1", shutdown_grace_s="3", jobs_dir=str(tmp_path)) as s:
        workers = children(s.process.pid)
        # A slow plan in flight (a 5 s corridor search) while the signal arrives.
        slow = {
            **POLYGON_TO_LINE,
            "planner": {"method": "nlp", "time_limit_s": 20.0},
        }
        with httpx.Client(base_url=s.url, timeout=30) as http:
            proc = subprocess.Popen(
                [sys.executable, "-c", _POST.format(url=s.url)],
                stdin=subprocess.PIPE,
                cwd=ROOT,
            )
            assert proc.stdin is not None
            proc.stdin.write(__import__("json").dumps(slow).encode())
            proc.stdin.close()
            time.sleep(1.0)
            assert http.get("/healthz").status_code == 200
        started = time.monotonic()
        s.process.send_signal(signal.SIGTERM)
        code = s.process.wait(timeout=30)
        took = time.monotonic() - started
        proc.wait(timeout=30)
        assert took < 3 + 10, f"exit took {took:.1f} s"
        assert code in (0, -signal.SIGTERM)  # uvicorn re-raises the signal once it is done
        time.sleep(0.5)
        assert [pid for pid in workers if _alive(pid)] == []


_POST = (
    "import sys, httpx\n"
    "try:\n"
    "    httpx.post('{url}/transform', content=sys.stdin.buffer.read(),\n"
    "               headers={{'content-type': 'application/json'}}, timeout=30)\n"
    "except httpx.HTTPError:\n"
    "    pass\n"
)


@pytest.fixture(scope="module")
def guarded():
    with started_server(pool_size="1", api_tokens="s3cret,other", max_in_flight="64") as server:
        yield server.url


def test_tokens_guard_every_route_but_healthz_and_the_docs(guarded: str) -> None:
    with httpx.Client(base_url=guarded) as http:
        assert http.get("/healthz").status_code == 200
        assert http.get("/docs").status_code == 200
        for token in (None, "wrong", "s3cre"):
            headers = {} if token is None else {"authorization": f"Bearer {token}"}
            answer = http.post("/transform", json=POLYGON_TO_LINE, headers=headers)
            assert answer.status_code == 401
            assert answer.headers["content-type"].startswith(PROBLEM)
            assert answer.headers["www-authenticate"].startswith("Bearer")
            assert http.get("/version", headers=headers).status_code == 401
        ok = http.get("/version", headers={"authorization": "Bearer other"})
        assert ok.status_code == 200
    with Client(guarded, token="s3cret") as client:
        assert client.transform(POLYGON_TO_LINE).status == "ok"
    with Client(guarded) as client, pytest.raises(Unauthorized):
        client.transform(POLYGON_TO_LINE)


@pytest.mark.parametrize("path", ["/transform", "/validate", "/formations", "/jobs"])
def test_a_body_that_is_not_json_is_415(guarded: str, path: str) -> None:
    headers = {"authorization": "Bearer s3cret", "content-type": "text/plain"}
    answer = httpx.post(guarded + path, content=b'{"a": 1}', headers=headers)
    assert answer.status_code == 415
    body = answer.json()
    assert body["errors"][0]["field"] == "content-type"
    assert "application/json" in body["errors"][0]["reason"]


def test_docs_and_redoc_work_offline(guarded: str) -> None:
    with httpx.Client(base_url=guarded) as http:
        for page in ("/docs", "/redoc"):
            html = http.get(page).text
            assert "cdn." not in html and "fonts.googleapis" not in html
            assets = [part.split('"')[0] for part in html.split('src="')[1:]]
            assert assets, html
            for asset in assets:
                assert asset.startswith("/"), asset  # served here, not from another host
                assert http.get(asset).status_code == 200


def test_requests_in_flight_are_bounded() -> None:
    with started_server(pool_size="1", max_in_flight="1") as server:
        slow = {**POLYGON_TO_LINE, "planner": {"method": "nlp", "time_limit_s": 8.0}}
        proc = subprocess.Popen(
            [sys.executable, "-c", _POST.format(url=server.url)], stdin=subprocess.PIPE
        )
        assert proc.stdin is not None
        proc.stdin.write(__import__("json").dumps(slow).encode())
        proc.stdin.close()
        deadline = time.monotonic() + 10
        answer = None
        while time.monotonic() < deadline:
            answer = httpx.post(server.url + "/transform", json=POLYGON_TO_LINE, timeout=30)
            if answer.status_code == 503:
                break
            time.sleep(0.2)
        assert answer is not None and answer.status_code == 503, answer
        assert int(answer.headers["retry-after"]) >= 1
        assert "FORMATION_MAX_IN_FLIGHT" in answer.json()["detail"]
        assert httpx.get(server.url + "/healthz").status_code == 200  # never turned away
        proc.wait(timeout=30)


def test_serve_refuses_a_public_host_without_tokens() -> None:
    env = {k: v for k, v in os.environ.items() if k != "FORMATION_API_TOKENS"}
    run = subprocess.run(
        [sys.executable, "-m", "api.cli", "serve", "--host", "0.0.0.0", "--port", str(free_port())],
        capture_output=True, text=True, timeout=60, cwd=ROOT, env=env,
    )  # fmt: skip
    assert run.returncode == 2
    assert "--host" in run.stderr and "FORMATION_API_TOKENS" in run.stderr
    assert "--insecure" in run.stderr


def test_invalid_input_is_422_at_once_while_the_pool_is_busy() -> None:
    with started_server(pool_size="1", queue_wait_s="30") as server:
        slow = {**POLYGON_TO_LINE, "planner": {"method": "nlp", "time_limit_s": 8.0}}
        busy = subprocess.Popen(
            [sys.executable, "-c", _POST.format(url=server.url)], stdin=subprocess.PIPE
        )
        assert busy.stdin is not None
        busy.stdin.write(__import__("json").dumps(slow).encode())
        busy.stdin.close()
        time.sleep(1.0)  # the only planning process is now busy
        duplicate = {
            "start": {"points": [[0, 0], [0, 0]]},
            "target": {"points": [[0, 2], [1, 2]]},
        }
        started = time.monotonic()
        answer = httpx.post(server.url + "/transform", json=duplicate, timeout=60)
        waited = time.monotonic() - started
        assert answer.status_code == 422, answer.text
        assert answer.json()["errors"][0]["field"] == "start"
        assert waited < 5.0, f"the refusal waited {waited:.1f} s for the busy pool"
        busy.wait(timeout=30)


def test_cors_is_off_by_default_and_configurable() -> None:
    preflight = {
        "origin": "https://example.org",
        "access-control-request-method": "POST",
        "access-control-request-headers": "content-type",
    }
    with started_server(pool_size="1") as closed:
        answer = httpx.options(closed.url + "/transform", headers=preflight)
        assert "access-control-allow-origin" not in answer.headers
    with started_server(pool_size="1", cors_origins="https://example.org") as open_:
        answer = httpx.options(open_.url + "/transform", headers=preflight)
        assert answer.headers["access-control-allow-origin"] == "https://example.org"
        other = httpx.options(
            open_.url + "/transform", headers={**preflight, "origin": "https://evil.example"}
        )
        assert other.headers.get("access-control-allow-origin") != "https://evil.example"
