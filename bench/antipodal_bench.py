"""Antipodal swap benchmark (issue 13 item 3): every robot on a circle goes to the opposite point,
keep assignment, planned the way the product plans (``plan_trajectory`` with ``auto``).

For each n: the makespan over the straight distance at full speed (``2 r / max_speed``), the
planner that won (with the symmetric SCP's lane count), the CPU seconds of the plan call and the
certificate's verdict. Prints a table; writes JSON only with ``--out``.

    .venv/bin/python -m bench.antipodal_bench [--sizes 10 20 50] [--out antipodal.json]
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from bench.cases import antipodal
from planner.certificate import certify
from planner.trajectory import PlanOptions, load_planners, plan_trajectory

SIZES = (10, 20, 50, 100, 200, 500, 1000)
TIME_LIMIT_S = 60.0


def run_one(n: int) -> dict[str, Any]:
    """Plan the antipodal swap of ``n`` robots with ``auto`` and measure it."""
    problem = antipodal(n)
    distance = 2.0 * float(np.linalg.norm(problem.starts[0]))
    c0 = time.process_time()
    result = plan_trajectory(problem, "auto", PlanOptions(time_limit_s=TIME_LIMIT_S))
    cpu = time.process_time() - c0
    plan = result.plan
    ratio = plan.makespan / (distance / problem.robot.max_speed) if plan is not None else None
    lanes = result.extra.get("lanes")
    return {
        "n": n,
        "status": result.status.value,
        "ratio": ratio,
        "planner": result.solver.method + (f" ({lanes} lanes)" if lanes else ""),
        "cpu_s": cpu,
        "certified": bool(plan is not None and certify(problem, plan).ok),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--out", help="write the rows as JSON to this file")
    args = parser.parse_args(argv)
    load_planners()  # imports outside the timed calls
    print(f"{'n':>5} {'ratio':>7} {'planner':<18} {'cpu s':>7} certified")
    rows = []
    for n in args.sizes:
        row = run_one(n)
        rows.append(row)
        ratio = f"{row['ratio']:.3f}" if row["ratio"] is not None else row["status"]
        print(f"{n:>5} {ratio:>7} {row['planner']:<18} {row['cpu_s']:>7.2f} {row['certified']}")
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
