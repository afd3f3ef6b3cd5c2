"""How long a request takes against its ``planner.time_limit_s``: the cases of issue 22, items 2
to 4, each timed from reading the request to the encoded answer (the interpreter's start-up and
first imports aside: every case is run once before it is timed).

    python -m bench.deadline_bench [--cases NAME ...] [--out FILE]

Cases: ``obstacle_prep`` (one 1,000-vertex star obstacle validated and split into convex
pieces, the best of 10), ``stars_cli`` (20 such stars with a 0.1 s limit, as ``formation plan``
runs it, in process), ``big_http`` (a 2.6 MB body of 114 stars with a 1 s limit, over HTTP to a
real ``formation serve``), ``grid_2000`` (2,000 robots grid to grid, 0.5 s), ``sample_dt_200``
(a 200-robot grid with ``output.sample_dt`` 0.001 s, 5 s), ``method1_300`` (method 1 at
n = 300, 1 s) and ``mobius_1000`` (a polygon of 1,000 robots to a Möbius line, the default
limits). Prints a table (wall time, limit, status, reason); writes JSON with ``--out``.
The machine's load counts: compare runs on the same machine.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from bench.request_bench import grid_request
from bench.run import machine


def _stars(count: int, vertices: int = 1000) -> list[dict[str, Any]]:
    a = np.linspace(0.0, 2 * np.pi, vertices, endpoint=False)
    r = np.where(np.arange(vertices) % 2 == 0, 1.0, 0.5)
    return [
        {
            "polygon": np.c_[10 + 3 * (k % 5) + r * np.cos(a), 3 * (k // 5) + r * np.sin(a)]
            .round(6)
            .tolist()
        }
        for k in range(count)
    ]


def star_request(count: int, limit: float) -> dict[str, Any]:
    return {
        "start": {"points": [[0, 0], [1, 0]]},
        "target": {"points": [[0, 2], [1, 2]]},
        "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
        "obstacles": _stars(count),
        "planner": {"time_limit_s": limit},
    }


def _in_process(data: dict[str, Any]) -> tuple[float, dict[str, Any]]:
    """``formation plan`` in this process: (seconds from reading the file to the answer, it; a
    refused request's answer is its exit code and the line it printed)."""
    from api.cli.main import main

    with tempfile.TemporaryDirectory() as tmp:
        req, out = Path(tmp) / "req.json", Path(tmp) / "plan.json"
        req.write_text(json.dumps(data))
        with contextlib.redirect_stderr(io.StringIO()):
            main(["plan", str(req), "--out", str(out), "-q"])  # warm: imports, caches
        out.unlink(missing_ok=True)
        err = io.StringIO()
        started = time.perf_counter()
        with contextlib.redirect_stderr(err):
            code = main(["plan", str(req), "--out", str(out), "-q"])
        elapsed = time.perf_counter() - started
        if not out.exists():  # refused: the one line the command printed is the reason
            return elapsed, {"status": f"exit {code}", "reason": err.getvalue().strip()}
        return elapsed, json.loads(out.read_text())


def obstacle_prep() -> tuple[float, float | None, dict[str, Any]]:
    from planner.problem import Obstacle

    points = _stars(1)[0]["polygon"]
    best = min(_timed(lambda: Obstacle.from_points(points).convex_parts) for _ in range(10))
    pieces = len(Obstacle.from_points(points).convex_parts)
    return best, None, {"status": "-", "reason": f"{pieces} convex pieces"}


def _timed(fn: Callable[[], Any]) -> float:
    started = time.perf_counter()
    fn()
    return time.perf_counter() - started


def stars_cli() -> tuple[float, float | None, dict[str, Any]]:
    elapsed, answer = _in_process(star_request(20, 0.1))
    return elapsed, 0.1, answer


def big_http() -> tuple[float, float | None, dict[str, Any]]:
    import httpx

    from tests.servers import running_server

    body = json.dumps(star_request(114, 1.0))
    with running_server() as url:
        post = lambda: httpx.post(  # noqa: E731
            f"{url}/transform",
            content=body,
            headers={"content-type": "application/json"},
            timeout=300,
        )
        post()  # warm the planning process
        started = time.perf_counter()
        resp = post()
        elapsed = time.perf_counter() - started
    answer = resp.json()
    answer["reason"] = f"{len(body) / 1e6:.1f} MB body; {answer.get('reason')}"
    return elapsed, 1.0, answer


def grid_2000() -> tuple[float, float | None, dict[str, Any]]:
    data = grid_request(2000, "smooth")
    data["planner"]["time_limit_s"] = 0.5
    elapsed, answer = _in_process(data)
    return elapsed, 0.5, answer


def sample_dt_200() -> tuple[float, float | None, dict[str, Any]]:
    data = grid_request(200, "smooth")
    data["planner"]["time_limit_s"] = 5.0
    data["output"] = {"sample_dt": 0.001}  # item 3: was an 80 to 140 MB answer after 7.6 s
    elapsed, answer = _in_process(data)
    return elapsed, 5.0, answer


def method1_300() -> tuple[float, float | None, dict[str, Any]]:
    data = {
        "start": {"polygon": {"n": 300, "radius": 20.0}},
        "target": {"macroscopic": {"shaping_radii": ["auto", 0.0]}},
        "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
        "planner": {"time_limit_s": 1.0},
    }
    elapsed, answer = _in_process(data)
    return elapsed, 1.0, answer


def mobius_1000() -> tuple[float, float | None, dict[str, Any]]:
    data = {
        "start": {"polygon": {"n": 1000, "radius": 40.0}},
        "target": {"mobius": {"map": "circle_to_line"}},
        "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
    }
    elapsed, answer = _in_process(data)
    return elapsed, 10.0, answer


CASES: dict[str, Callable[[], tuple[float, float | None, dict[str, Any]]]] = {
    "obstacle_prep": obstacle_prep,
    "stars_cli": stars_cli,
    "big_http": big_http,
    "grid_2000": grid_2000,
    "sample_dt_200": sample_dt_200,
    "method1_300": method1_300,
    "mobius_1000": mobius_1000,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.deadline_bench", description=__doc__)
    parser.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    parser.add_argument("--out", help="write the results as JSON here")
    args = parser.parse_args(argv)
    rows = []
    print(f"{'case':<14} {'wall s':>8} {'limit s':>8}  status       reason")
    for name in args.cases:
        elapsed, limit, answer = CASES[name]()
        row = {
            "case": name,
            "wall_s": elapsed,
            "limit_s": limit,
            "status": answer.get("status"),
            "reason": answer.get("reason"),
        }
        rows.append(row)
        shown = "-" if limit is None else f"{limit:g}"
        reason = (row["reason"] or "")[:90]
        print(f"{name:<14} {elapsed:8.3f} {shown:>8}  {row['status']!s:<12} {reason}", flush=True)
    if args.out:
        doc = {"machine": machine(), "cases": rows}
        Path(args.out).write_text(json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
