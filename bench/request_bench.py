"""The whole request, as the CLI and the service run it (parse, plan, encode), with a breakdown
per stage, CPU and wall, and a scaling table with its growth exponent.

    python -m bench.request_bench [--sizes 10 100 1000] [--smoothness smooth] [--out FILE]

The request is a grid of robots translated and mirrored onto another grid (explicit goals, the
``min_sum`` assignment): every stage has work at every size. The stages are read from a profile of
one run (cumulative time of the function that does each): ``parse`` (the contract), ``goals``
(goal making, assignment included), ``assignment``, ``plan`` (the planners themselves),
``cert`` (the linear certificate, of the candidates and of the sampled waypoints), ``smooth``
(smoothing, the curve's certificate included) and ``curve_cert`` (that certificate alone),
``validate`` (the integrator), ``answer`` (the typed response built from the results: arrays to
lists, the reports as models), ``encode`` (JSON). Sizes 10 to 5000 by default.
Prints a table; writes JSON only with ``--out``.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import math
import pstats
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from api.contract.convert import parse_request
from api.contract.encode import encode
from api.pipeline.run import plan

#: Stage -> (module path suffix, function name) whose cumulative time is the stage's.
STAGES: dict[str, tuple[str, str]] = {
    "goals": ("planner/transformation.py", "resolve_goals"),
    "assignment": ("planner/assignment/__init__.py", "assign_goals"),
    "certificate": ("planner/certificate.py", "certify"),
    "plan": ("planner/trajectory/auto.py", "_run_one"),
    "smooth": ("planner/smooth/smoothing.py", "smooth_certified"),
    "curve_cert": ("planner/smooth/certify.py", "certify_trajectory"),
    "validate": ("sim/integrator/exact.py", "simulate_trajectory"),
    "validate_linear": ("sim/integrator/exact.py", "simulate_plan"),
    "answer": ("api/contract/convert.py", "plan_response"),
}


def grid_request(n: int, smoothness: str) -> dict[str, Any]:
    side = math.ceil(math.sqrt(n))
    k = np.arange(n)
    starts = np.stack([k % side, k // side], axis=1) * 1.0
    goals = starts[::-1] + [side + 3.0, 0.0]
    return {
        "start": {"points": starts.tolist()},
        "target": {"points": goals.tolist()},
        "robot": {"radius": 0.2, "max_speed": 1.0, "max_accel": 2.0},
        "planner": {"assignment": "min_sum", "time_limit_s": 60.0, "smoothness": smoothness},
    }


def _stage_times(profile: cProfile.Profile) -> dict[str, float]:
    stats = pstats.Stats(profile)
    out = dict.fromkeys(STAGES, 0.0)
    for (path, _, name), row in stats.stats.items():  # type: ignore[attr-defined]
        for stage, (suffix, func) in STAGES.items():
            if name == func and path.endswith(suffix):
                out[stage] += row[3]  # cumulative time
    return out


def measure(n: int, smoothness: str) -> dict[str, Any]:
    data = grid_request(n, smoothness)
    text = json.dumps(data)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    request = parse_request(json.loads(text))
    parsed = time.perf_counter()
    profile = cProfile.Profile()
    profile.enable()
    out = plan(request)
    profile.disable()
    planned = time.perf_counter()
    body = encode(out)
    wall1, cpu1 = time.perf_counter(), time.process_time()
    stages = _stage_times(profile)
    stages["parse"] = parsed - wall0
    stages["encode"] = wall1 - planned
    # _run_one holds the planner, its certificate and the acceptance check (smoothing with the
    # curve's certificate inside it, the integrator): the planners' own share is what is left.
    nested = ("certificate", "smooth", "validate", "validate_linear")
    stages["plan"] = max(0.0, stages["plan"] - sum(stages[k] for k in nested))
    return {
        "n": n,
        "status": out.status,
        "makespan": out.metrics.makespan,
        "wall_s": wall1 - wall0,
        "cpu_s": cpu1 - cpu0,
        "body_bytes": len(body),
        "stages_s": stages,
        "note": "stage times are cumulative profile times of one run (profiling adds overhead)",
    }


def growth_exponent(rows: list[dict[str, Any]]) -> float | None:
    """Least-squares slope of log(wall) against log(n)."""
    if len(rows) < 2:
        return None
    x = np.log([r["n"] for r in rows])
    y = np.log([max(r["wall_s"], 1e-9) for r in rows])
    return float(np.polyfit(x, y, 1)[0])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.request_bench", description=__doc__)
    sizes = [10, 30, 100, 300, 1000, 3000, 5000]
    parser.add_argument("--sizes", type=int, nargs="+", default=sizes)
    parser.add_argument("--smoothness", choices=("smooth", "linear"), default="smooth")
    parser.add_argument("--out", help="write the JSON here (nothing is written without it)")
    args = parser.parse_args(argv)
    rows = [measure(n, args.smoothness) for n in args.sizes]
    names = [
        "parse", "goals", "assignment", "plan", "cert", "smooth", "curve_cert", "validate",
        "answer", "encode",
    ]  # fmt: skip
    header = f"{'n':>6} {'status':>13} {'wall s':>8} {'cpu s':>8} " + " ".join(
        f"{name:>10}" for name in names
    )
    print(header)
    print("-" * len(header))
    for r in rows:
        st = r["stages_s"]
        validate = st["validate"] + st["validate_linear"]
        cells = [st["parse"], st["goals"], st["assignment"], st["plan"], st["certificate"]]
        cells.append(st["smooth"])
        cells += [st["curve_cert"], validate]
        cells += [st["answer"], st["encode"]]
        print(
            f"{r['n']:>6} {r['status']:>13} {r['wall_s']:>8.3f} {r['cpu_s']:>8.3f} "
            + " ".join(f"{c:>10.3f}" for c in cells)
        )
    exponent = growth_exponent(rows)
    if exponent is not None:
        print(f"growth exponent of the whole request (wall ~ n^k): k = {exponent:.2f}")
    if args.out:
        result = {"smoothness": args.smoothness, "rows": rows, "growth_exponent": exponent}
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
