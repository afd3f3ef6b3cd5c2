"""The service under load and faults, measured on a real `formation serve`:

- server memory and threads while ``--jobs`` jobs of ``--requests`` requests are submitted
  (refused with 429 past the queue's bounds, or queued);
- ``/healthz`` latency (p50, p99) while those jobs are submitted and run;
- SIGTERM with jobs queued: seconds until the process has exited;
- SIGKILL: planning processes still alive 5 s later.

    python -m bench.service_bench [--jobs 40] [--requests 10000] [--out FILE]

Prints a table; writes JSON only with ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parent.parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _status(pid: int) -> dict[str, int]:
    """RSS (kB) and threads of a process, from /proc."""
    out = {"rss_kb": 0, "threads": 0}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            out["rss_kb"] = int(line.split()[1])
        elif line.startswith("Threads:"):
            out["threads"] = int(line.split()[1])
    return out


def _descendants(pid: int) -> list[int]:
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[0] != "Z":
                parents[int(entry.name)] = int(fields[1])
    found, frontier = [], [pid]
    while frontier:
        parent = frontier.pop()
        kids = [p for p, pp in parents.items() if pp == parent]
        found += kids
        frontier += kids
    return found


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _start(jobs_dir: str, pool: int) -> tuple[subprocess.Popen[bytes], str]:
    port = _free_port()
    env = {**os.environ, "FORMATION_JOBS_DIR": jobs_dir, "FORMATION_POOL_SIZE": str(pool)}
    cmd = [sys.executable, "-m", "api.cli", "-q", "serve", "--port", str(port)]
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            if httpx.get(url + "/healthz", timeout=1).status_code == 200:
                return proc, url
        except httpx.TransportError:
            time.sleep(0.2)
    proc.kill()
    raise RuntimeError("the server did not start")


def _job_body(count: int) -> bytes:
    line = json.dumps(
        {
            "start": {"polygon": {"n": 6, "radius": 1.0}},
            "target": {"elementary": {"rotate_deg": 20.0}},
            "planner": {"time_limit_s": 5.0},
        }
    )
    return ("\n".join([line] * count) + "\n").encode()


def measure(jobs: int, requests: int, pool: int) -> dict[str, Any]:
    out: dict[str, Any] = {"jobs": jobs, "requests_per_job": requests, "pool_size": pool}
    with tempfile.TemporaryDirectory() as jobs_dir:
        proc, url = _start(jobs_dir, pool)
        out["before"] = _status(proc.pid)
        latencies: list[float] = []
        stop = threading.Event()

        def poll() -> None:
            with httpx.Client(base_url=url, timeout=10) as http:
                while not stop.is_set():
                    t0 = time.perf_counter()
                    http.get("/healthz")
                    latencies.append(time.perf_counter() - t0)
                    time.sleep(0.02)

        poller = threading.Thread(target=poll, daemon=True)
        poller.start()
        body = _job_body(requests)
        codes: dict[int, int] = {}
        peak = dict(out["before"])
        with httpx.Client(base_url=url, timeout=120) as http:
            for _ in range(jobs):
                answer = http.post(
                    "/jobs", content=body, headers={"content-type": "application/x-ndjson"}
                )
                codes[answer.status_code] = codes.get(answer.status_code, 0) + 1
                now = _status(proc.pid)
                peak = {k: max(peak[k], now[k]) for k in peak}
        time.sleep(3.0)  # the jobs run for a while
        stop.set()
        poller.join()
        out["answers"] = {str(k): v for k, v in sorted(codes.items())}
        out["peak"] = peak
        ms = sorted(x * 1000 for x in latencies)
        out["healthz_ms"] = {
            "n": len(ms),
            "p50": statistics.median(ms),
            "p99": ms[min(len(ms) - 1, int(0.99 * len(ms)))],
        }
        workers = _descendants(proc.pid)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=120)
        out["sigterm_exit_s"] = time.monotonic() - t0
        time.sleep(1.0)
        out["left_after_sigterm"] = sum(_alive(p) for p in workers)

        proc, url = _start(jobs_dir, pool)  # the queued jobs resume here
        time.sleep(2.0)
        workers = _descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        time.sleep(5.0)
        left = [p for p in workers if _alive(p)]
        out["left_5s_after_sigkill"] = len(left)
        for pid in left:
            os.kill(pid, signal.SIGKILL)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.service_bench", description=__doc__)
    parser.add_argument("--jobs", type=int, default=40)
    parser.add_argument("--requests", type=int, default=10_000)
    parser.add_argument("--pool", type=int, default=2)
    parser.add_argument("--out", help="write the JSON here (nothing is written without it)")
    args = parser.parse_args(argv)
    result = measure(args.jobs, args.requests, args.pool)
    rows = [
        ("jobs submitted", f"{args.jobs} x {args.requests} requests"),
        ("answers", ", ".join(f"{k}: {v}" for k, v in result["answers"].items())),
        ("server RSS before / peak (MB)", f"{result['before']['rss_kb'] / 1024:.0f} / "
         f"{result['peak']['rss_kb'] / 1024:.0f}"),
        ("server threads before / peak", f"{result['before']['threads']} / "
         f"{result['peak']['threads']}"),
        ("/healthz p50 / p99 (ms)", f"{result['healthz_ms']['p50']:.1f} / "
         f"{result['healthz_ms']['p99']:.1f} ({result['healthz_ms']['n']} calls)"),
        ("SIGTERM with jobs queued: exit (s)", f"{result['sigterm_exit_s']:.2f}"),
        ("processes left after SIGTERM", str(result["left_after_sigterm"])),
        ("processes left 5 s after SIGKILL", str(result["left_5s_after_sigkill"])),
    ]  # fmt: skip
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
