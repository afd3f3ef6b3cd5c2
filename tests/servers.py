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
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def running_server(**settings: str) -> Iterator[str]:
    """The base URL of a server whose ``FORMATION_*`` settings are ``settings`` (names without
    the prefix, e.g. ``pool_size="1"``); waits until ``/healthz`` answers."""
    port = free_port()
    env = {**os.environ, **{f"FORMATION_{k.upper()}": v for k, v in settings.items()}}
    cmd = [
        sys.executable, "-m", "uvicorn", "api.service.app:create_app", "--factory",
        "--host", "127.0.0.1", "--port", str(port),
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
        yield url
    finally:
        server.terminate()
        try:
            server.wait(timeout=15)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
