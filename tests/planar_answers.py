"""The planar answers that the 3D work must not change (issue 21: "2D answers are unchanged").

A handful of planar requests, one per planner ``auto`` reaches and the contract's own example,
each planned linear (the certified waypoints themselves: no curve optimiser, whose anytime result
depends on the machine's load) and smooth (its linear plan's makespan and its planner). What they
gave is recorded in ``tests/data/planar_answers.json``, written by

    python -m tests.planar_answers --write

at the commit named in that file; ``tests/test_planar_unchanged.py`` plans them again and
compares. Rewrite it only on purpose, for a change that is meant to change planar plans, and say
so in the commit.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from api.contract.convert import parse_request
from api.contract.schemas import REQUEST_EXAMPLE
from api.pipeline.run import plan
from tests.requests import MACRO_DEFLATE, POLYGON_TARGET, ROBOT, ROTATE_PIVOT, polygon, request

FILE = Path(__file__).with_name("data") / "planar_answers.json"
SQUARE = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]


def _points(starts: list[list[float]], goals: list[list[float]]) -> dict[str, Any]:
    return request({"points": starts}, {"points": goals}, assignment="keep")


def cases() -> dict[str, dict[str, Any]]:
    """Name -> planar request (``planner.smoothness`` is set per run)."""
    ring = [[2.0 * c, 2.0 * s] for c, s in ((1, 0), (0.6, 0.8), (0, 1), (-0.6, 0.8))]
    ring += [[-x, -y] for x, y in ring]
    pillar = _points(
        [[-3.0, 0.4 * k - 1.0] for k in range(6)], [[3.0, 0.4 * k - 1.0] for k in range(6)]
    )
    pillar["obstacles"] = [{"polygon": SQUARE}]
    return {
        "contract_example": json.loads(json.dumps(REQUEST_EXAMPLE)),
        "swap": _points([[0.0, 0.0], [2.0, 0.0]], [[2.0, 0.0], [0.0, 0.0]]),
        "antipodal8": _points(ring, [[-x, -y] for x, y in ring]),
        "pillar6": pillar,
        "macroscopic": MACRO_DEFLATE,
        "rotate_pivot": ROTATE_PIVOT,
        "polygon_target": POLYGON_TARGET,
        "mobius_line9": request(polygon(9, 1.5), {"mobius": {"map": "circle_to_line"}}),
        "explicit_min_sum": {
            **request({"points": [[0, 0], [1, 0], [2, 0]]}, {"points": [[2, 2], [0, 2], [1, 2]]}),
            "robot": dict(ROBOT),
        },
    }


def answer(body: dict[str, Any], smoothness: str) -> dict[str, Any]:
    """What is compared of one answer: status, planner, goals and, linear, the waypoints and
    times; smooth, the linear plan's makespan."""
    body = json.loads(json.dumps(body))
    body.setdefault("planner", {})["smoothness"] = smoothness
    out = plan(parse_request(body))
    got: dict[str, Any] = {
        "status": str(out.status),
        "method": out.solver.method if out.solver else None,
        "goals": out.goals,
        "linear_makespan": out.metrics.linear_makespan,
    }
    if smoothness == "linear":
        got["waypoints"] = out.waypoints
        got["times"] = out.times
    return got


def answers() -> dict[str, dict[str, Any]]:
    return {
        f"{name}/{smoothness}": answer(body, smoothness)
        for name, body in cases().items()
        for smoothness in ("linear", "smooth")
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.planar_answers", description=__doc__)
    parser.add_argument("--write", action="store_true", help=f"write {FILE}")
    args = parser.parse_args(argv)
    got = answers()
    if args.write:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
        ).stdout.strip()
        FILE.write_text(json.dumps({"commit": commit, "answers": got}, indent=1) + "\n")
    else:
        print(json.dumps(got, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
