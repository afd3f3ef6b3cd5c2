"""Maximum bipartite matching by augmenting paths, repaired from a partial matching.

Each phase is one breadth-first search (scipy, in C) of the residual graph from all free robots
(robot -> goal along any allowed pair, goal -> its robot along the matching) and augments along
vertex-disjoint shortest paths to free goals. When a search reaches no free goal, no augmenting
path exists and the matching is maximum (Berge): this is an exact, combinatorial test.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_array
from scipy.sparse.csgraph import breadth_first_order

_NONE = -9999  # scipy's predecessor of an unreached node


def _residual(
    n: int, rows: NDArray[np.intp], cols: NDArray[np.intp], goal_of: NDArray[np.intp]
) -> csr_array:
    """Nodes: robots 0..n-1, goals n..2n-1, source 2n (edges to the free robots)."""
    owner = np.full(n, -1, dtype=np.intp)
    held = goal_of >= 0
    owner[goal_of[held]] = np.flatnonzero(held)
    taken = np.flatnonzero(owner >= 0)
    free = np.flatnonzero(~held)
    src = np.concatenate([rows, n + taken, np.full(len(free), 2 * n)])
    dst = np.concatenate([n + cols, owner[taken], free])
    return csr_array((np.ones(len(src), dtype=np.int8), (src, dst)), shape=(2 * n + 1, 2 * n + 1))


def _augment_phase(
    n: int, rows: NDArray[np.intp], cols: NDArray[np.intp], goal_of: NDArray[np.intp]
) -> bool:
    """One search and its disjoint augmentations, in place; False when none was found."""
    order, pred = breadth_first_order(
        _residual(n, rows, cols, goal_of), 2 * n, directed=True, return_predecessors=True
    )
    matched_goals = np.zeros(n, dtype=bool)
    matched_goals[goal_of[goal_of >= 0]] = True
    ends = [int(x) for x in order if x >= n and x < 2 * n and not matched_goals[x - n]]
    used = np.zeros(2 * n + 1, dtype=bool)
    found = False
    for end in ends:
        path = [end]
        while pred[path[-1]] != 2 * n:
            path.append(int(pred[path[-1]]))
        if used[path].any():
            continue
        used[path] = True
        for goal, robot in zip(path[0::2], path[1::2], strict=True):
            goal_of[robot] = goal - n
        found = True
    return found


def maximise_matching(
    n: int, rows: NDArray[np.intp], cols: NDArray[np.intp], goal_of: NDArray[np.intp]
) -> bool:
    """Grow ``goal_of`` (goal per robot, -1 if none; a matching on the allowed pairs
    ``rows``/``cols``) in place to a maximum matching; True when it is perfect."""
    while (goal_of < 0).any():
        if not _augment_phase(n, rows, cols, goal_of):
            return False
    return True
