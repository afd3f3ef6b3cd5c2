"""Strict decoding at every way in (issue 23 items 5, 10 and 12): numbers past what the contract
holds are a 422 naming the field, duplicate keys, byte order marks and other encodings a 400
saying why, and large bodies are decoded off the event loop. A real server and the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from api.service import decoding
from api.service.app import create_app
from api.service.settings import Settings
from tests.requests import POLYGON_TO_LINE
from tests.servers import ROOT, running_server

PROBLEM = "application/problem+json"
HUGE = "9" * 5000  # past Python's own int-digit limit (4,300)
JSON = {"content-type": "application/json"}


@pytest.fixture(scope="module")
def url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    jobs = tmp_path_factory.mktemp("jobs")
    with running_server(pool_size="1", jobs_dir=str(jobs)) as base:
        yield base


def _problem(answer: httpx.Response, status: int, field: str) -> str:
    assert answer.status_code == status, answer.text
    assert answer.headers["content-type"] == PROBLEM
    error = answer.json()["errors"][0]
    assert error["field"] == field, error
    return str(error["reason"])


def _with_n(text: str) -> str:
    """POLYGON_TO_LINE's JSON with its polygon's n written as ``text``."""
    body = json.dumps(POLYGON_TO_LINE)
    assert '"n": 6' in body
    return body.replace('"n": 6', f'"n": {text}', 1)


def test_a_5000_digit_integer_is_422_naming_the_field(url: str) -> None:
    # Before: 400 with no reason on /transform, 500 on /jobs.
    answer = httpx.post(url + "/transform", content=_with_n(HUGE), headers=JSON, timeout=30)
    _problem(answer, 422, "start.polygon.n")
    job = '{"requests": [' + _with_n(HUGE) + "]}"
    answer = httpx.post(url + "/jobs", content=job, headers=JSON, timeout=30)
    assert answer.status_code == 202, answer.text  # a job goes on past an invalid line...
    job_id = answer.json()["id"]
    deadline = time.monotonic() + 30
    while httpx.get(f"{url}/jobs/{job_id}", timeout=10).json()["status"] != "done":
        assert time.monotonic() < deadline
        time.sleep(0.1)
    (line,) = httpx.get(f"{url}/jobs/{job_id}/results", timeout=10).text.splitlines()
    result = json.loads(line)  # ...and records it as that line's result, naming the field
    assert result["status"] == "invalid" and result["field"] == "start.polygon.n", result
    huge_float = _with_n("6").replace('"radius": 1.0', f'"radius": {HUGE}', 1)
    answer = httpx.post(url + "/transform", content=huge_float, headers=JSON, timeout=30)
    _problem(answer, 422, "start.polygon.radius")


def test_the_cli_names_the_field_of_a_5000_digit_integer(tmp_path: Path) -> None:
    request = tmp_path / "request.json"
    request.write_text(_with_n(HUGE))
    done = subprocess.run(
        [sys.executable, "-m", "api.cli", "plan", str(request)],
        cwd=ROOT, capture_output=True, text=True, timeout=120, env=dict(os.environ),
    )  # fmt: skip
    # Before: exit 1, "internal error".
    assert done.returncode == 2, done.stderr
    assert "start.polygon.n" in done.stderr and "internal" not in done.stderr


@pytest.mark.parametrize(
    ("body", "reason"),
    [
        (b"\xef\xbb\xbf" + json.dumps(POLYGON_TO_LINE).encode(), "byte order mark"),
        (json.dumps(POLYGON_TO_LINE).encode("utf-16"), "byte order mark"),
        (json.dumps(POLYGON_TO_LINE).encode("utf-16-le"), "not UTF-8"),
        (json.dumps(POLYGON_TO_LINE).encode("latin-1") + b"\xe9", "not UTF-8"),
        (_with_n('6, "n": 7').encode(), "duplicate key 'n'"),
    ],
    ids=["utf-8-bom", "utf-16-bom", "utf-16", "latin-1", "duplicate-key"],
)
def test_bodies_that_are_not_strict_json_are_400_saying_why(
    url: str, body: bytes, reason: str
) -> None:
    # Before: UTF-16 and BOM-prefixed bodies were planned, a duplicate key took the last value.
    for path in ("/transform", "/jobs"):
        content = body if path == "/transform" else b'{"requests": [' + body + b"]}"
        if path == "/jobs" and body.startswith((b"\xef", b"\xff", b"\xfe")):
            content = body  # a mark only means anything at the start
        answer = httpx.post(url + path, content=content, headers=JSON, timeout=30)
        assert answer.status_code == 400, (path, answer.text)
        assert reason in answer.json()["detail"], (path, answer.json())


def test_an_integer_written_6_0_is_that_integer(url: str) -> None:
    answer = httpx.post(url + "/transform", content=_with_n("6.0"), headers=JSON, timeout=60)
    assert answer.status_code == 200, answer.text
    assert len(answer.json()["goals"]) == 6


def test_large_bodies_are_decoded_off_the_event_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    """Before: a 3.3 MB /transform body was parsed and validated on the event loop (/healthz
    unanswered for 2.9 s). Now a body past SMALL_BODY_BYTES decodes in a worker thread."""
    threads: list[str] = []
    real = decoding.decode_body

    def spy(body: bytes, model: Any) -> Any:
        threads.append(threading.current_thread().name)
        return real(body, model)

    monkeypatch.setattr(decoding, "decode_body", spy)
    big = {**POLYGON_TO_LINE, "planner": {"method": "nlp", "time_limit_s": 0.5}}
    padding = " " * (decoding.SMALL_BODY_BYTES + 1)
    with TestClient(create_app(Settings(pool_size=1))) as client:
        loop_thread = client.portal.call(lambda: threading.current_thread().name)  # type: ignore[union-attr]
        small = client.post("/formations", json={"n": 4, "radius": 2.0})
        large = client.post("/formations", content=json.dumps({"n": 4, "radius": 2.0}) + padding,
                            headers=JSON)  # fmt: skip
        answer = client.post("/transform", content=json.dumps(big) + padding, headers=JSON)
    assert small.status_code == large.status_code == 200
    assert answer.status_code == 200
    assert len(threads) == 3
    assert threads[0] == loop_thread  # a small body: on the loop, no thread hop
    assert loop_thread not in threads[1:]
