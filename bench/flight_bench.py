"""The flight benchmark: ``python -m bench.flight_bench [--cases ...] [--workers N] [--out FILE]``.

Per case (the smooth bench's requests: the antipodal swap of 20, a polygon of 17 to a Möbius
line, a polygon of 6 through a tunnel, a random exchange of 30), the plan at ``robot.margin`` 0
is flown on rotorpy's Crazyflie (:func:`sim.flight.fly`, the same as ``formation fly``), then
the request is planned again at the flight's ``recommended_margin`` and that plan is flown (and
once more at the second flight's recommendation if that one is not ok). Per row: the margin,
the plan's status and makespan, the flown vehicles' largest tracking error, their smallest
separation over 2R and obstacle clearance over R, whether the flight is ok, and the wall time
of planning and of the flight (``--workers`` processes, one per CPU by default). Prints the
table (on stderr when the JSON goes to stdout) and writes JSON only to ``--out``; exits 1 unless
every case flies ok at its recommended margin.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from dataclasses import replace
from typing import Any

import numpy as np

from api.contract.convert import (
    json_safe,
    parse_request,
    problem_from_request,
    trajectory_from_schema,
)
from api.outfile import write_text
from api.pipeline import run
from bench.run import machine
from bench.smooth_bench import (
    R,
    SmoothCase,
    antipodal_swap,
    corridor,
    mobius_line,
    random_exchange,
    with_smoothness,
)
from planner.errors import InvalidInputError
from planner.problem import Problem
from sim.flight import fly

#: Room the cases leave for a margin: starts and goals at least 2(R + ROOM) apart, so a plan
#: at any margin up to ROOM has starts and goals that keep it.
ROOM = 0.2


def spaced_exchange(n: int, side: float, seed: int = 0) -> dict[str, Any]:
    """``n`` robots at random in a ``side`` m box, at least 2(R + ROOM) apart, exchange places
    (robot i to where robot ``perm[i]`` started, a seeded permutation, assignment keep)."""
    rng = np.random.default_rng(seed)
    points: list[np.ndarray] = []
    while len(points) < n:
        p = rng.uniform(0.0, side, 2)
        if all(np.linalg.norm(p - q) >= 2 * (R + ROOM) for q in points):
            points.append(p)
    starts = np.array(points)
    request = random_exchange(2)
    request["start"] = {"points": starts.tolist()}
    request["target"] = {"points": starts[rng.permutation(n)].tolist()}
    return request


def on_circle(request: dict[str, Any], radius: float) -> dict[str, Any]:
    out = copy.deepcopy(request)
    out["start"]["polygon"]["radius"] = radius
    return out


CASES = (
    # The smooth bench's own swap (1 m circle, neighbours 0.31 m apart): at margin 0 only, as
    # no margin above 0.056 m fits its starts (the next row says so).
    SmoothCase("antipodal_swap_1m", 20, antipodal_swap(20)),
    # The circles of 2 m leave neighbours 0.63 m (n = 20) and 0.73 m (n = 17) apart: on the
    # smooth bench's 1 m circles no margin above 0.056 m and 0.083 m fits the starts.
    SmoothCase("antipodal_swap", 20, on_circle(antipodal_swap(20), 2.0)),
    SmoothCase("mobius_circle_to_line", 17, on_circle(mobius_line(17), 2.0)),
    SmoothCase("corridor_polygon", 6, corridor(6)),
    SmoothCase("random_exchange", 30, spaced_exchange(30, 6.0)),
)
#: Margins tried after the first flight: its recommendation, then (if needed) the next one's.
MAX_ROUNDS = 3
#: The cores the "30 robots, 10 s plan" projection assumes (this machine's).
WORKERS_TARGET = 2


def with_margin(request: dict[str, Any], margin: float) -> dict[str, Any]:
    out = copy.deepcopy(request)
    out["robot"]["margin"] = margin
    return out


def fly_case(case: SmoothCase, margin: float, workers: int) -> dict[str, Any]:
    """Plan ``case`` at ``margin`` and fly the plan: one row."""
    request = with_margin(case.request, margin)
    started = time.perf_counter()
    try:
        plan = run.plan(parse_request(request))
    except InvalidInputError as exc:  # the margin does not fit the starts or goals
        return {"case": case.name, "n": case.n, "margin": margin, "status": "invalid",
                "makespan": None, "plan_s": 0.0, "flight": None, "reason": str(exc)}  # fmt: skip
    plan_s = time.perf_counter() - started
    row: dict[str, Any] = {
        "case": case.name,
        "n": case.n,
        "margin": margin,
        "status": plan.status,
        "makespan": plan.metrics.makespan,
        "plan_s": plan_s,
    }
    if plan.status != "ok" or plan.trajectory is None:
        return {**row, "flight": None, "reason": plan.reason}
    base = problem_from_request(parse_request(request))
    problem = Problem.build(base.starts, np.asarray(plan.goals), base.robot, base.obstacles)
    report = fly(problem, trajectory_from_schema(plan.trajectory), workers=workers)
    return {
        **row,
        "ok": report.ok,
        "max_tracking_error": report.max_tracking_error,
        "flown_separation_over_2R": report.min_separation / (2 * R),
        "flown_clearance_over_R": report.min_clearance / R,
        "recommended_margin": report.recommended_margin,
        "fly_s": report.compute_time_s,
        "fly_cpu_s": report.compute_cpu_s,
        # CPU s per vehicle-second flown: a 30-robot, 10 s plan (12 s flown) costs 360 times it.
        "cpu_per_vehicle_s": report.compute_cpu_s / (case.n * report.flown_s),
        "flown_s": report.flown_s,
        "flight": json_safe(report.to_dict()),
    }


def run_case(case: SmoothCase, workers: int) -> list[dict[str, Any]]:
    rows = [fly_case(case, 0.0, workers)]
    for _ in range(MAX_ROUNDS - 1):
        last = rows[-1]
        if "recommended_margin" not in last or (last["ok"] and last["margin"] > 0):
            break
        margin = max(last["recommended_margin"], 1.25 * last["margin"])
        rows.append(fly_case(case, round(margin, 3), workers))
    print(table(rows, header=False), file=sys.stderr, flush=True)
    for r in rows:
        if r.get("reason"):
            print(f"  {r['case']} at margin {r['margin']:g}: {r['reason']}", file=sys.stderr)
    return rows


def _fmt(value: Any, spec: str) -> str:
    width = int(spec.split(".")[0])
    return f"{'-':>{width}}" if value is None else format(value, spec)


HEADER = (
    f"{'case':<22} {'n':>3} {'margin m':>8} {'status':>7} {'T s':>6} {'track m':>8} "
    f"{'sep/2R':>7} {'clr/R':>6} {'flown':>6} {'plan s':>7} {'fly s':>6} {'cpu s':>6}"
)


def table(rows: list[dict[str, Any]], header: bool = True) -> str:
    lines = [HEADER] if header else []
    for r in rows:
        clear = r.get("flown_clearance_over_R")
        lines.append(
            f"{r['case']:<22} {r['n']:>3} {r['margin']:>8.3f} {r['status']:>7} "
            f"{_fmt(r['makespan'], '6.2f')} {_fmt(r.get('max_tracking_error'), '8.4f')} "
            f"{_fmt(r.get('flown_separation_over_2R'), '7.3f')} "
            f"{'-' if clear is None or not np.isfinite(clear) else format(clear, '6.2f'):>6} "
            f"{('ok' if r.get('ok') else 'NOT') if 'ok' in r else '-':>6} "
            f"{r['plan_s']:>7.1f} {_fmt(r.get('fly_s'), '6.1f')} {_fmt(r.get('fly_cpu_s'), '6.1f')}"
        )
    return "\n".join(lines)


def summary(rows: list[dict[str, Any]]) -> list[str]:
    """Per case: the margin it flew ok at, and what that margin cost in makespan."""
    lines = []
    for name in dict.fromkeys(r["case"] for r in rows):
        mine = [r for r in rows if r["case"] == name and r["status"] == "ok"]
        first, last = mine[0] if mine else None, mine[-1] if mine else None
        if first is None or last is None or last is first:
            lines.append(f"{name}: flown at margin 0 only")
            continue
        cost = last["makespan"] / first["makespan"] - 1.0
        verdict = "ok" if last.get("ok") else "NOT ok"
        lines.append(
            f"{name}: margin {last['margin']:.3f} m flies {verdict}; makespan "
            f"{first['makespan']:.2f} -> {last['makespan']:.2f} s ({100 * cost:+.1f} %)"
        )
    rates = [r["cpu_per_vehicle_s"] for r in rows if r.get("cpu_per_vehicle_s")]
    if rates:
        rate = float(np.median(rates))
        lines.append(
            f"flight CPU: median {1000 * rate:.0f} ms per vehicle-second flown; a 30-robot, 10 s "
            f"plan (12 s flown) is {360 * rate:.0f} CPU s, {360 * rate / WORKERS_TARGET:.0f} s "
            f"wall on {WORKERS_TARGET} idle cores"
        )
    return lines


def write_results(
    out: str, rows: list[dict[str, Any]], workers: int, smoothness: str = "smooth"
) -> None:
    doc = {
        "machine": machine(),
        "workers": workers,
        "smoothness": smoothness,
        "summary": summary(rows),
        "cases": rows,
    }
    write_text(out, json.dumps(json_safe(doc), indent=2) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.flight_bench", description=__doc__)
    parser.add_argument("--cases", nargs="*", help="case names (default: all)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", help="write the JSON results here (- for stdout)")
    parser.add_argument(
        "--smoothness", choices=("smooth", "c2"), default="smooth", help="planner.smoothness"
    )
    args = parser.parse_args(argv)
    chosen = [
        replace(c, request=with_smoothness(c.request, args.smoothness))
        for c in CASES
        if not args.cases or c.name in args.cases
    ]
    print(HEADER, file=sys.stderr)
    rows: list[dict[str, Any]] = []
    for case in chosen:
        rows += run_case(case, args.workers)
        if args.out and args.out != "-":  # after every case, so a long run keeps what it did
            write_results(args.out, rows, args.workers, args.smoothness)
    to_stdout = args.out == "-"
    lines = summary(rows)
    print(table(rows) + "\n" + "\n".join(lines), file=sys.stderr if to_stdout else sys.stdout)
    if args.out:
        write_results(args.out, rows, args.workers, args.smoothness)
    final = {r["case"]: r for r in rows if r["status"] != "invalid"}  # at the margin it needs
    return 0 if all(r.get("ok") and r["margin"] > 0 for r in final.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
