"""The service under siege (issue 23): slow and oversized clients against a real ``formation
serve`` on loopback. Each test reproduces an attack for a few seconds, asserts the answers the
attackers and a well-behaved client get, and the server's peak memory (VmHWM)."""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.servers import Server, children, started_server
from tests.siege import connect, connections, memory_mb, read_answer, send_quietly

PROBLEM = "application/problem+json"
FORMATION = {"n": 4, "radius": 2.0, "centroid": [1, 1]}

#: One server for the attacks at the door (its limits small enough to reach in a few seconds).
DOOR = {
    "pool_size": "1", "max_in_flight": "4", "body_timeout_s": "2", "header_timeout_s": "1.5",
    "max_connections": "150", "max_buffered_body_bytes": str(32 << 20),
}  # fmt: skip


@pytest.fixture(scope="module")
def door(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Server, float]]:
    """The server and its resident memory before any attack (MB)."""
    jobs = tmp_path_factory.mktemp("jobs")
    with started_server(cli=True, jobs_dir=str(jobs), **DOOR) as server:
        httpx.post(server.url + "/formations", json=FORMATION, timeout=10)
        yield server, memory_mb(server.process.pid)[0]


def _peak_growth(door: tuple[Server, float]) -> float:
    server, before = door
    return memory_mb(server.process.pid)[1] - before


def _post_head(path: str, length: int, extra: str = "") -> bytes:
    return (
        f"POST {path} HTTP/1.1\r\nHost: siege\r\nContent-Type: application/json\r\n"
        f"Content-Length: {length}\r\n{extra}\r\n"
    ).encode()


def test_slow_bodies_hold_no_slot_and_time_out_with_408(door: tuple[Server, float]) -> None:
    server = door[0]
    with connections(server.url, 16) as socks:
        for sock in socks:  # headers, then a body that never comes
            assert send_quietly(sock, _post_head("/formations", 100_000) + b'{"n": ')
        time.sleep(0.3)
        # Before: the 16 took every slot and this was 503 for as long as they stayed.
        answer = httpx.post(server.url + "/formations", json=FORMATION, timeout=10)
        assert answer.status_code == 200, answer.text
        answers = [read_answer(sock, deadline_s=10) for sock in socks]
    for status, headers, body in answers:
        assert status == 408
        assert headers["content-type"] == PROBLEM
        assert json.loads(body)["errors"][0]["field"] == "body"
        assert "FORMATION_BODY_TIMEOUT_S" in json.loads(body)["detail"]
    assert httpx.get(server.url + "/healthz", timeout=5).status_code == 200
    assert _peak_growth(door) < 100


def test_endless_headers_are_431_and_memory_stays_bounded(door: tuple[Server, float]) -> None:
    server = door[0]
    chunk = b"a" * 65536
    # Before: 128 connections each sending a 10 MB header took the server past 1.3 GB.
    with connections(server.url, 128) as socks:
        for sock in socks:
            send_quietly(sock, b"GET /healthz HTTP/1.1\r\nHost: siege\r\nX-Big: ")
        for _ in range(16):  # 1 MB of one header line each, 128 MB in all
            for sock in socks:
                send_quietly(sock, chunk)
        answers = [read_answer(sock, deadline_s=10) for sock in socks]
    assert {status for status, _, _ in answers} <= {431, 0}  # 0: closed while we still sent
    assert sum(status == 431 for status, _, _ in answers) >= 100
    assert _peak_growth(door) < 100, f"peak {_peak_growth(door):.0f} MB over the start"
    assert httpx.get(server.url + "/healthz", timeout=5).status_code == 200


def test_headers_that_never_end_time_out_with_408(door: tuple[Server, float]) -> None:
    s = door[0]
    with connections(s.url, 8) as socks:
        idle = connect(s.url)  # says nothing at all
        for sock in socks:
            send_quietly(sock, b"GET /healthz HTTP/1.1\r\nHost: siege\r\nX-Slow: a")
        started = time.monotonic()
        answers = [read_answer(sock, deadline_s=10) for sock in socks]
        idle_answer = read_answer(idle, deadline_s=10)
        waited = time.monotonic() - started
        idle.close()
    for status, headers, body in answers:
        assert status == 408 and headers["content-type"] == PROBLEM
        assert json.loads(body)["errors"][0]["field"] == "headers"
    assert idle_answer[0] == 408
    assert waited < 10  # the reads' own bound: each was answered, not timed out by us


def test_past_max_connections_is_503_at_once(door: tuple[Server, float]) -> None:
    s = door[0]
    with connections(s.url, int(DOOR["max_connections"])):
        time.sleep(0.2)
        extra = connect(s.url)
        status, headers, body = read_answer(extra, deadline_s=10)
        extra.close()
        assert status == 503 and headers["retry-after"] == "1"
        assert json.loads(body)["errors"][0]["field"] == "connection"
    time.sleep(0.3)
    assert httpx.get(s.url + "/healthz", timeout=5).status_code == 200


def test_bodies_held_at_once_are_bounded(door: tuple[Server, float]) -> None:
    """64 clients each sending most of a 5 MB body: past the buffered-bytes budget, 503 at once
    instead of every body held (and decoded) together."""
    server = door[0]
    size = 5 * 1024 * 1024 - 10
    part = b" " * (size - 1)
    with connections(server.url, 64) as socks:
        sent = [send_quietly(sock, _post_head("/jobs", size)) for sock in socks]
        assert all(sent)
        for sock in socks:
            sock.settimeout(0.5)
            send_quietly(sock, part)
        statuses = []
        for sock in socks:
            sock.settimeout(0.3)
            statuses.append(read_answer(sock, deadline_s=0.3)[0])
    busy = [s for s in statuses if s == 503]
    assert len(busy) >= 64 - 32 // 5 - 1, statuses
    assert _peak_growth(door) < 150, f"peak {_peak_growth(door):.0f} MB over the start"


def test_the_server_exits_cleanly_after_the_attacks(door: tuple[Server, float]) -> None:
    """Last: after every attack above, SIGTERM ends the server (and its planning process) within
    the grace plus 2 s (a little more on a loaded machine), with its usual exit code."""
    server = door[0]
    workers = children(server.process.pid)
    assert httpx.get(server.url + "/healthz", timeout=5).status_code == 200
    started = time.monotonic()
    server.process.send_signal(signal.SIGTERM)
    code = server.process.wait(timeout=60)
    took = time.monotonic() - started
    assert code in (0, -signal.SIGTERM)
    assert took < 10 + 2 + 3, f"exit took {took:.1f} s"  # the default grace of 10 s
    time.sleep(0.5)
    assert not [pid for pid in workers if Path(f"/proc/{pid}").exists() and _running(pid)]


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
