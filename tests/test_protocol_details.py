"""Protocol details of the service (issue 23 item 12), against a real server: HEAD of a GET
route, 405 with every method of the path in Allow, cursors that are not cursors, field names
without pydantic's union tags, and no token from a query string in the access log."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.requests import ROTATE_PIVOT
from tests.servers import ROOT, free_port, wait_healthy

PROBLEM = "application/problem+json"


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    """A server's URL and the file its output (the access log) goes to."""
    folder = tmp_path_factory.mktemp("served")
    log = folder / "server.log"
    port = free_port()
    env = {**os.environ, "FORMATION_POOL_SIZE": "1", "FORMATION_JOBS_DIR": str(folder)}
    with open(log, "wb") as out:
        process = subprocess.Popen(
            [sys.executable, "-m", "api.cli", "serve", "--port", str(port)],
            cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT,
        )  # fmt: skip
        url = f"http://127.0.0.1:{port}"
        try:
            wait_healthy(process, url, timeout_s=180)
            yield url, log
        finally:
            process.terminate()
            process.wait(timeout=30)


def test_head_of_a_get_route_is_answered(served: tuple[str, Path]) -> None:
    answer = httpx.head(served[0] + "/healthz", timeout=10)
    assert answer.status_code == 200  # before: 405
    assert answer.content == b"" and answer.headers["content-type"] == "application/json"


@pytest.mark.parametrize(
    ("method", "path", "allow"),
    [("PUT", "/version", "GET, HEAD"), ("PUT", "/jobs", "GET, HEAD, POST"),
     ("DELETE", "/transform", "POST")],
)  # fmt: skip
def test_405_lists_every_method_of_the_path(
    served: tuple[str, Path], method: str, path: str, allow: str
) -> None:
    answer = httpx.request(method, served[0] + path, json={}, timeout=10)
    # Before: PUT /version was 415, and Allow named one route's methods.
    assert answer.status_code == 405, answer.text
    assert answer.headers["allow"] == allow
    assert answer.headers["content-type"] == PROBLEM


@pytest.mark.parametrize("cursor", ["nan_x", "inf_abc", "-inf_0", "1.5_not-hex"])
def test_a_cursor_the_service_never_gave_is_422(served: tuple[str, Path], cursor: str) -> None:
    answer = httpx.get(served[0] + "/jobs", params={"cursor": cursor}, timeout=10)
    assert answer.status_code == 422, answer.text  # before: nan_x was 200
    assert answer.json()["errors"][0]["field"] == "cursor"


def test_field_names_carry_no_union_tags(served: tuple[str, Path]) -> None:
    body = {**ROTATE_PIVOT, "target": {"elementary": {"rotate_deg": 30.0, "about": "middle"}}}
    answer = httpx.post(served[0] + "/transform", json=body, timeout=30)
    assert answer.status_code == 422, answer.text
    fields = {e["field"] for e in answer.json()["errors"]}
    # Before: request.target.elementary.about.literal['centroid'].
    assert fields == {"target.elementary.about"}, fields


def test_a_token_in_the_query_string_never_reaches_the_access_log(
    served: tuple[str, Path],
) -> None:
    url, log = served
    secret = "s3cr3t-in-the-url"
    httpx.get(url + "/healthz", params={"access_token": secret, "limit": "5"}, timeout=10)
    httpx.get(url + "/version", params={"api_key": secret}, timeout=10)
    text = ""
    for _ in range(50):  # the log line is written as the answer goes out
        text = log.read_text()
        if "api_key=***" in text:
            break
        __import__("time").sleep(0.1)
    assert "access_token=***&limit=5" in text and "api_key=***" in text, text[-2000:]
    assert secret not in text
