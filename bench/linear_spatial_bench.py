"""Linear plans in 3D (issue 21): each case planned through the whole request with
``"smoothness": "linear"`` (plan, certify the waypoints, validate them with the waypoint
integrator), then the integrator alone timed on the answered plan, in 3D and, for a plan that
stays at one height, on the same plan in the plane. Crazyflie ellipsoids (R = 0.12 m,
H = 0.3 m), limits 1 m/s and 2 m/s^2, a 60 s limit.

    python -m bench.linear_spatial_bench [--cases NAME ...] [--repeat K]

Cases, all at z = 1.5 m:
- ``columns2x10``: two queues of 10, 0.33 m apart, crossing at right angles;
- ``antipodal20``: 20 robots on a 2 m circle to the opposite point;
- ``pillar20``: a line of 20 robots 0.4 m apart, 6 m past a 0.6 m square pillar (no top);
- ``grid100``: a 10 x 10 grid (0.5 m) translating 3 m along x, a trapezoid in 21 waypoints (the
  integrator only: no request).
Prints per case the planner, the certified smallest separation, the integrator's verdict, its
tracked separation bound and tracking error, and the median and smallest of ``--repeat`` runs of
``simulate_plan`` (3D, and planar where the plan keeps one height). The machine's load counts:
compare runs on the same machine.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from api.contract.convert import parse_request
from api.pipeline.run import plan
from planner.problem import Obstacle, Plan, Problem, RobotLimits
from planner.trajectory.profile import trapezoid_samples
from sim.integrator import simulate_plan

R, H, Z = 0.12, 0.3, 1.5
CRAZYFLIE = RobotLimits(R, 1.0, 2.0, height=H)
DISC = RobotLimits(R, 1.0, 2.0)
PILLAR = [[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]]


def _body(starts: np.ndarray, goals: np.ndarray, obstacles: list[Any]) -> dict[str, Any]:
    body: dict[str, Any] = {
        "start": {"points": starts.tolist()},
        "target": {"points": goals.tolist()},
        "robot": {"radius": R, "height": H, "max_speed": 1.0, "max_accel": 2.0},
        "planner": {"assignment": "keep", "smoothness": "linear", "time_limit_s": 60.0},
    }
    if obstacles:
        body["obstacles"] = [{"polygon": o} for o in obstacles]
    return body


def _at(xy: np.ndarray) -> np.ndarray:
    return np.column_stack([xy, np.full(len(xy), Z)])


def columns() -> tuple[np.ndarray, np.ndarray, list[Any]]:
    ys = np.linspace(-1.5, 1.5, 10)
    starts = np.concatenate(
        [np.column_stack([np.full(10, -3.0), ys]), np.column_stack([ys, -3 + 0 * ys])]
    )
    goals = np.concatenate(
        [np.column_stack([np.full(10, 3.0), ys]), np.column_stack([ys, 3 + 0 * ys])]
    )
    return _at(starts), _at(goals), []


def antipodal() -> tuple[np.ndarray, np.ndarray, list[Any]]:
    a = 2 * np.pi * np.arange(20) / 20
    ring = 2.0 * np.column_stack([np.cos(a), np.sin(a)])
    return _at(ring), _at(-ring), []


def pillar() -> tuple[np.ndarray, np.ndarray, list[Any]]:
    ys = np.linspace(-3.8, 3.8, 20)
    return _at(np.column_stack([-3 + 0 * ys, ys])), _at(np.column_stack([3 + 0 * ys, ys])), [PILLAR]


REQUESTS: dict[str, Callable[[], tuple[np.ndarray, np.ndarray, list[Any]]]] = {
    "columns2x10": columns,
    "antipodal20": antipodal,
    "pillar20": pillar,
}


def grid() -> tuple[Problem, Plan]:
    g = np.arange(10) * 0.5
    starts = _at(np.array([[x, y] for x in g for y in g]))
    goals = starts + [3.0, 0.0, 0.0]
    t, s = trapezoid_samples(3.0, 1.0, 2.0, 21)
    frac = np.clip(s / 3.0, 0.0, 1.0)
    return Problem.build(starts, goals, CRAZYFLIE), Plan(
        t, starts + frac[:, None, None] * (goals - starts)
    )


def _timed(problem: Problem, plan_: Plan, repeat: int) -> tuple[list[float], Any]:
    times, report = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        report = simulate_plan(problem, plan_)
        times.append(time.perf_counter() - t0)
    return times, report


def run(name: str, repeat: int) -> str:
    if name == "grid100":
        problem, plan_ = grid()
        head = f"{name}: trapezoid, K={plan_.times.size - 1}, N={problem.n}"
    else:
        starts, goals, obstacles = REQUESTS[name]()
        t0 = time.perf_counter()
        out = plan(parse_request(_body(starts, goals, obstacles)))
        wall = time.perf_counter() - t0
        if out.status != "ok" or out.times is None or out.waypoints is None:
            return f"{name}: {out.status} ({out.reason})"
        polygons = tuple(Obstacle.from_points(o, "o") for o in obstacles)
        problem = Problem.build(starts, goals, CRAZYFLIE, polygons)
        plan_ = Plan(np.asarray(out.times), np.asarray(out.waypoints))
        method = out.solver.method if out.solver else "?"
        cert = out.certificate.min_separation if out.certificate else float("nan")
        head = (
            f"{name}: {method}, K={plan_.times.size - 1}, N={problem.n}, request {wall:.2f} s, "
            f"certified separation {cert:.5f}"
        )
    spatial, report = _timed(problem, plan_, repeat)
    line = (
        f"{head}; validation ok={report.ok}, tracked separation {report.min_separation:.5f}, "
        f"tracking error {1e3 * report.tracking_error:.2f} mm; simulate_plan 3D median "
        f"{1e3 * statistics.median(spatial):.1f} ms (min {1e3 * min(spatial):.1f})"
    )
    if np.allclose(plan_.positions[..., 2], Z):
        flat = Problem.build(problem.starts[:, :2], problem.goals[:, :2], DISC, problem.obstacles)
        planar, _ = _timed(flat, Plan(plan_.times, plan_.positions[..., :2]), repeat)
        line += f", the same plan planar {1e3 * statistics.median(planar):.1f} ms"
    else:
        line += f", z in [{plan_.positions[..., 2].min():.3f}, {plan_.positions[..., 2].max():.3f}]"
    return line


def main() -> None:
    names = [*REQUESTS, "grid100"]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="*", default=names, choices=names)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    for name in args.cases:
        print(run(name, args.repeat), flush=True)


if __name__ == "__main__":
    main()
