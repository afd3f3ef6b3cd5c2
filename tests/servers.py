"""The REAL service for tests: ``formation serve``'s app under uvicorn in a subprocess on a free
port, stopped (and reaped) when the test is done."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Server:
    url: str
    process: subprocess.Popen[bytes]


def children(pid: int) -> list[int]:
    """Every live descendant of ``pid`` (from /proc), zombies excluded."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] != "Z":
            parents[int(entry.name)] = int(fields[1])
    found: list[int] = []
    frontier = [pid]
    while frontier:
        parent = frontier.pop()
        kids = [p for p, pp in parents.items() if pp == parent]
        found.extend(kids)
        frontier.extend(kids)
    return found


def wait_healthy(server: subprocess.Popen[bytes], url: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            if httpx.get(url + "/healthz", timeout=1.0).status_code == 200:
                return
        except httpx.TransportError:
            pass
        if server.poll() is not None or time.monotonic() > deadline:
            pytest.fail(f"the server did not start (exit code {server.poll()})")
        time.sleep(0.1)


@contextmanager
def started_server(*, cli: bool = False, **settings: str) -> Iterator[Server]:
    """A server whose ``FORMATION_*`` settings are ``settings`` (names without the prefix, e.g.
    ``pool_size="1"``), as ``formation serve`` (``cli``) or bare uvicorn; up when yielded."""
    port = free_port()
    env = {**os.environ, **{f"FORMATION_{k.upper()}": v for k, v in settings.items()}}
    if cli:
        cmd = [sys.executable, "-m", "api.cli", "serve", "--port", str(port)]
    else:
        cmd = [
            sys.executable, "-m", "uvicorn", "api.service.app:create_app", "--factory",
            "--host", "127.0.0.1", "--port", str(port),
            "--http", "api.service.protocol:GuardedProtocol",
        ]  # fmt: skip
    process = subprocess.Popen(cmd, cwd=ROOT, env=env)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_healthy(process, url)
        yield Server(url, process)
    finally:
        if process.poll() is None:
            process.terminate()
            try:
                process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


@contextmanager
def running_server(**settings: str) -> Iterator[str]:
    """The base URL of a server with these settings (see :func:`started_server`)."""
    with started_server(cli=False, **settings) as server:
        yield server.url
