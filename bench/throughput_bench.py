"""Throughput of a real `formation serve` on the small request (a polygon of 10 to a Möbius line):
``--clients`` concurrent clients post it for ``--seconds``; plans per second and latency
percentiles are printed, with the CPU each request cost the server process, its planning pool
and the load generator (all share this machine); JSON written only with ``--out``.

    python -m bench.throughput_bench [--clients 8] [--seconds 20] [--pool 2] [--smoothness smooth]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import psutil

ROOT = Path(__file__).resolve().parent.parent


def small_request(smoothness: str) -> dict[str, Any]:
    return {
        "start": {"polygon": {"n": 10, "radius": 1.0}},
        "target": {"mobius": {"map": "circle_to_line"}},
        "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
        "planner": {"smoothness": smoothness},
    }


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


#: The plan's status near the start of the response (the contract's field order).
STATUS = re.compile(rb'"status":"([a-z_]+)"')


def _status(answer: bytes) -> str:
    """The plan's ``status``: read from the first bytes (a full parse of a 100 kB plan would
    cost the load generator more than the server's own share of a request), else parsed."""
    found = STATUS.search(answer, 0, 200)
    return found.group(1).decode() if found else str(json.loads(answer)["status"])


async def _post(
    reader: asyncio.StreamReader, writer: asyncio.StreamWriter, request: bytes
) -> tuple[int, bytes]:
    """One keep-alive HTTP/1.1 exchange on an open connection: (status, body)."""
    writer.write(request)
    head = await reader.readuntil(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    status = int(lines[0].split()[1])
    length = next(
        int(line.split(":", 1)[1]) for line in lines if line.lower().startswith("content-length:")
    )
    return status, await reader.readexactly(length)


async def _load(port: int, body: dict[str, Any], clients: int, seconds: float) -> dict[str, Any]:
    """``clients`` connections posting ``body`` back to back for ``seconds``. The client is a
    bare asyncio HTTP/1.1 loop (like wrk), so the load generator takes little of the CPU that
    the server under test shares with it."""
    payload = json.dumps(body).encode()
    request = (
        f"POST /transform HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
        f"Content-Type: application/json\r\nContent-Length: {len(payload)}\r\n\r\n"
    ).encode() + payload
    latencies: list[float] = []
    statuses: dict[str, int] = {}
    stop = time.monotonic() + seconds

    async def client() -> None:
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        try:
            while time.monotonic() < stop:
                t0 = time.perf_counter()
                code, answer = await _post(reader, writer, request)
                latencies.append(time.perf_counter() - t0)
                key = str(code)
                if code == 200:
                    key = _status(answer)
                statuses[key] = statuses.get(key, 0) + 1
        finally:
            writer.close()

    started = time.monotonic()
    await asyncio.gather(*(client() for _ in range(clients)))
    elapsed = time.monotonic() - started
    ms = sorted(x * 1000 for x in latencies)

    def pct(q: float) -> float:
        return ms[min(len(ms) - 1, int(q * len(ms)))]

    return {
        "requests": len(ms),
        "seconds": elapsed,
        "plans_per_s": len(ms) / elapsed,
        "p50_ms": pct(0.5),
        "p99_ms": pct(0.99),
        "statuses": statuses,
    }


def _cpu(pid: int) -> dict[str, float]:
    """CPU seconds so far of the server process and of its children (the planning pool)."""
    server = psutil.Process(pid)
    children = server.children(recursive=True)
    return {
        "server": sum(server.cpu_times()[:2]),
        "pool": sum(sum(c.cpu_times()[:2]) for c in children if c.is_running()),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.throughput_bench", description=__doc__)
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--pool", type=int, default=2)
    parser.add_argument("--smoothness", choices=("smooth", "linear"), default="smooth")
    parser.add_argument("--out", help="write the JSON here (nothing is written without it)")
    args = parser.parse_args(argv)
    port = _free_port()
    env = {**os.environ, "FORMATION_POOL_SIZE": str(args.pool)}
    server = subprocess.Popen(
        [sys.executable, "-m", "api.cli", "-q", "serve", "--port", str(port)],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                if httpx.get(url + "/healthz", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("the server did not start")
            time.sleep(0.2)
        body = small_request(args.smoothness)
        asyncio.run(_load(port, body, 2, 2.0))  # warm up
        before, client_before = _cpu(server.pid), time.process_time()
        result = asyncio.run(_load(port, body, args.clients, args.seconds))
        after, client_after = _cpu(server.pid), time.process_time()
    finally:
        server.terminate()
        server.wait(timeout=30)
    per = 1000.0 / max(1, result["requests"])
    result.update(
        clients=args.clients,
        pool=args.pool,
        smoothness=args.smoothness,
        cpu_ms_per_request={
            "server": (after["server"] - before["server"]) * per,
            "pool": (after["pool"] - before["pool"]) * per,
            "client": (client_after - client_before) * per,
        },
    )
    cpu = result["cpu_ms_per_request"]
    print(
        f"{args.clients} clients, pool {args.pool}, {args.smoothness}: "
        f"{result['plans_per_s']:.1f} plans/s, p50 {result['p50_ms']:.1f} ms, "
        f"p99 {result['p99_ms']:.1f} ms ({result['requests']} requests: {result['statuses']}); "
        f"CPU ms per request: server {cpu['server']:.2f}, pool {cpu['pool']:.2f}, "
        f"client {cpu['client']:.2f}"
    )
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
