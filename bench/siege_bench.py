"""The service under siege, measured: each attack of issue 23 against a real ``formation serve``
on loopback, with the server's resident and peak memory (VmRSS, VmHWM of the server process) and
the answers the attackers and a well-behaved client got.

    python -m bench.siege_bench [--out bench/siege_results.json]

Prints one row per attack and writes the rows as JSON. Every attack is bounded (a few seconds,
every socket read with a timeout); the server is stopped with SIGTERM at the end and its exit
time reported.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parent.parent


def _memory(pid: int) -> tuple[float, float]:
    out = {}
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            name, _, value = line.partition(":")
            if name in ("VmRSS", "VmHWM"):
                out[name] = int(value.split()[0]) / 1024
    return out["VmRSS"], out["VmHWM"]


def _status(sock: socket.socket, deadline_s: float) -> int:
    sock.settimeout(deadline_s)
    data = b""
    try:
        while b"\r\n" not in data:
            chunk = sock.recv(4096)
            if not chunk:
                break
            data += chunk
    except (TimeoutError, ConnectionError):
        pass
    parts = data.split(b" ", 2)
    return int(parts[1]) if len(parts) > 1 and parts[1].isdigit() else 0


def _send(sock: socket.socket, data: bytes) -> None:
    try:
        sock.sendall(data)
    except (OSError, TimeoutError):
        pass


def _open(port: int, count: int) -> list[socket.socket]:
    socks = []
    for _ in range(count):
        s = socket.create_connection(("127.0.0.1", port), timeout=10)
        socks.append(s)
    return socks


def slow_bodies(port: int, url: str) -> dict[str, Any]:
    socks = _open(port, 64)
    head = (
        b"POST /formations HTTP/1.1\r\nHost: b\r\nContent-Type: application/json\r\n"
        b"Content-Length: 100000\r\n\r\n{"
    )
    for s in socks:
        _send(s, head)
    time.sleep(0.5)
    ok = httpx.post(url + "/formations", json={"n": 4, "radius": 2.0}, timeout=30).status_code
    statuses = Counter(_status(s, 40) for s in socks)
    for s in socks:
        s.close()
    return {"attack": "64 connections, headers then a body that never comes",
            "client": ok, "attackers": dict(statuses)}  # fmt: skip


def endless_headers(port: int, url: str) -> dict[str, Any]:
    socks = _open(port, 128)
    chunk = b"a" * 65536
    for s in socks:
        s.settimeout(2)
        _send(s, b"GET /healthz HTTP/1.1\r\nHost: b\r\nX-Big: ")
    for _ in range(160):  # up to 10 MB of one header line each
        for s in socks:
            _send(s, chunk)
    statuses = Counter(_status(s, 10) for s in socks)
    for s in socks:
        s.close()
    ok = httpx.get(url + "/healthz", timeout=10).status_code
    return {"attack": "128 connections, a 10 MB header each", "client": ok,
            "attackers": dict(statuses)}  # fmt: skip


def many_connections(port: int, url: str, limit: int) -> dict[str, Any]:
    socks = _open(port, limit + 20)
    time.sleep(0.3)
    statuses = Counter(_status(s, 0.5) for s in socks[limit:])
    for s in socks:
        s.close()
    time.sleep(0.3)
    ok = httpx.get(url + "/healthz", timeout=10).status_code
    return {"attack": f"{limit + 20} idle connections (limit {limit})", "client": ok,
            "attackers": dict(statuses)}  # fmt: skip


def big_jobs(port: int, url: str) -> dict[str, Any]:
    ring = [
        [3 * math.cos(2 * math.pi * k / 50), 3 * math.sin(2 * math.pi * k / 50)] for k in range(50)
    ]
    one = {"start": {"points": ring}, "target": {"points": [[-x, -y] for x, y in ring]},
           "planner": {"method": "straight"}}  # fmt: skip
    line = json.dumps(one)
    body = ('{"requests": [' + ",".join([line] * (5_000_000 // len(line))) + "]}").encode()
    statuses: Counter[int] = Counter()
    lock = threading.Lock()

    def post() -> None:
        try:
            code = httpx.post(url + "/jobs", content=body, timeout=120,
                              headers={"content-type": "application/json"}).status_code  # fmt: skip
        except httpx.HTTPError:
            code = 0
        with lock:
            statuses[code] += 1

    threads = [threading.Thread(target=post) for _ in range(64)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(180)
    return {"attack": f"64 concurrent {len(body) / 1e6:.1f} MB POST /jobs", "client": None,
            "attackers": dict(statuses), "threads_after": threading.active_count()}  # fmt: skip


def big_transform(url: str) -> dict[str, Any]:
    obstacles = []
    for k in range(100):
        cx, cy = 100 + (k % 10) * 30, 100 + (k // 10) * 30
        angles = [2 * math.pi * i / 1000 for i in range(1000)]
        pts = [[cx + 10 * math.cos(a), cy + 10 * math.sin(a)] for a in angles]
        obstacles.append({"polygon": pts})
    body = {"start": {"polygon": {"n": 6, "radius": 1.0}},
            "target": {"mobius": {"map": "circle_to_line"}}, "obstacles": obstacles,
            "planner": {"time_limit_s": 2.0}}  # fmt: skip
    text = json.dumps(body).encode()
    worst = 0.0
    done = threading.Event()
    answer: list[int] = []

    def post() -> None:
        r = httpx.post(url + "/transform", content=text, timeout=120,
                       headers={"content-type": "application/json"})  # fmt: skip
        answer.append(r.status_code)
        done.set()

    t = threading.Thread(target=post)
    t.start()
    while not done.is_set():
        started = time.monotonic()
        httpx.get(url + "/healthz", timeout=30)
        worst = max(worst, time.monotonic() - started)
        time.sleep(0.02)
    t.join()
    return {"attack": f"a {len(text) / 1e6:.1f} MB /transform body", "client": answer[0],
            "attackers": {}, "healthz_worst_s": round(worst, 3)}  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "bench" / "siege_results.json"))
    args = parser.parse_args()
    port = 18000 + os.getpid() % 1000
    url = f"http://127.0.0.1:{port}"
    jobs = Path(f"/tmp/siege-bench-{os.getpid()}")
    env = {**os.environ, "FORMATION_POOL_SIZE": "1", "FORMATION_JOBS_DIR": str(jobs),
           "FORMATION_BODY_TIMEOUT_S": "5", "FORMATION_MAX_CONNECTIONS": "256"}  # fmt: skip
    server = subprocess.Popen(
        [sys.executable, "-m", "api.cli", "serve", "--port", str(port)], cwd=ROOT, env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    rows = []
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            try:
                if httpx.get(url + "/healthz", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.2)
        base, _ = _memory(server.pid)
        attacks = [
            lambda: slow_bodies(port, url), lambda: endless_headers(port, url),
            lambda: many_connections(port, url, 256), lambda: big_transform(url),
            lambda: big_jobs(port, url),
        ]  # fmt: skip
        for attack in attacks:
            started = time.monotonic()
            row = attack()
            rss, peak = _memory(server.pid)
            row.update(seconds=round(time.monotonic() - started, 1), rss_before_mb=round(base),
                       rss_after_mb=round(rss), peak_mb=round(peak))  # fmt: skip
            rows.append(row)
            print(json.dumps(row), flush=True)
    finally:
        started = time.monotonic()
        server.send_signal(signal.SIGTERM)
        code = server.wait(timeout=60)
        rows.append({"attack": "SIGTERM at the end", "exit_code": code,
                     "exit_s": round(time.monotonic() - started, 2)})  # fmt: skip
        print(json.dumps(rows[-1]))
    Path(args.out).write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
