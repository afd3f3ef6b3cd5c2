"""The trajectory benchmark: ``python -m bench.run [--quick] [--out FILE | --update-committed]``.

Prints a table (on stderr when the JSON goes to stdout) and writes JSON with the machine
description to ``--out`` (``-`` for stdout); the committed :data:`COMMITTED` is rewritten only
when asked (``--update-committed``), so a quick run never overwrites the published numbers. Plan
time is the median over runs (3, or 1 with ``--quick``) of ``plan_trajectory(problem, "auto")``,
certification included (``polygon_to_line_macro`` rows: method 1's transform and the pattern
timing, certified).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from api.outfile import write_text
from bench.cases import all_cases
from bench.check import independent_violations
from planner.bounds import makespan_lower_bound, path_length_lower_bound
from planner.problem import Status
from planner.trajectory import PlanOptions, load_planners, plan_trajectory

#: The results committed with the code (README, Benchmarks).
COMMITTED = Path(__file__).resolve().parent / "results.json"


def machine() -> dict[str, Any]:
    return {
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        # other work on the machine inflates wall times: the 1, 5 and 15 min load averages
        "load_average": [round(x, 2) for x in os.getloadavg()],
    }


def run_case(case: Any, repeats: int) -> dict[str, Any]:
    problem = case.build()
    times: list[float] = []
    result = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        if case.plan is not None:
            result = case.plan(problem)
        else:
            options = PlanOptions(time_limit_s=case.time_limit_s, refine=case.refine)
            result = plan_trajectory(problem, "auto", options)
        times.append(time.perf_counter() - t0)
    assert result is not None
    r = problem.robot
    row: dict[str, Any] = {
        "case": case.name,
        "n": case.n,
        "planner": result.solver.method,
        "status": result.status.value,
        "plan_time_s": statistics.median(times),
        "attempts": [list(a) for a in result.solver.attempts],
        "reason": result.reason,
    }
    ok = result.status is Status.OK and result.plan is not None
    if result.plan is not None:
        plan = result.plan
        lb_t = makespan_lower_bound(problem.starts, problem.goals, r.max_speed, r.max_accel)
        lb_l = path_length_lower_bound(problem.starts, problem.goals)
        cert = result.certificate
        row.update(
            makespan=plan.makespan,
            makespan_ratio=plan.makespan / lb_t,
            path_ratio=float(plan.path_lengths.sum()) / lb_l if lb_l > 0 else 1.0,
            min_sep_ratio=float(cert.min_separation) / (2 * r.radius) if cert else None,
        )
    independent = independent_violations(problem, result.plan) if ok and result.plan else []
    row["certified"] = ok
    if not ok:
        row["independent_check"] = "-"
    else:
        row["independent_check"] = "pass" if not independent else "; ".join(independent)
    return row


def fmt(row: dict[str, Any]) -> str:
    def num(key: str, spec: str) -> str:
        v = row.get(key)
        return format(v, spec) if isinstance(v, float) else "-"

    return (
        f"{row['case']:<24} {row['n']:>5} {row['planner']:<9} {row['plan_time_s'] * 1e3:>9.1f} "
        f"{num('makespan_ratio', '.3f'):>8} {num('path_ratio', '.3f'):>8} "
        f"{num('min_sep_ratio', '.3f'):>8} {('yes' if row['certified'] else row['status']):>10} "
        f"{row['independent_check']:>6}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="one run per case instead of three")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--out", default=None, help="write the JSON here (- for stdout)")
    where.add_argument(
        "--update-committed",
        action="store_true",
        help=f"rewrite the committed {COMMITTED.parent.name}/{COMMITTED.name}",
    )
    parser.add_argument("--only", default=None, help="run only cases whose name contains this")
    args = parser.parse_args(argv)
    out = str(COMMITTED) if args.update_committed else args.out
    table = sys.stderr if out == "-" else sys.stdout
    warnings.simplefilter("ignore")  # qpsolvers reports OSQP statuses as warnings
    info = machine()
    runs = 1 if args.quick else 3
    load_planners()  # one-off imports (CasADi, OSQP) are not charged to the first case
    print(
        f"# {info['platform']}, {info['cpu_count']} CPUs, Python {info['python']}, "
        f"numpy {info['numpy']}; plan time is the median of {runs} run(s)",
        file=table,
    )
    print(
        f"{'case':<24} {'n':>5} {'planner':<9} {'time ms':>9} {'T/LB':>8} {'L/LB':>8} "
        f"{'sep/2R':>8} {'certified':>10} {'indep':>6}",
        file=table,
    )
    rows = []
    for case in all_cases():
        if args.only and args.only not in case.name:
            continue
        row = run_case(case, runs)
        rows.append(row)
        print(fmt(row), file=table, flush=True)
    if out is None:
        print("# no JSON written (--out FILE, or --update-committed for bench/results.json)")
        return 0
    doc = {"machine": info, "quick": args.quick, "runs": runs, "results": rows}
    write_text(out, json.dumps(doc, indent=2) + "\n")
    print(f"# wrote {'stdout' if out == '-' else out}", file=table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
