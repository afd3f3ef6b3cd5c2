"""The smooth-plan benchmark: ``python -m bench.smooth_bench [--out FILE]``.

Per case, through the pipeline every way in uses (``api.pipeline.run.plan`` on a parsed
request): the smooth plan (``planner.smoothness`` "smooth", the default) and the linear plan of
the same request ("linear"), their makespans, planning times (wall clock, one run each) and the
integrator's tracking error of the smooth curve (the ``linear`` column is the linear plan's
own status). Every smooth row must be ``ok`` with a trajectory, its validation ok and its
tracking error below ``1e-3 R``; the command exits 1 if not. Prints the table (on stderr when
the JSON goes to stdout) and writes JSON only to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from api.contract.convert import json_safe, parse_request
from api.outfile import write_text
from bench.run import machine

ROBOT = {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0}
R = ROBOT["radius"]
#: The largest tracking error a smooth plan may show, as a fraction of R.
TRACKING_TOL = 1e-3


def random_exchange(n: int = 30, side: float = 5.0, seed: int = 0) -> dict[str, Any]:
    """``n`` robots at random in a ``side`` m box (at least 3R apart) exchange places: robot i
    goes to where robot ``perm[i]`` started (a seeded random permutation), assignment keep."""
    rng = np.random.default_rng(seed)
    points: list[np.ndarray] = []
    while len(points) < n:
        p = rng.uniform(0.0, side, 2)
        if all(np.linalg.norm(p - q) >= 3 * R for q in points):
            points.append(p)
    starts = np.array(points)
    goals = starts[rng.permutation(n)]
    return {
        "start": {"points": starts.tolist()},
        "target": {"points": goals.tolist()},
        "robot": dict(ROBOT),
        "planner": {"assignment": "keep", "time_limit_s": 60.0},
    }


def antipodal_swap(n: int = 20) -> dict[str, Any]:
    """A regular ``n``-gon of radius 1 m rotated half a turn: every robot to its antipode."""
    return {
        "start": {"polygon": {"n": n, "radius": 1.0}},
        "target": {"elementary": {"rotate_deg": 180.0}},
        "robot": dict(ROBOT),
        "planner": {"time_limit_s": 60.0},
    }


def corridor(n: int = 6, width: float = 1.0) -> dict[str, Any]:
    """A polygon of ``n`` (radius 0.6 m, wider than the corridor) moves 6 m to the right
    through a ``width`` m corridor between two 1 m long walls."""
    half = width / 2.0
    walls = [
        {"polygon": [[-0.5, half], [0.5, half], [0.5, half + 2.0], [-0.5, half + 2.0]]},
        {"polygon": [[-0.5, -half - 2.0], [0.5, -half - 2.0], [0.5, -half], [-0.5, -half]]},
    ]
    return {
        "start": {"polygon": {"n": n, "radius": 0.6, "centroid": [-3.0, 0.0]}},
        "target": {"elementary": {"translate": [6.0, 0.0]}},
        "robot": dict(ROBOT),
        "obstacles": walls,
        "planner": {"time_limit_s": 60.0},
    }


def mobius_line(n: int = 17) -> dict[str, Any]:
    """Method 2: the exact circle-to-line Möbius map of a regular ``n``-gon (radius 1 m)."""
    return {
        "start": {"polygon": {"n": n, "radius": 1.0}},
        "target": {"mobius": {"map": "circle_to_line", "variant": "exact"}},
        "robot": dict(ROBOT),
        "planner": {"time_limit_s": 60.0},
    }


def macroscopic_line(n: int = 6) -> dict[str, Any]:
    """Method 1: a regular ``n``-gon (radius 1 m) deflated to a line, s_x auto, s_y = 0."""
    return {
        "start": {"polygon": {"n": n, "radius": 1.0}},
        "target": {"macroscopic": {"shaping_radii": ["auto", 0.0]}},
        "robot": dict(ROBOT),
        "planner": {"time_limit_s": 60.0},
    }


@dataclass(frozen=True)
class SmoothCase:
    name: str
    n: int
    request: dict[str, Any]


CASES = (
    SmoothCase("random_exchange", 30, random_exchange(30)),
    SmoothCase("antipodal_swap", 20, antipodal_swap(20)),
    SmoothCase("corridor_polygon", 6, corridor(6)),
    SmoothCase("mobius_circle_to_line", 17, mobius_line(17)),
    SmoothCase("macroscopic_to_line", 6, macroscopic_line(6)),
)


def with_smoothness(request: dict[str, Any], smoothness: str) -> dict[str, Any]:
    return {**request, "planner": {**request.get("planner", {}), "smoothness": smoothness}}


def smooth_failures(plan: Any) -> list[str]:
    """Why a smooth plan response misses the bar (ok, trajectory, validation, tracking)."""
    out = []
    if plan.status != "ok":
        out.append(f"status {plan.status}: {plan.reason}")
    if plan.trajectory is None:
        out.append("no trajectory")
    validation = plan.validation
    if validation is None or not validation.ok:
        out.append(f"validation not ok: {validation.violations if validation else None}")
    error = validation.tracking_error if validation else None
    if error is None or error >= TRACKING_TOL * R:
        out.append(f"tracking error {error} m >= {TRACKING_TOL:g} R")
    return out


def run_case(case: SmoothCase) -> dict[str, Any]:
    from api.pipeline.run import plan

    row: dict[str, Any] = {"case": case.name, "n": case.n}
    for smoothness in ("smooth", "linear"):
        request = parse_request(with_smoothness(case.request, smoothness))
        t0 = time.perf_counter()
        out = plan(request)
        row[f"{smoothness}_plan_time_s"] = time.perf_counter() - t0
        row[f"{smoothness}_status"] = out.status
        row[f"{smoothness}_makespan"] = out.metrics.makespan
        if smoothness == "smooth":
            row["tracking_error"] = out.validation.tracking_error if out.validation else None
            row["method"] = out.solver.method if out.solver else None
            row["pieces"] = None if out.trajectory is None else len(out.trajectory.durations)
            row["degree"] = None if out.trajectory is None else out.trajectory.degree
            row["linear_candidate_makespan"] = out.metrics.linear_makespan
            row["failures"] = smooth_failures(out)
    return row


def _fmt(value: Any, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def table(rows: list[dict[str, Any]]) -> str:
    head = (
        f"{'case':<24}{'n':>4}{'method':>10}{'pieces':>7}{'deg':>4}"
        f"{'smooth T':>10}{'linear T':>10}{'linear':>15}{'smooth s':>10}{'linear s':>10}"
        f"{'track/R':>10}  smooth ok"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        err = r["tracking_error"]
        lines.append(
            f"{r['case']:<24}{r['n']:>4}{r['method'] or '-':>10}{_fmt(r['pieces'], 'd'):>7}"
            f"{_fmt(r['degree'], 'd'):>4}{_fmt(r['smooth_makespan'], '.3f'):>10}"
            f"{_fmt(r['linear_makespan'], '.3f'):>10}{r['linear_status']:>15}"
            f"{r['smooth_plan_time_s']:>10.2f}"
            f"{r['linear_plan_time_s']:>10.2f}{_fmt(None if err is None else err / R, '.1e'):>10}"
            f"  {'yes' if not r['failures'] else 'NO: ' + '; '.join(r['failures'])}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.smooth_bench", description=__doc__)
    parser.add_argument("--out", help="write the JSON results here (- for stdout)")
    args = parser.parse_args(argv)
    rows = [run_case(case) for case in CASES]
    to_stdout = args.out == "-"
    print(table(rows), file=sys.stderr if to_stdout else sys.stdout)
    if args.out:
        doc = {"machine": machine(), "tracking_tol_over_R": TRACKING_TOL, "cases": rows}
        write_text(args.out, json.dumps(json_safe(doc), indent=2) + "\n")
    return 0 if all(not r["failures"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
