"""Our whole request side by side with ORCA (RVO2 through ``pyrvo``) on the same starts, goals
and assignment (issue 13 item 6). Needs the optional bench extra (``pip install -e '.[bench]'``);
the product never imports ``pyrvo``.

    python -m bench.orca_bench [--scenario polygon_to_line antipodal] [--sizes 10 20] [--out FILE]

Ours: the request as the CLI and the service run it (``TransformRequest.model_validate_json``,
``api.pipeline.run.plan``, ``encode``), its status, makespan (``metrics``), certified minimum
separation (``certificate``) and process CPU seconds. ORCA: a simulator with the same radius
and top speed; every step each disc prefers the velocity toward its goal (clipped to the top
speed and so as not to overshoot); the run stops when every disc is within ``--tol`` of its goal
(``done``, the time is ORCA's makespan) or at the cap (``deadlock``: not all arrived). ORCA's
minimum distance is exact over its motion (discs move linearly within a step), its speed and
acceleration are finite differences of the steps: ORCA has no acceleration limit (ours is
a_max = 2 m/s^2, certified). CPU is process time (this machine is shared: wall time is noisy);
ORCA's is the simulation loop only, not the analysis of its trajectory.

Scenarios: ``polygon_to_line`` (a regular polygon, neighbours 2.5R apart and radius >= 1 m, to
the circle-to-line Möbius map, keep) at n = 10, 15, 20, 25 and ``antipodal`` (a circle of radius
max(1, 1.3 * 2R / (2 sin(pi/n))) to the antipodes, explicit points, keep) at n = 10, 20, 50,
100; ``--sizes`` replaces the sizes of every chosen scenario. R = 0.1 m, v_max = 1 m/s.
Prints a table; writes JSON only with ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from api.contract.encode import encode
from api.contract.schemas import TransformRequest
from api.pipeline.run import plan

FloatArray = NDArray[np.float64]

EXTRA_MESSAGE = (
    "bench.orca_bench needs pyrvo (ORCA), the optional bench extra: pip install -e '.[bench]'"
)
ROBOT: dict[str, float] = {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0}
SIZES: dict[str, tuple[int, ...]] = {
    "polygon_to_line": (10, 15, 20, 25),
    "antipodal": (10, 20, 50, 100),
}
TIME_LIMIT_S = 60.0
#: RVO2 computes in float32: a distance within this fraction below 2R is rounding, not overlap.
OVERLAP_TOL = 1e-4


@dataclass(frozen=True)
class OrcaParams:
    """RVO2 2.0 settings (same radius and top speed as our robots) and the run's stop rule."""

    dt: float = 0.05  # s, the simulator's time step
    neighbor_dist: float = 2.0  # m
    max_neighbors: int = 10
    time_horizon: float = 1.0  # s (the obstacle horizon too: there are no obstacles)
    tol: float = 0.01  # m: arrived when within this of the goal
    cap_factor: float = 5.0  # the cap is cap_factor x max straight distance / v_max ...
    min_cap_s: float = 20.0  # ... and at least this


def polygon_radius(n: int, radius: float) -> float:
    """Neighbours 2.5R apart, at least 1 m (as ``bench.cases.polygon_radius``)."""
    return max(1.0, 2.5 * radius / (2 * math.sin(math.pi / n)))


def antipodal_radius(n: int, radius: float) -> float:
    return max(1.0, 1.3 * 2 * radius / (2 * math.sin(math.pi / n)))


def request_for(scenario: str, n: int, time_limit_s: float = TIME_LIMIT_S) -> dict[str, Any]:
    """The JSON request of ``scenario`` with ``n`` robots (docs/contract.md)."""
    radius = ROBOT["radius"]
    planner: dict[str, Any] = {"time_limit_s": time_limit_s}
    if scenario == "polygon_to_line":
        start: dict[str, Any] = {"polygon": {"n": n, "radius": polygon_radius(n, radius)}}
        target: dict[str, Any] = {"mobius": {"map": "circle_to_line"}}
    elif scenario == "antipodal":
        ang = 2 * np.pi * np.arange(n) / n
        pts = antipodal_radius(n, radius) * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        start, target = {"points": pts.tolist()}, {"points": (-pts).tolist()}
        planner["assignment"] = "keep"
    else:
        raise ValueError(f"unknown scenario {scenario!r}")
    return {"start": start, "target": target, "robot": dict(ROBOT), "planner": planner}


def run_ours(raw: str) -> tuple[dict[str, Any], FloatArray | None, FloatArray | None]:
    """The request ``raw`` (JSON text) through the product in process; the row, and the starts
    and goals it solved (first and last waypoint rows: the assignment it chose)."""
    c0 = time.process_time()
    request = TransformRequest.model_validate_json(raw)
    response = plan(request)
    body = encode(response)
    cpu = time.process_time() - c0
    cert = response.certificate
    radius = request.robot.radius
    sep = cert.min_separation if cert else None
    row: dict[str, Any] = {
        "status": response.status,
        "reason": response.reason,
        "method": response.solver.method if response.solver else None,
        "makespan": response.metrics.makespan,
        "certified": bool(cert and cert.ok),
        "min_sep_over_2R": sep / (2 * radius) if sep is not None else None,
        "max_speed": cert.max_speed if cert else None,
        "max_accel": cert.max_accel if cert else None,
        "cpu_s": cpu,
        "body_bytes": len(body),
    }
    if not response.waypoints:
        return row, None, None
    waypoints = np.asarray(response.waypoints, dtype=float)
    starts, goals = waypoints[0], waypoints[-1]
    if response.goals is not None:
        goals = np.asarray(response.goals, dtype=float)
    return row, starts, goals


def min_distance(path: FloatArray) -> float:
    """Smallest distance between two discs over ``path`` (K+1, N, 2), each moving linearly
    between steps: closed-form closest approach of every pair that can come closer than the
    closest sampled pair during the step (relative motion is at most twice the largest step)."""
    best = math.inf
    for k in range(len(path) - 1):
        p0, p1 = path[k], path[k + 1]
        tree = cKDTree(p0)
        near, _ = tree.query(p0, k=2)
        step = float(np.linalg.norm(p1 - p0, axis=1).max())
        reach = min(best, float(near[:, 1].min())) + 2 * step + 1e-12
        pairs = tree.query_pairs(reach, output_type="ndarray")
        if len(pairs) == 0:
            continue
        i, j = pairs[:, 0], pairs[:, 1]
        d0 = p0[i] - p0[j]
        dd = (p1[i] - p1[j]) - d0
        den = (dd * dd).sum(axis=1)
        t = np.clip(-(d0 * dd).sum(axis=1) / np.where(den > 0, den, 1.0), 0.0, 1.0)
        closest = np.linalg.norm(d0 + t[:, None] * dd, axis=1)
        best = min(best, float(closest.min()))
    if math.isinf(best):  # one step or none: the sampled minimum
        diff = path[-1][:, None, :] - path[-1][None, :, :]
        dist = np.linalg.norm(diff, axis=2) + np.diag(np.full(path.shape[1], np.inf))
        best = float(dist.min())
    return best


def run_orca(
    starts: FloatArray, goals: FloatArray, robot: dict[str, float], params: OrcaParams
) -> dict[str, Any]:
    """ORCA from ``starts`` to ``goals`` (robot i to goal i) until all arrive or the cap."""
    import pyrvo

    n = len(starts)
    radius, vmax = robot["radius"], robot["max_speed"]
    dt = params.dt
    straight = float(np.linalg.norm(goals - starts, axis=1).max()) / vmax
    cap_s = max(params.min_cap_s, params.cap_factor * straight)
    c0 = time.process_time()
    sim = pyrvo.RVOSimulator(
        dt, params.neighbor_dist, params.max_neighbors, params.time_horizon,
        params.time_horizon, radius, vmax,
    )  # fmt: skip
    for p in starts:
        sim.add_agent((float(p[0]), float(p[1])))
    pos = np.array([sim.get_agent_position(i).to_tuple() for i in range(n)], dtype=float)
    path = [pos]
    arrived_at: float | None = None
    step_cpu = 0.0
    for k in range(math.ceil(cap_s / dt) + 1):
        delta = goals - pos
        dist = np.linalg.norm(delta, axis=1)
        if bool((dist <= params.tol).all()):
            arrived_at = k * dt
            break
        if k * dt >= cap_s:
            break
        speed = np.minimum(vmax, dist / dt)
        pref = delta * (speed / np.maximum(dist, 1e-12))[:, None]
        for i in range(n):
            sim.set_agent_pref_velocity(i, (float(pref[i, 0]), float(pref[i, 1])))
        s0 = time.process_time()
        sim.do_step()
        step_cpu += time.process_time() - s0
        pos = np.array([sim.get_agent_position(i).to_tuple() for i in range(n)], dtype=float)
        path.append(pos)
    cpu = time.process_time() - c0
    traj = np.asarray(path)
    vel = np.diff(traj, axis=0) / dt
    acc = np.diff(vel, axis=0) / dt
    sep = min_distance(traj)
    final = np.linalg.norm(goals - traj[-1], axis=1)
    return {
        "finished": arrived_at is not None,
        "arrived": int((final <= params.tol).sum()),
        "makespan": arrived_at,
        "min_dist_over_2R": sep / (2 * radius),
        "overlap": sep < 2 * radius * (1 - OVERLAP_TOL),
        "max_speed": float(np.linalg.norm(vel, axis=2).max()) if len(vel) else 0.0,
        "max_accel": float(np.linalg.norm(acc, axis=2).max()) if len(acc) else 0.0,
        "steps": len(traj) - 1,
        "cap_s": cap_s,
        "cpu_s": cpu,
        "step_cpu_s": step_cpu,
    }


def measure(
    scenario: str,
    n: int,
    params: OrcaParams,
    time_limit_s: float = TIME_LIMIT_S,
    repeat: int = 1,
) -> dict[str, Any]:
    """One row: our request and ORCA on the starts and goals our response solved; each run
    ``repeat`` times, the least CPU kept (the rest of a row is the same every run)."""
    raw = json.dumps(request_for(scenario, n, time_limit_s))
    ours, starts, goals = run_ours(raw)
    for _ in range(repeat - 1):
        ours["cpu_s"] = min(ours["cpu_s"], run_ours(raw)[0]["cpu_s"])
    orca = None
    if starts is not None and goals is not None:
        orca = run_orca(starts, goals, ROBOT, params)
        for _ in range(repeat - 1):
            again = run_orca(starts, goals, ROBOT, params)
            orca["cpu_s"] = min(orca["cpu_s"], again["cpu_s"])
            orca["step_cpu_s"] = min(orca["step_cpu_s"], again["step_cpu_s"])
    return {"scenario": scenario, "n": n, "repeat": repeat, "ours": ours, "orca": orca}


def _f(value: float | None, spec: str, width: int) -> str:
    return f"{'-':>{width}}" if value is None else f"{value:>{width}{spec}}"


def header() -> str:
    return (
        f"{'scenario':<16} {'n':>4} | {'ours':<13} {'method':<8} {'T s':>7} {'sep/2R':>6} "
        f"{'cpu s':>6} | {'orca':<8} {'arr':>4} {'T s':>7} {'sep/2R':>6} {'vmax':>5} "
        f"{'amax':>6} {'cpu s':>6} {'step s':>6} | {'cpu x':>6}"
    )


def format_row(r: dict[str, Any]) -> str:
    o, c = r["ours"], r["orca"]
    left = (
        f"{r['scenario']:<16} {r['n']:>4} | {o['status']:<13} {o['method'] or '-':<8} "
        f"{_f(o['makespan'], '.2f', 7)} {_f(o['min_sep_over_2R'], '.3f', 6)} "
        f"{o['cpu_s']:>6.3f} | "
    )
    if c is None:
        return left + "no plan: ORCA not run"
    verdict = "done" if c["finished"] else "deadlock"
    ratio = o["cpu_s"] / c["cpu_s"] if c["cpu_s"] > 0 else None
    return (
        left + f"{verdict:<8} {c['arrived']:>4} {_f(c['makespan'], '.2f', 7)} "
        f"{c['min_dist_over_2R']:>6.3f} {c['max_speed']:>5.2f} {c['max_accel']:>6.1f} "
        f"{c['cpu_s']:>6.3f} {c['step_cpu_s']:>6.3f} | {_f(ratio, '.1f', 6)}"
    )


LEGEND = (
    "T: makespan (ORCA: first time all are within tol of their goals); sep/2R: smallest "
    "distance over 2R (ours certified; ORCA's below 1 - 1e-4 is overlap, it computes in "
    "float32); arr: discs at their goals at the end; vmax, amax: ORCA's largest speed (m/s) "
    "and acceleration (m/s^2, finite differences; ORCA has no acceleration limit, ours is "
    "certified <= 2); cpu: process seconds, least of --repeat runs (ours the whole request; "
    "ORCA its loop, step s the C++ do_step calls alone, the rest is Python setting and "
    "reading each disc); cpu x = ours / ORCA's loop."
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.orca_bench", description=__doc__)
    parser.add_argument("--scenario", nargs="+", choices=tuple(SIZES), default=list(SIZES))
    parser.add_argument("--sizes", type=int, nargs="+", help="replace every scenario's sizes")
    parser.add_argument("--time-limit", type=float, default=TIME_LIMIT_S, help="ours, s")
    defaults = OrcaParams()
    parser.add_argument("--dt", type=float, default=defaults.dt, help="ORCA's time step, s")
    parser.add_argument("--neighbor-dist", type=float, default=defaults.neighbor_dist)
    parser.add_argument("--max-neighbors", type=int, default=defaults.max_neighbors)
    parser.add_argument("--time-horizon", type=float, default=defaults.time_horizon)
    parser.add_argument("--tol", type=float, default=defaults.tol, help="ORCA's arrival, m")
    parser.add_argument(
        "--repeat", type=int, default=3, help="runs of each side, the least CPU kept"
    )
    parser.add_argument("--out", help="write the JSON here (nothing is written without it)")
    args = parser.parse_args(argv)
    try:
        import pyrvo  # noqa: F401
    except ImportError:
        print(EXTRA_MESSAGE, file=sys.stderr)
        return 2
    params = OrcaParams(
        dt=args.dt, neighbor_dist=args.neighbor_dist, max_neighbors=args.max_neighbors,
        time_horizon=args.time_horizon, tol=args.tol,
    )  # fmt: skip
    warnings.filterwarnings("ignore", module=r"(qpsolvers|osqp)(\.|$)")  # as the CLI does
    # One small request first, untimed: the planners are imported on first use.
    plan(TransformRequest.model_validate_json(json.dumps(request_for("polygon_to_line", 6))))
    line = header()
    print(line)
    print("-" * len(line))
    rows = []
    for scenario in args.scenario:
        for n in args.sizes or SIZES[scenario]:
            rows.append(measure(scenario, n, params, args.time_limit, max(1, args.repeat)))
            print(format_row(rows[-1]), flush=True)
    print(LEGEND)
    if args.out:
        from importlib.metadata import version

        result = {
            "orca": {**asdict(params), "pyrvo": version("pyrvo")},
            "robot": ROBOT,
            "time_limit_s": args.time_limit,
            "machine": f"{platform.system()} {platform.machine()}, "
            f"Python {platform.python_version()}",
            "rows": rows,
        }
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
