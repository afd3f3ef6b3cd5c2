"""The same exchanges planned in the plane and in space, and the spatial cases of issue 21: each
case through the whole request (plan, smooth, certify on the curve, track), with the Crazyflie's
ellipsoid in 3D (R = 0.12 m, H = 0.3 m; in 2D discs of R), limits 1 m/s and 2 m/s^2, the default
10 s limit.

    python -m bench.spatial_bench [--cases NAME ...] [--method NAME] [--smoothness c2]
        [--dims 2 3] [--out FILE]

Planned in 2D and in 3D (3D: the planar points at z = 1.5 m with a 1 m vertical band, a workspace
whose box of centres is z in [1.0, 2.0]):
- ``swap2``: two robots 2 m apart exchange places head on;
- ``antipodal20``, ``antipodal50``: 20 robots on a 2 m circle, 50 on a 4 m one, to the opposite
  point;
- ``columns2x10``: two queues of 10, 0.5 m apart, crossing at right angles;
- ``pillar10``: a line of 10 robots, 0.4 m apart, 6 m past a 1 m square pillar in their way (in 3D
  1.6 m tall: the band lets them fly over it, at least H above its top).
Only in 3D (a room of 6 x 6 x 4 m, floor at z = 0):
- ``takeoff16``: a 4 x 4 ground grid (0.5 m, centres at z = H) to a vertical ring of 16 (radius
  1.6 m, centre 2 m up, facing x);
- ``box30``: a random exchange of 30 in a 4 x 4 x 2 m box (the box's own room; starts and goals
  at least 0.35 m apart in the ellipsoid metric, seed 30).
``--method`` names the planner (``planner.method``, default ``auto``), ``--smoothness`` the
smoothness (``planner.smoothness``, default the request's, "smooth"), ``--dims`` the dimensions
run. Prints, per case and
dimension, the status, the planner, the curve's makespan and the rest-to-rest bound, the certified
smallest separation over 2R (in the ellipsoid metric in 3D), the z range flown, the flown curve's
pieces per robot (a Crazyflie holds 31) and the wall time;
writes JSON with ``--out``. The machine's load counts: compare runs on the same
machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from api.contract.convert import parse_request, trajectory_from_schema
from api.pipeline.run import plan
from bench.run import machine

R, H = 0.12, 0.3
ALTITUDE = 1.5
#: Half the vertical band of the lifted planar cases (centres within ALTITUDE +- BAND).
BAND = 0.5
FAR = 50.0  # the band's horizontal extent: no wall


@dataclass(frozen=True)
class Case:
    """Starts and goals (N, 2) lifted to ALTITUDE in 3D, or (N, 3) for a case only in 3D."""

    starts: np.ndarray
    goals: np.ndarray
    obstacles: list[dict[str, Any]] = field(default_factory=list)
    workspace: dict[str, list[float]] | None = None  # 3D only; None: the band

    @property
    def planar(self) -> bool:
        return self.starts.shape[1] == 2


def swap2() -> Case:
    return Case(np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([[2.0, 0.0], [0.0, 0.0]]))


def antipodal(n: int, radius: float) -> Case:
    a = 2 * np.pi * np.arange(n) / n
    p = radius * np.column_stack([np.cos(a), np.sin(a)])
    return Case(p, -p)


def columns2x10(k: int = 10, gap: float = 0.5, start: float = 2.0) -> Case:
    """Column A on y = 0 heading +x, column B on x = 0 heading +y, both through the origin."""
    i = np.arange(k)
    travel = 2 * start + (k - 1) * gap
    a0 = np.column_stack([-start - i * gap, np.zeros(k)])
    b0 = np.column_stack([np.zeros(k), -start - i * gap])
    return Case(np.vstack([a0, b0]), np.vstack([a0 + [travel, 0.0], b0 + [0.0, travel]]))


def pillar10() -> Case:
    y = 0.4 * (np.arange(10) - 4.5)
    starts = np.column_stack([np.full(10, -3.0), y])
    square = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]
    return Case(starts, starts + [6.0, 0.0], [{"polygon": square, "z_max": 1.6}])


ROOM = {"min": [-3.0, -3.0, 0.0], "max": [3.0, 3.0, 4.0]}


def takeoff16() -> Case:
    g = 0.5 * (np.arange(4) - 1.5)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    starts = np.column_stack([gx.ravel(), gy.ravel(), np.full(16, H)])
    a = 2 * np.pi * np.arange(16) / 16
    ring = np.column_stack([np.zeros(16), 1.6 * np.cos(a), 2.0 + 1.6 * np.sin(a)])
    return Case(starts, ring, workspace=ROOM)


def box30(n: int = 30, seed: int = 30, gap: float = 0.35) -> Case:
    rng = np.random.default_rng(seed)
    lo = np.array([-2.0 + R, -2.0 + R, H])
    hi = np.array([2.0 - R, 2.0 - R, 2.0 - H])
    scale = np.array([1.0, 1.0, R / H])

    def spread() -> np.ndarray:
        points: list[np.ndarray] = []
        while len(points) < n:
            p = rng.uniform(lo, hi)
            if all(np.linalg.norm((p - q) * scale) >= gap for q in points):
                points.append(p)
        return np.array(points)

    return Case(spread(), spread(), workspace={"min": [-2.0, -2.0, 0.0], "max": [2.0, 2.0, 2.0]})


CASES: dict[str, Callable[[], Case]] = {
    "swap2": swap2,
    "antipodal20": lambda: antipodal(20, 2.0),
    "antipodal50": lambda: antipodal(50, 4.0),
    "columns2x10": columns2x10,
    "pillar10": pillar10,
    "takeoff16": takeoff16,
    "box30": box30,
}


def request(
    case: Case, spatial: bool, method: str = "auto", smoothness: str | None = None
) -> dict[str, Any]:
    """The request of ``case``, planar (discs of R) or in space (the Crazyflie's ellipsoid),
    with ``planner.smoothness`` if given."""
    robot: dict[str, Any] = {"radius": R, "max_speed": 1.0, "max_accel": 2.0}
    starts, goals = case.starts, case.goals
    body: dict[str, Any] = {"planner": {"assignment": "keep", "method": method}}
    if smoothness is not None:
        body["planner"]["smoothness"] = smoothness
    obstacles = case.obstacles
    if spatial:
        robot["height"] = H
        if case.planar:
            starts = np.column_stack([starts, np.full(len(starts), ALTITUDE)])
            goals = np.column_stack([goals, np.full(len(goals), ALTITUDE)])
        low, high = ALTITUDE - BAND - H, ALTITUDE + BAND + H
        body["workspace"] = case.workspace or {"min": [-FAR, -FAR, low], "max": [FAR, FAR, high]}
    else:
        obstacles = [{"polygon": o["polygon"]} for o in obstacles]  # a wall, however tall
    if obstacles:
        body["obstacles"] = obstacles
    body.update(start={"points": starts.tolist()}, target={"points": goals.tolist()}, robot=robot)
    return body


def run(
    name: str, spatial: bool, method: str = "auto", smoothness: str | None = None
) -> dict[str, Any]:
    body = parse_request(request(CASES[name](), spatial, method, smoothness))
    began = time.monotonic()
    out = plan(body)
    wall = time.monotonic() - began
    z = None
    if spatial and out.waypoints is not None:
        heights = np.asarray(out.waypoints)[..., 2]
        z = [float(heights.min()), float(heights.max())]
    sep = None if out.certificate is None else out.certificate.min_separation
    pieces = None if out.trajectory is None else trajectory_from_schema(out.trajectory).pieces
    return {
        "case": name,
        "dim": 3 if spatial else 2,
        "smoothness": smoothness or "smooth",
        "status": str(out.status),
        "method": out.solver.method if out.solver else None,
        "attempts": [list(a) for a in out.solver.attempts] if out.solver else [],
        "makespan": out.metrics.makespan,
        "linear_makespan": out.metrics.linear_makespan,
        "makespan_lower_bound": out.metrics.makespan_lower_bound,
        "separation_over_2R": None if sep is None else sep / (2 * R),
        "validated": None if out.validation is None else out.validation.ok,
        "z_range": z,
        "pieces": pieces,
        "wall_s": wall,
        "reason": out.reason,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.spatial_bench", description=__doc__)
    parser.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    parser.add_argument("--method", default="auto", help="the planner (planner.method)")
    parser.add_argument("--smoothness", choices=("smooth", "c2"), default=None)
    parser.add_argument("--dims", nargs="+", type=int, choices=(2, 3), default=[2, 3])
    parser.add_argument("--out", help="write the results as JSON here")
    args = parser.parse_args(argv)
    rows = []
    print(f"{'case':<12} dim {'status':<14} {'method':<8} {'makespan':>9} {'lb':>6} "
          f"{'sep/2R':>7} {'z range':>14} {'pieces':>6} {'wall s':>7}")  # fmt: skip
    for name in args.cases:
        dims = sorted(args.dims) if CASES[name]().planar else [3]
        for spatial in [dim == 3 for dim in dims]:
            row = run(name, spatial, args.method, args.smoothness)
            rows.append(row)
            mk = "-" if row["makespan"] is None else f"{row['makespan']:.3f}"
            sep = "-" if row["separation_over_2R"] is None else f"{row['separation_over_2R']:.3f}"
            z = "-" if row["z_range"] is None else "{:.2f}..{:.2f}".format(*row["z_range"])
            pieces = "-" if row["pieces"] is None else str(row["pieces"])
            print(
                f"{name:<12} {row['dim']}D  {row['status']:<14} {row['method']!s:<8} {mk:>9} "
                f"{row['makespan_lower_bound']:6.2f} {sep:>7} {z:>14} {pieces:>6} "
                f"{row['wall_s']:7.2f}",
                flush=True,
            )
    if args.out:
        document = {"machine": machine(), "cases": rows}
        Path(args.out).write_text(json.dumps(document, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
