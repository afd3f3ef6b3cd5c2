"""The same exchanges planned in the plane and in space (issue 21, first slice): each case through
the whole request (plan, smooth, certify on the curve, track), with the Crazyflie's ellipsoid in
3D (R = 0.12 m, H = 0.3 m; in 2D discs of R), limits 1 m/s and 2 m/s^2, the default 10 s limit.

    python -m bench.spatial_bench [--cases NAME ...] [--out FILE]

Cases: ``swap2`` (two robots 2 m apart exchange places head on), ``antipodal20`` (20 robots on a
2 m circle to the opposite point), ``columns2x10`` (two queues of 10, 0.5 m apart, crossing at
right angles). 3D starts and goals are the planar ones at z = 1.5 m; nothing bounds z yet (no
workspace), so a 3D plan may use any altitude. Prints, per case and dimension, the status, the
planner, the curve's makespan, the certified smallest separation over 2R (in the ellipsoid
metric in 3D), the z range flown and the wall time; writes JSON with ``--out``. The machine's
load counts: compare runs on the same machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from api.contract.convert import parse_request
from api.pipeline.run import plan
from bench.run import machine

R, H = 0.12, 0.3
ALTITUDE = 1.5


def swap2() -> tuple[np.ndarray, np.ndarray]:
    return np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([[2.0, 0.0], [0.0, 0.0]])


def antipodal20() -> tuple[np.ndarray, np.ndarray]:
    a = 2 * np.pi * np.arange(20) / 20
    p = 2.0 * np.column_stack([np.cos(a), np.sin(a)])
    return p, -p


def columns2x10(k: int = 10, gap: float = 0.5, start: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Column A on y = 0 heading +x, column B on x = 0 heading +y, both through the origin."""
    i = np.arange(k)
    travel = 2 * start + (k - 1) * gap
    a0 = np.column_stack([-start - i * gap, np.zeros(k)])
    b0 = np.column_stack([np.zeros(k), -start - i * gap])
    return np.vstack([a0, b0]), np.vstack([a0 + [travel, 0.0], b0 + [0.0, travel]])


CASES: dict[str, Callable[[], tuple[np.ndarray, np.ndarray]]] = {
    "swap2": swap2,
    "antipodal20": antipodal20,
    "columns2x10": columns2x10,
}


def request(starts: np.ndarray, goals: np.ndarray, spatial: bool) -> dict[str, Any]:
    robot: dict[str, Any] = {"radius": R, "max_speed": 1.0, "max_accel": 2.0}
    if spatial:
        starts = np.column_stack([starts, np.full(len(starts), ALTITUDE)])
        goals = np.column_stack([goals, np.full(len(goals), ALTITUDE)])
        robot["height"] = H
    return {
        "start": {"points": starts.tolist()},
        "target": {"points": goals.tolist()},
        "robot": robot,
        "planner": {"assignment": "keep"},
    }


def run(name: str, spatial: bool) -> dict[str, Any]:
    starts, goals = CASES[name]()
    body = parse_request(request(starts, goals, spatial))
    began = time.monotonic()
    out = plan(body)
    wall = time.monotonic() - began
    z = None
    if spatial and out.waypoints is not None:
        heights = np.asarray(out.waypoints)[..., 2]
        z = [float(heights.min()), float(heights.max())]
    sep = None if out.certificate is None else out.certificate.min_separation
    return {
        "case": name,
        "dim": 3 if spatial else 2,
        "status": str(out.status),
        "method": out.solver.method if out.solver else None,
        "makespan": out.metrics.makespan,
        "makespan_lower_bound": out.metrics.makespan_lower_bound,
        "separation_over_2R": None if sep is None else sep / (2 * R),
        "validated": None if out.validation is None else out.validation.ok,
        "z_range": z,
        "wall_s": wall,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.spatial_bench", description=__doc__)
    parser.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    parser.add_argument("--out", help="write the results as JSON here")
    args = parser.parse_args(argv)
    rows = []
    print(f"{'case':<12} dim {'status':<14} {'method':<8} {'makespan':>9} {'lb':>6} "
          f"{'sep/2R':>7} {'z range':>14} {'wall s':>7}")  # fmt: skip
    for name in args.cases:
        for spatial in (False, True):
            row = run(name, spatial)
            rows.append(row)
            mk = "-" if row["makespan"] is None else f"{row['makespan']:.3f}"
            sep = "-" if row["separation_over_2R"] is None else f"{row['separation_over_2R']:.3f}"
            z = "-" if row["z_range"] is None else "{:.2f}..{:.2f}".format(*row["z_range"])
            print(
                f"{name:<12} {row['dim']}D  {row['status']:<14} {row['method']!s:<8} {mk:>9} "
                f"{row['makespan_lower_bound']:6.2f} {sep:>7} {z:>14} {row['wall_s']:7.2f}",
                flush=True,
            )
    if args.out:
        document = {"machine": machine(), "cases": rows}
        Path(args.out).write_text(json.dumps(document, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
