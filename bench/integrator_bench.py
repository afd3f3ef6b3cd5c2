"""Integrator benchmark (issue 13 item 1): the stepping reference against the exact per-interval
integrator (``simulate_plan``, the validation of every linear plan), and validation's share of
the small request's CPU (smooth, linear with the exact integrator, linear as it was with the
stepping one).

Cases: the polygon of 10 to the Möbius line (smooth: ``simulate_trajectory`` on the curve,
stepping on the waypoints sampled from it; linear: both on the waypoint plan), the antipodal swap
of 50, and with ``--big`` the n = 1000 Möbius plan (209 waypoints, 1.76e5 s). First the small
request's validation share (request CPU in process: parse, plan, encode; validation CPU;
medians), the validation CPU of its linear plan with the times scaled by 1, 1e2, 1e4, and with
``--big`` the n = 1000 verdict and CPU; ``--shares-only`` stops there. Prints tables; writes
JSON only with ``--out``.

    .venv/bin/python -m bench.integrator_bench [--big] [--shares-only] [--repeat 5] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

import sim.integrator as si
from api.contract.convert import parse_request
from api.contract.encode import encode
from api.contract.schemas import TransformRequest
from api.pipeline import run
from planner.formation import Formation
from planner.problem import Plan, Problem, RobotLimits
from planner.targets import MobiusTarget
from planner.trajectory import PlanOptions, plan_trajectory
from planner.transformation import TransformationRequest, plan_transformation
from tests.stepping_reference import simulate_stepping

ROBOT = RobotLimits(radius=0.1, max_speed=1.0, max_accel=2.0)
SMALL: dict[str, Any] = {
    "start": {"polygon": {"n": 10, "radius": 1.0}},
    "target": {"mobius": {"map": "circle_to_line"}},
    "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
}


def _timed(fn: Callable[[], Any], repeat: int) -> tuple[float, float, Any]:
    """Best wall and CPU seconds over ``repeat`` runs, and the last result."""
    wall = cpu = float("inf")
    out = None
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        cpu = min(cpu, time.process_time() - c0)
        wall = min(wall, time.perf_counter() - w0)
    return wall, cpu, out


def _small(smoothness: str) -> dict[str, Any]:
    return {**SMALL, "planner": {"smoothness": smoothness}}


def _captured(request: dict[str, Any]) -> dict[str, tuple[Problem, Any]]:
    """The (problem, plan or trajectory) the pipeline validates for ``request``."""
    seen: dict[str, tuple[Problem, Any]] = {}
    traj, plan = si.simulate_trajectory, si.simulate_plan

    def grab_traj(problem: Problem, trajectory: Any, **kw: Any) -> si.ValidationReport:
        seen["trajectory"] = (problem, trajectory)
        return traj(problem, trajectory, **kw)

    def grab_plan(problem: Problem, waypoints: Plan, **kw: Any) -> si.ValidationReport:
        seen["plan"] = (problem, waypoints)
        return plan(problem, waypoints, **kw)

    si.simulate_trajectory, si.simulate_plan = grab_traj, grab_plan  # type: ignore[assignment]
    try:
        out = run.plan(parse_request(request))
    finally:
        si.simulate_trajectory, si.simulate_plan = traj, plan  # type: ignore[assignment]
    if out.waypoints and "trajectory" in seen:
        problem = seen["trajectory"][0]
        seen["waypoints"] = (problem, Plan(np.asarray(out.times), np.asarray(out.waypoints)))
    return seen


def _share(request: dict[str, Any], repeat: int, plan_fn: Callable[..., Any]) -> dict[str, float]:
    """CPU of the whole request in process (parse, plan, encode) and of its validation calls,
    with ``simulate_plan = plan_fn``: medians over ``repeat`` runs after two warm-ups."""
    spent = [0.0]
    traj, plan = si.simulate_trajectory, si.simulate_plan
    raw = json.dumps(request)

    def count(fn: Callable[..., Any]) -> Callable[..., Any]:
        def wrapped(*args: Any, **kw: Any) -> Any:
            c0 = time.process_time()
            try:
                return fn(*args, **kw)
            finally:
                spent[0] += time.process_time() - c0

        return wrapped

    si.simulate_trajectory, si.simulate_plan = count(traj), count(plan_fn)  # type: ignore[assignment]
    totals, vals = [], []
    try:
        for r in range(repeat + 2):
            spent[0] = 0.0
            c0 = time.process_time()
            encode(run.plan(TransformRequest.model_validate_json(raw)))
            total = time.process_time() - c0
            if r >= 2:
                totals.append(total)
                vals.append(spent[0])
    finally:
        si.simulate_trajectory, si.simulate_plan = traj, plan  # type: ignore[assignment]
    return {
        "request_cpu_s": statistics.median(totals),
        "validation_cpu_s": statistics.median(vals),
        "share": statistics.median([v / t for v, t in zip(vals, totals, strict=True)]),
    }


def _median_cpu(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    """Median CPU seconds over ``repeat`` runs, and the last result."""
    spent, out = [], None
    for _ in range(repeat):
        c0 = time.process_time()
        out = fn()
        spent.append(time.process_time() - c0)
    return statistics.median(spent), out


def _duration_scaling(problem: Problem, plan: Plan, repeat: int) -> list[dict[str, Any]]:
    """Validation CPU (median) of ``plan`` with its times scaled by 1, 1e2, 1e4."""
    rows = []
    for factor in (1.0, 1e2, 1e4):
        slow = Plan(times=plan.times * factor, positions=plan.positions)
        cpu, report = _median_cpu(partial(si.simulate_plan, problem, slow), repeat)
        rows.append({"factor": factor, "cpu_s": cpu, "ok": bool(report.ok), "steps": report.steps})
    return rows


def _antipodal(n: int) -> tuple[Problem, Plan]:
    ang = 2 * np.pi * np.arange(n) / n
    radius = 2.5 * ROBOT.radius / (2 * np.sin(np.pi / n))
    s = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    problem = Problem.build(s, -s, ROBOT)
    result = plan_trajectory(problem, "auto", PlanOptions(time_limit_s=120.0))
    assert result.plan is not None, result.reason
    return problem, result.plan


def _mobius_1000() -> tuple[Problem, Plan]:
    n = 1000
    start = Formation(n, 2.5 * ROBOT.radius / (2 * np.sin(np.pi / n)))
    req = TransformationRequest(
        start.positions(), MobiusTarget(), ROBOT, start_formation=start, time_limit_s=600.0
    )
    result = plan_transformation(req)
    assert result.result.plan is not None, result.result.reason
    return result.problem, result.result.plan


def _row(case: str, stepping: Callable[[], Any], exact: Callable[[], Any], repeat: int):
    sw, sc, sr = _timed(stepping, repeat)
    ew, ec, er = _timed(exact, repeat)
    return {
        "case": case,
        "stepping_wall_s": sw,
        "stepping_cpu_s": sc,
        "stepping_ok": bool(sr.ok),
        "exact_wall_s": ew,
        "exact_cpu_s": ec,
        "exact_ok": bool(er.ok),
        "exact_min_separation": er.min_separation,
        "exact_tracking_error": er.tracking_error,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--big", action="store_true", help="include the n = 1000 Möbius plan")
    parser.add_argument("--out", help="write the results as JSON here")
    parser.add_argument(
        "--shares-only",
        action="store_true",
        help="only the small request's validation shares and the cost versus duration",
    )
    args = parser.parse_args()
    rows = []
    shares = {
        "smooth": _share(_small("smooth"), args.repeat, si.simulate_plan),
        "linear_exact": _share(_small("linear"), args.repeat, si.simulate_plan_exact),
    }
    lin_problem, linear = _captured(_small("linear"))["plan"]
    scaling = _duration_scaling(lin_problem, linear, args.repeat)
    print(f"{'small request':26} {'request cpu':>12} {'validation':>12} {'share':>7}  (medians)")
    for name, sh in shares.items():
        print(
            f"{name:26} {sh['request_cpu_s'] * 1e3:10.2f}ms {sh['validation_cpu_s'] * 1e3:10.2f}ms "
            f"{100 * sh['share']:6.1f}%"
        )
    print(f"\n{'linear plan, times x':26} {'validation cpu':>14} {'steps':>6}  ok")
    for row in scaling:
        print(f"{row['factor']:<26g} {row['cpu_s'] * 1e3:12.2f}ms {row['steps']:6d}  {row['ok']}")
    big_row: dict[str, Any] | None = None
    if args.big:
        big_problem, big_plan = _mobius_1000()
        cpu, report = _median_cpu(lambda: si.simulate_plan(big_problem, big_plan), 1)
        big_row = {
            "ok": bool(report.ok),
            "cpu_s": cpu,
            "min_separation": report.min_separation,
            "tracking_error": report.tracking_error,
            "steps": report.steps,
        }
        print(f"\nmobius1000 linear: ok={big_row['ok']} cpu={cpu:.2f}s steps={report.steps}")
    if args.shares_only:
        if args.out:
            with open(args.out, "w", encoding="utf-8") as fh:
                json.dump(
                    {"shares": shares, "duration": scaling, "mobius1000": big_row}, fh, indent=2
                )
        return
    smooth = _captured(_small("smooth"))
    problem, trajectory = smooth["trajectory"]
    _, waypoints = smooth["waypoints"]
    rows.append(
        _row(
            "polygon10->line smooth",
            lambda: simulate_stepping(problem, waypoints),
            lambda: si.simulate_trajectory(problem, trajectory),
            args.repeat,
        )
    )
    rows.append(
        _row(
            "polygon10->line linear",
            lambda: simulate_stepping(lin_problem, linear),
            lambda: si.simulate_plan_exact(lin_problem, linear),
            args.repeat,
        )
    )
    problem, swap = _antipodal(50)
    rows.append(
        _row(
            "antipodal50 linear",
            lambda: simulate_stepping(problem, swap),
            lambda: si.simulate_plan_exact(problem, swap),
            max(1, args.repeat // 2),
        )
    )
    if args.big:
        problem, big = big_problem, big_plan
        rows.append(
            _row(
                "mobius1000 linear",
                lambda: simulate_stepping(problem, big),
                lambda: si.simulate_plan_exact(problem, big),
                1,
            )
        )
    shares["linear_stepping"] = _share(_small("linear"), args.repeat, simulate_stepping)
    print(
        f"\n{'case':26} {'step wall':>10} {'step cpu':>10} {'exact wall':>10} {'exact cpu':>10}  ok"
    )
    for r in rows:
        print(
            f"{r['case']:26} {r['stepping_wall_s'] * 1e3:8.1f}ms "
            f"{r['stepping_cpu_s'] * 1e3:8.1f}ms "
            f"{r['exact_wall_s'] * 1e3:8.1f}ms {r['exact_cpu_s'] * 1e3:8.1f}ms  "
            f"{r['stepping_ok']}/{r['exact_ok']}"
        )
    sh = shares["linear_stepping"]
    print(
        f"\nlinear, the old stepping validation: request {sh['request_cpu_s'] * 1e3:.2f}ms, "
        f"validation {sh['validation_cpu_s'] * 1e3:.2f}ms ({100 * sh['share']:.1f}%)"
    )
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(
                {"cases": rows, "shares": shares, "duration": scaling, "mobius1000": big_row},
                fh,
                indent=2,
            )


if __name__ == "__main__":
    main()
