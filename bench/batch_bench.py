"""Throughput of ``formation batch``: generate N varied small requests, run the real CLI with each
worker count (fresh output and database each time), print a table and write JSON.

    python -m bench.batch_bench --count 1000 --workers 1 2

The mix (by line number): Möbius circle->line, elementary rotations about the centroid and about
a robot, polygon->polygon with explicit goals, macroscopic deflations, n = 4..10; 1 line in 50 is
invalid and 1 in 100 infeasible (a goal inside an obstacle), so the failure paths are timed too.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_JSON = Path(__file__).with_name("batch_results.json")


def make_request(k: int) -> dict[str, Any] | str:
    """Request number ``k`` of the benchmark (a string for a line that is not even JSON)."""
    if k % 50 == 24:
        return '{"start": {"polygon": ' if k % 100 == 24 else {"start": {"polygon": {"n": 1}}}
    n = 4 + k % 7
    start = {"polygon": {"n": n, "radius": 1.0 + 0.05 * (k % 5), "orientation_deg": 3.0 * k}}
    planner = {"time_limit_s": 5.0}
    if k % 100 == 99:
        box = [[1.8, -0.2], [2.2, -0.2], [2.2, 0.2], [1.8, 0.2]]
        return {
            "id": f"q{k:05d}",
            "start": {"points": [[0.0, 0.0], [0.0, 1.0]]},
            "target": {"points": [[2.0, 0.0], [2.0, 1.0]]},
            "obstacles": [{"polygon": box}],
            "planner": planner,
        }
    kind = k % 10
    if kind in (0, 1, 2):
        target: dict[str, Any] = {"mobius": {"map": "circle_to_line", "variant": "exact"}}
    elif kind in (3, 4):
        target = {"elementary": {"rotate_deg": 10.0 + (7 * k) % 170}}
    elif kind in (5, 6):
        target = {"elementary": {"rotate_deg": -15.0 - (5 * k) % 90, "about": k % n}}
    elif kind in (7, 8):
        target = {"polygon": {"n": n, "radius": 1.6, "orientation_deg": 11.0 * k}}
    else:
        target = {"macroscopic": {"shaping_radii": [1.6, 0.0]}}
    return {"id": f"q{k:05d}", "start": start, "target": target, "planner": planner}


def write_input(path: Path, count: int) -> None:
    with open(path, "w") as fh:
        for k in range(count):
            req = make_request(k)
            fh.write((req if isinstance(req, str) else json.dumps(req)) + "\n")


def run_once(inp: Path, workdir: Path, workers: int) -> dict[str, Any]:
    out = workdir / f"out-w{workers}.jsonl"
    cmd = [sys.executable, "-m", "api.cli", "batch", str(inp), "--out", str(out)]
    cmd += ["--workers", str(workers)]
    env = {k: v for k, v in os.environ.items() if k != "FORMATION_DASK_SCHEDULER"}
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"formation batch failed ({proc.returncode}):\n{proc.stderr}")
    counts = Counter(json.loads(line)["status"] for line in out.read_text().splitlines())
    return {
        "workers": workers,
        "wall_s": round(wall, 3),
        "summary": proc.stdout.strip(),
        "counts": dict(sorted(counts.items())),
        "requests": sum(counts.values()),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=1000, help="number of requests")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--json", type=Path, default=DEFAULT_JSON, help="where to write results")
    args = parser.parse_args(argv)

    rows = []
    with tempfile.TemporaryDirectory(prefix="batch-bench-") as tmp:
        inp = Path(tmp) / "in.jsonl"
        write_input(inp, args.count)
        for workers in args.workers:
            row = run_once(inp, Path(tmp), workers)
            row["requests_per_s"] = round(row["requests"] / row["wall_s"], 2)
            rows.append(row)

    header = f"{'workers':>7} {'requests':>8} {'wall s':>8} {'req/s':>8}  counts"
    print(header)
    print("-" * len(header))
    for r in rows:
        counts = ", ".join(f"{k} {v}" for k, v in r["counts"].items())
        print(
            f"{r['workers']:>7} {r['requests']:>8} {r['wall_s']:>8.2f} {r['requests_per_s']:>8.1f}"
            f"  {counts}"
        )
    given = sys.argv[1:] if argv is None else argv
    doc = {
        "command": "python -m bench.batch_bench " + " ".join(given),
        "count": args.count,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "note": "wall time of the whole `formation batch` process (start-up and pool included)",
        "runs": rows,
    }
    args.json.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
