"""The assignment benchmark: ``python -m bench.assignment_bench [--sizes N ...] [--out FILE]``.

Per instance and size, CPU seconds (one run each): ``min_sum`` as dense LSAP on raw squared
distances (the previous solver) against :func:`~planner.assignment.assign_min_sum` (normalised
coordinates), whether they agree (equal cost within 1e-9 relative), and
:func:`~planner.assignment.assign_bottleneck` up to ``--bottleneck-max`` robots (it is still the
dense threshold search and runs for minutes beyond). Prints the table and writes JSON only with
``--out``; exits 1 if a min_sum cost disagrees.

Instances (density one robot per square metre): ``uniform`` (random starts and goals in one
square) and ``circle_line`` (a circle of robots to a distant line, the shape of method 2's
goals, where dense LSAP was slowest).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from planner.assignment import assign_bottleneck, assign_min_sum

Points = NDArray[np.float64]


def uniform(n: int, rng: np.random.Generator) -> tuple[Points, Points]:
    side = float(np.sqrt(n))
    return rng.uniform(0, side, (n, 2)), rng.uniform(0, side, (n, 2))


def circle_line(n: int, rng: np.random.Generator) -> tuple[Points, Points]:
    radius = 0.25 * n / (2 * np.pi) + 1.0
    ang = 2 * np.pi * np.arange(n) / n
    s = radius * np.column_stack([np.cos(ang), np.sin(ang)])
    g = np.column_stack([np.linspace(-2 * radius, 2 * radius, n), np.full(n, 1.5 * radius)])
    return s, g[rng.permutation(n)]


INSTANCES: dict[str, Callable[[int, np.random.Generator], tuple[Points, Points]]] = {
    "uniform": uniform,
    "circle_line": circle_line,
}


def min_sum_raw(s: Points, g: Points) -> NDArray[np.intp]:
    """The previous min_sum: dense LSAP on raw squared distances."""
    rows, cols = linear_sum_assignment(cdist(s, g, "sqeuclidean"))
    out = np.empty(len(s), dtype=np.intp)
    out[rows] = cols
    return out


def timed(fn: Callable[[Points, Points], NDArray[np.intp]], s: Points, g: Points) -> Any:
    t = time.process_time()
    out = fn(s, g)
    return time.process_time() - t, out


def run(sizes: list[int], bottleneck_max: int) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for name, build in INSTANCES.items():
        for n in sizes:
            s, g = build(n, np.random.default_rng(n))
            row: dict[str, Any] = {"instance": name, "n": n}
            t_old, a_old = timed(min_sum_raw, s, g)
            t_new, a_new = timed(assign_min_sum, s, g)
            c_old = float(np.sum((s - g[a_old]) ** 2))
            c_new = float(np.sum((s - g[a_new]) ** 2))
            row |= {"min_sum_dense_s": t_old, "min_sum_new_s": t_new}
            row["min_sum_agree"] = abs(c_new - c_old) <= 1e-9 * max(c_old, 1e-300)
            if n <= bottleneck_max:
                row["bottleneck_s"] = timed(assign_bottleneck, s, g)[0]
            else:
                row["bottleneck_s"] = None
            rows.append(row)
            print(format_row(row), flush=True)
    return rows


HEADER = (
    f"{'instance':<12} {'n':>5}  {'min_sum raw':>11} {'new':>7} {'same':>5}  {'bottleneck':>10}"
)


def _secs(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def format_row(r: dict[str, Any]) -> str:
    return (
        f"{r['instance']:<12} {r['n']:>5}  {_secs(r['min_sum_dense_s']):>11} "
        f"{_secs(r['min_sum_new_s']):>7} {str(r['min_sum_agree']):>5}  "
        f"{_secs(r['bottleneck_s']):>10}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.assignment_bench", description=__doc__)
    parser.add_argument("--sizes", type=int, nargs="+", default=[500, 1000, 2000, 5000])
    parser.add_argument("--bottleneck-max", type=int, default=1000)
    parser.add_argument("--out", help="write the JSON results here")
    args = parser.parse_args(argv)
    print("CPU seconds, one run each", flush=True)
    print(HEADER, flush=True)
    rows = run(args.sizes, args.bottleneck_max)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump({"rows": rows}, fh, indent=2)
    return 0 if all(r["min_sum_agree"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
