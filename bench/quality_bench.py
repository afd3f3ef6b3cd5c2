"""The quality of flown plans against bounds and ORCA (issue 18):
``python -m bench.quality_bench [--cases NAME ...] [--sizes N ...] [--out FILE]``.

Per case, the request through the pipeline as every way in runs it (``api.pipeline.run.plan``
on a parsed request, default ``planner.time_limit_s`` 10 s): the smooth plan (the default
``planner.smoothness``), the linear plan and the C2 plan (``"c2"``) of the same request, each
with its status, makespan
over d/v (d the longest straight distance of the assignment used, v = max_speed) and over the
rest-to-rest bound (``planner.bounds.makespan_lower_bound``), the smooth plan's pieces per robot
and degree, and planning wall time (one run each; the machine is shared). ORCA (RVO2 through
``pyrvo``, :func:`bench.orca_bench.run_orca`, no acceleration limit) on the same starts and
goals: makespan and smallest separation over 2R.

Cases: random exchanges (robot i to robot perm[i]'s start, keep; starts at least 0.35 m apart in
a box of half-width max(1.5, sqrt(n) / 2) m; seed = n) at n = 10, 20, 30, 50, 100; two columns of
10 (0.35 m apart, 3 m between the columns) crossing each other; the antipodal swap (a circle, as
:mod:`bench.orca_bench`) at n = 20, 50, 100; a regular 17-gon to the circle-to-line Möbius map.
R = 0.1 m, v = 1 m/s, a = 2 m/s^2. ``--sizes`` keeps only the sized cases of those sizes (and
the unsized ones); ``--cases`` picks cases by name (``exchange``, ``columns``, ``antipodal``,
``mobius``); ``--time-limit`` sets ``planner.time_limit_s``. Prints the table; writes JSON only
with ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict
from typing import Any

import numpy as np

from api.contract.convert import json_safe
from api.contract.schemas import TransformRequest
from api.outfile import write_text
from api.pipeline.run import plan
from bench.orca_bench import OrcaParams, antipodal_radius, polygon_radius, run_orca
from bench.run import machine
from planner.bounds import makespan_lower_bound

ROBOT: dict[str, float] = {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0}
EXCHANGE_SIZES = (10, 20, 30, 50, 100)
ANTIPODAL_SIZES = (20, 50, 100)
#: Starts at least this far apart (m) in the random exchanges.
MIN_GAP = 0.35
TIME_LIMIT_S = 10.0


def exchange(n: int) -> dict[str, Any]:
    """``n`` robots at random (seed n) at least MIN_GAP apart in a box of half-width
    max(1.5, sqrt(n)/2) m; robot i goes to robot perm[i]'s start (keep)."""
    rng = np.random.default_rng(n)
    half = max(1.5, 0.5 * math.sqrt(n))
    points: list[np.ndarray] = []
    while len(points) < n:
        p = rng.uniform(-half, half, 2)
        if all(np.linalg.norm(p - q) >= MIN_GAP for q in points):
            points.append(p)
    starts = np.array(points)
    goals = starts[rng.permutation(n)]
    return _request(starts, goals, keep=True)


def columns(n: int = 10) -> dict[str, Any]:
    """Two columns of ``n`` (0.35 m apart, 3 m between them) crossing to each other's places."""
    y = (np.arange(n) - (n - 1) / 2) * MIN_GAP
    left = np.stack([np.full(n, -1.5), y], axis=1)
    right = np.stack([np.full(n, 1.5), y], axis=1)
    return _request(np.concatenate([left, right]), np.concatenate([right, left]), keep=True)


def antipodal(n: int) -> dict[str, Any]:
    ang = 2 * np.pi * np.arange(n) / n
    pts = antipodal_radius(n, ROBOT["radius"]) * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return _request(pts, -pts, keep=True)


def mobius(n: int = 17) -> dict[str, Any]:
    return {
        "start": {"polygon": {"n": n, "radius": polygon_radius(n, ROBOT["radius"])}},
        "target": {"mobius": {"map": "circle_to_line"}},
        "robot": dict(ROBOT),
        "planner": {"time_limit_s": TIME_LIMIT_S},
    }


def _request(starts: np.ndarray, goals: np.ndarray, keep: bool) -> dict[str, Any]:
    planner: dict[str, Any] = {"time_limit_s": TIME_LIMIT_S}
    if keep:
        planner["assignment"] = "keep"
    return {
        "start": {"points": starts.tolist()},
        "target": {"points": goals.tolist()},
        "robot": dict(ROBOT),
        "planner": planner,
    }


def all_cases(sizes: set[int] | None, names: set[str] | None) -> list[tuple[str, dict[str, Any]]]:
    out: list[tuple[str, dict[str, Any]]] = []

    def want(kind: str, n: int | None = None) -> bool:
        if names is not None and kind not in names:
            return False
        return n is None or sizes is None or n in sizes

    out += [(f"exchange{n}", exchange(n)) for n in EXCHANGE_SIZES if want("exchange", n)]
    if want("columns"):
        out.append(("columns2x10", columns()))
    out += [(f"antipodal{n}", antipodal(n)) for n in ANTIPODAL_SIZES if want("antipodal", n)]
    if want("mobius"):
        out.append(("mobius17", mobius()))
    return out


def s_value(status: Any) -> str:
    """A response status as its JSON string."""
    return str(getattr(status, "value", status))


def run_one(raw: dict[str, Any], smoothness: str) -> tuple[dict[str, Any], Any]:
    body = json.loads(json.dumps(raw))
    body["planner"]["smoothness"] = smoothness
    request = TransformRequest.model_validate(body)
    t0 = time.perf_counter()
    response = plan(request)
    wall = time.perf_counter() - t0
    smoothing = response.details.smoothing
    curve = response.trajectory is not None and smoothing is not None
    row = {
        "status": s_value(response.status),
        "reason": response.reason,
        "method": response.solver.method if response.solver else None,
        "makespan": response.metrics.makespan if s_value(response.status) == "ok" else None,
        "linear_makespan": response.metrics.linear_makespan,
        "pieces": smoothing.pieces if curve and smoothing is not None else None,
        "degree": smoothing.degree if curve and smoothing is not None else None,
        "plan_s": wall,
    }
    return row, response


def measure(name: str, raw: dict[str, Any], orca: OrcaParams) -> dict[str, Any]:
    smooth, response = run_one(raw, "smooth")
    linear, linear_response = run_one(raw, "linear")
    c2, _ = run_one(raw, "c2")
    source = response if response.waypoints else linear_response
    row: dict[str, Any] = {"case": name, "smooth": smooth, "linear": linear, "c2": c2}
    if not source.waypoints:
        return row
    wp = np.asarray(source.waypoints, dtype=float)
    starts = wp[0]
    goals = np.asarray(source.goals, dtype=float) if source.goals is not None else wp[-1]
    v, a = ROBOT["max_speed"], ROBOT["max_accel"]
    d_over_v = float(np.linalg.norm(goals - starts, axis=1).max()) / v
    bound = float(makespan_lower_bound(starts, goals, v, a))
    row.update(n=len(starts), d_over_v=d_over_v, rest_to_rest=bound)
    for key in ("smooth", "linear", "c2"):
        m = row[key]["makespan"]
        row[key]["over_d_v"] = m / d_over_v if m is not None else None
        row[key]["over_bound"] = m / bound if m is not None else None
    o = run_orca(starts, goals, ROBOT, orca)
    row["orca"] = {
        "finished": o["finished"],
        "makespan": o["makespan"],
        "over_d_v": o["makespan"] / d_over_v if o["makespan"] is not None else None,
        "min_dist_over_2R": o["min_dist_over_2R"],
    }
    return row


def _f(value: Any, spec: str, width: int) -> str:
    return f"{'-':>{width}}" if value is None else f"{value:>{width}{spec}}"


HEADER = (
    f"{'case':<13} {'n':>4} {'d/v':>6} {'smooth':>8} {'s/dv':>6} {'s/bnd':>6} {'pcs':>4} "
    f"{'deg':>3} {'s_t':>6} {'linear':>8} {'l/dv':>6} {'l/bnd':>6} {'l_t':>6} "
    f"{'orca':>7} {'o/dv':>6} {'o_sep':>6} {'c2':>8} {'c2/bnd':>6} {'c2pcs':>5} {'c2_t':>5}"
)


def format_row(r: dict[str, Any]) -> str:
    s, lin, o = r["smooth"], r["linear"], r.get("orca") or {}
    c2 = r.get("c2") or {"makespan": None, "status": "-", "pieces": None, "plan_s": None}
    cm = c2["makespan"]
    sm = s["makespan"]
    lm = lin["makespan"]
    return (
        f"{r['case']:<13} {_f(r.get('n'), 'd', 4)} {_f(r.get('d_over_v'), '.2f', 6)} "
        f"{_f(sm, '.3f', 8) if sm is not None else s['status'][:8]:>8} "
        f"{_f(s.get('over_d_v'), '.2f', 6)} {_f(s.get('over_bound'), '.2f', 6)} "
        f"{_f(s['pieces'], 'd', 4)} {_f(s['degree'], 'd', 3)} {_f(s['plan_s'], '.1f', 6)} "
        f"{_f(lm, '.3f', 8) if lm is not None else lin['status'][:8]:>8} "
        f"{_f(lin.get('over_d_v'), '.2f', 6)} {_f(lin.get('over_bound'), '.2f', 6)} "
        f"{_f(lin['plan_s'], '.1f', 6)} {_f(o.get('makespan'), '.2f', 7)} "
        f"{_f(o.get('over_d_v'), '.2f', 6)} {_f(o.get('min_dist_over_2R'), '.3f', 6)} "
        f"{_f(cm, '.3f', 8) if cm is not None else c2['status'][:8]:>8} "
        f"{_f(c2.get('over_bound'), '.2f', 6)} {_f(c2['pieces'], 'd', 5)} "
        f"{_f(c2['plan_s'], '.1f', 5)}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", help="keep only these sizes")
    parser.add_argument(
        "--cases", nargs="+", choices=["exchange", "columns", "antipodal", "mobius"]
    )
    parser.add_argument("--out", help="write the JSON here")
    parser.add_argument(
        "--time-limit", type=float, default=TIME_LIMIT_S, help="planner.time_limit_s (s)"
    )
    args = parser.parse_args(argv)
    try:
        import pyrvo  # noqa: F401
    except ImportError:
        print("bench.quality_bench needs pyrvo: pip install -e '.[bench]'", file=sys.stderr)
        return 2
    orca = OrcaParams()
    rows = []
    print(HEADER, flush=True)
    for name, raw in all_cases(
        set(args.sizes) if args.sizes else None, set(args.cases) if args.cases else None
    ):
        raw["planner"]["time_limit_s"] = args.time_limit
        row = measure(name, raw, orca)
        rows.append(row)
        print(format_row(row), flush=True)
    if args.out:
        out = {
            "machine": machine(),
            "time_limit_s": args.time_limit,
            "orca": asdict(orca),
            "rows": rows,
        }
        write_text(args.out, json.dumps(json_safe(out), indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
