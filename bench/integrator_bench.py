"""Integrator benchmark (issue 13 item 1): the stepping reference against the exact per-interval
integrator (``simulate_plan``, the validation of every linear plan), and validation's share of
the small request's CPU (smooth, linear with the exact integrator, linear as it was with the
stepping one).

Cases: the polygon of 10 to the Möbius line (smooth: ``simulate_trajectory`` on the curve,
stepping on the waypoints sampled from it; linear: both on the waypoint plan), the antipodal swap
of 50, and with ``--big`` the n = 1000 Möbius plan (209 waypoints, 1.76e5 s). Prints a table;
writes JSON only with ``--out``.

    .venv/bin/python -m bench.integrator_bench [--big] [--repeat 5] [--out results.json]
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import sim.integrator as si
from api.contract.convert import parse_request
from api.pipeline import run
from planner.formation import Formation
from planner.problem import Plan, Problem, RobotLimits
from planner.trajectory import PlanOptions, plan_trajectory
from planner.transformation import MobiusTarget, TransformationRequest, plan_transformation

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
    """CPU of the whole request and of its validation calls, with ``simulate_plan = plan_fn``."""
    spent = [0.0]
    traj, plan = si.simulate_trajectory, si.simulate_plan

    def count(fn: Callable[..., Any]) -> Callable[..., Any]:
        def wrapped(*args: Any, **kw: Any) -> Any:
            c0 = time.process_time()
            try:
                return fn(*args, **kw)
            finally:
                spent[0] += time.process_time() - c0

        return wrapped

    si.simulate_trajectory, si.simulate_plan = count(traj), count(plan_fn)  # type: ignore[assignment]
    try:
        best_total = best_val = float("inf")
        for _ in range(repeat):
            spent[0] = 0.0
            c0 = time.process_time()
            run.plan(parse_request(request))
            total = time.process_time() - c0
            if total < best_total:
                best_total, best_val = total, spent[0]
    finally:
        si.simulate_trajectory, si.simulate_plan = traj, plan  # type: ignore[assignment]
    return {
        "request_cpu_s": best_total,
        "validation_cpu_s": best_val,
        "share": best_val / best_total,
    }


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
    args = parser.parse_args()
    rows = []
    smooth = _captured(_small("smooth"))
    problem, trajectory = smooth["trajectory"]
    _, waypoints = smooth["waypoints"]
    rows.append(
        _row(
            "polygon10->line smooth",
            lambda: si._simulate_stepping(problem, waypoints),
            lambda: si.simulate_trajectory(problem, trajectory),
            args.repeat,
        )
    )
    problem, linear = _captured(_small("linear"))["plan"]
    rows.append(
        _row(
            "polygon10->line linear",
            lambda: si._simulate_stepping(problem, linear),
            lambda: si.simulate_plan_exact(problem, linear),
            args.repeat,
        )
    )
    problem, swap = _antipodal(50)
    rows.append(
        _row(
            "antipodal50 linear",
            lambda: si._simulate_stepping(problem, swap),
            lambda: si.simulate_plan_exact(problem, swap),
            max(1, args.repeat // 2),
        )
    )
    if args.big:
        problem, big = _mobius_1000()
        rows.append(
            _row(
                "mobius1000 linear",
                lambda: si._simulate_stepping(problem, big),
                lambda: si.simulate_plan_exact(problem, big),
                1,
            )
        )
    shares = {
        "smooth": _share(_small("smooth"), args.repeat, si.simulate_plan),
        "linear_stepping": _share(_small("linear"), args.repeat, si._simulate_stepping),
        "linear_exact": _share(_small("linear"), args.repeat, si.simulate_plan_exact),
    }
    print(
        f"{'case':26} {'step wall':>10} {'step cpu':>10} {'exact wall':>10} {'exact cpu':>10}  ok"
    )
    for r in rows:
        print(
            f"{r['case']:26} {r['stepping_wall_s'] * 1e3:8.1f}ms "
            f"{r['stepping_cpu_s'] * 1e3:8.1f}ms "
            f"{r['exact_wall_s'] * 1e3:8.1f}ms {r['exact_cpu_s'] * 1e3:8.1f}ms  "
            f"{r['stepping_ok']}/{r['exact_ok']}"
        )
    print(f"\n{'small request':26} {'request cpu':>12} {'validation':>12} {'share':>7}")
    for name, s in shares.items():
        print(
            f"{name:26} {s['request_cpu_s'] * 1e3:10.1f}ms {s['validation_cpu_s'] * 1e3:10.1f}ms "
            f"{100 * s['share']:6.1f}%"
        )
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump({"cases": rows, "shares": shares}, fh, indent=2)


if __name__ == "__main__":
    main()
