"""Sparse bipartite graphs of candidate pairs (robot ``rows[e]``, goal ``cols[e]``, ``cost[e]``)
and their minimum-cost perfect matching by sparse Jonker-Volgenant (``lap.lapmod``)."""

from __future__ import annotations

from dataclasses import dataclass

import lap
import numpy as np
from numpy.typing import NDArray

# lapmod accepts costs below 1e6 only; costs are rescaled (which keeps the minimiser) to this.
_MAX_COST = 1e5


@dataclass(frozen=True)
class Graph:
    """Candidate pairs, sorted by robot then goal, without duplicates."""

    n: int
    rows: NDArray[np.intp]
    cols: NDArray[np.intp]
    cost: NDArray[np.float64]


def pair_keys(n: int, rows: NDArray[np.intp], cols: NDArray[np.intp]) -> NDArray[np.int64]:
    """One integer per pair, ``row * n + col``: sorted keys sort by robot, then goal."""
    return rows.astype(np.int64) * n + cols


def graph_of(n: int, keys: NDArray[np.int64], cost: NDArray[np.float64]) -> Graph:
    """The graph of the unique sorted pair ``keys`` with their costs."""
    return Graph(n, (keys // n).astype(np.intp), (keys % n).astype(np.intp), cost)


def solve_sparse(graph: Graph) -> NDArray[np.intp] | None:
    """Goal per robot of a minimum-cost perfect matching on ``graph``, or None when the solver
    does not return one (the graph must contain a perfect matching).

    Costs are shifted to at least 1 and scaled under lapmod's limit; both keep the minimiser."""
    n = graph.n
    c = graph.cost - graph.cost.min()
    top = float(c.max())
    c = 1.0 + (c * (_MAX_COST / top) if top > _MAX_COST else c)
    indptr = np.searchsorted(graph.rows, np.arange(n + 1))
    x, _ = lap.lapmod(n, c, indptr, graph.cols, return_cost=False)
    x = np.asarray(x, dtype=np.intp)
    if x.min() < 0 or len(np.unique(x)) != n:
        return None
    return x
