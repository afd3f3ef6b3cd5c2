"""The assignment benchmark: ``python -m bench.assignment_bench [--sizes N ...] [--out FILE]``.

Per instance, size and assignment (``min_sum``, ``bottleneck``), CPU seconds (one run each) of
the sparse certified solver, whether it certified its answer (otherwise the assigner falls back
to the dense solver, which this bench does not run beyond the reference sizes), and whether the
answer agrees with the dense reference (min_sum: equal cost within 1e-9 relative; bottleneck:
equal longest distance, then equal sum of squares, within 1e-9 relative) where that reference is
affordable (both up to 2000 robots by default: ``--reference-max`` for min_sum,
``--bottleneck-reference-max`` for the dense bottleneck threshold search); an uncertified row
has nothing to compare (the assigner would answer with the dense solver). Prints the table and
writes JSON only with ``--out``; exits 1 if an answer disagrees with its reference.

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

from planner.assignment.bottleneck import sparse_bottleneck
from planner.assignment.dense import bottleneck_dense, min_sum_dense
from planner.assignment.min_sum import certified_min_sum
from planner.assignment.normalise import normalise

Points = NDArray[np.float64]
Solver = Callable[[Points, Points], NDArray[np.intp] | None]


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


def sparse_min_sum(s: Points, g: Points) -> NDArray[np.intp] | None:
    """The sparse certified min_sum on normalised coordinates, as the assigner runs it."""
    return certified_min_sum(normalise(s), normalise(g))


SOLVERS: dict[str, tuple[Solver, Callable[[Points, Points], NDArray[np.intp]]]] = {
    "min_sum": (sparse_min_sum, min_sum_dense),
    "bottleneck": (sparse_bottleneck, bottleneck_dense),
}


def _same(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(abs(b), 1e-300)


def agree(method: str, s: Points, g: Points, a: NDArray[np.intp], b: NDArray[np.intp]) -> bool:
    """Whether assignment ``a`` is as good as the reference ``b`` by ``method``'s objective."""
    sq_a, sq_b = float(np.sum((s - g[a]) ** 2)), float(np.sum((s - g[b]) ** 2))
    if method == "min_sum":
        return _same(sq_a, sq_b)
    long_a = float(np.linalg.norm(s - g[a], axis=1).max())
    long_b = float(np.linalg.norm(s - g[b], axis=1).max())
    return _same(long_a, long_b) and _same(sq_a, sq_b)


def measure(method: str, s: Points, g: Points, reference: bool) -> dict[str, Any]:
    """One row: the sparse solver's time and certificate, and the reference check."""
    sparse, dense = SOLVERS[method]
    t = time.process_time()
    a = sparse(s, g)
    row: dict[str, Any] = {"method": method, "seconds": time.process_time() - t}
    row |= {"certified": a is not None, "dense_s": None, "agrees": None}
    if reference:
        t = time.process_time()
        b = dense(s, g)
        row["dense_s"] = time.process_time() - t
        row["agrees"] = None if a is None else agree(method, s, g, a, b)
    return row


def run(sizes: list[int], reference_max: dict[str, int]) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for name, build in INSTANCES.items():
        for n in sizes:
            s, g = build(n, np.random.default_rng(n))
            for method in SOLVERS:
                row = {"instance": name, "n": n}
                row |= measure(method, s, g, n <= reference_max[method])
                rows.append(row)
                print(format_row(row), flush=True)
    return rows


HEADER = (
    f"{'instance':<12} {'n':>5}  {'method':<10} {'sparse_s':>8} {'certified':>9}"
    f"  {'dense_s':>8} {'agrees':>6}"
)


def _secs(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def format_row(r: dict[str, Any]) -> str:
    agrees = "-" if r["agrees"] is None else str(r["agrees"])
    return (
        f"{r['instance']:<12} {r['n']:>5}  {r['method']:<10} {_secs(r['seconds']):>8} "
        f"{str(r['certified']):>9}  {_secs(r['dense_s']):>8} {agrees:>6}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.assignment_bench", description=__doc__)
    parser.add_argument("--sizes", type=int, nargs="+", default=[500, 1000, 2000, 5000])
    parser.add_argument("--reference-max", type=int, default=2000)
    parser.add_argument("--bottleneck-reference-max", type=int, default=2000)
    parser.add_argument("--out", help="write the JSON results here")
    args = parser.parse_args(argv)
    print("CPU seconds, one run each", flush=True)
    print(HEADER, flush=True)
    limits = {"min_sum": args.reference_max, "bottleneck": args.bottleneck_reference_max}
    rows = run(args.sizes, limits)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump({"rows": rows}, fh, indent=2)
    return 0 if all(r["agrees"] is not False for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
