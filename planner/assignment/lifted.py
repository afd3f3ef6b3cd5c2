"""Cheapest goals after prices over ALL pairs, without the N x N matrix (squared distances).

For robot ``s`` and goal ``g`` with price ``v``, ``|s - g|^2 - v = |(s, 0) - (g, h)|^2 - V`` with
the goal lifted to a third coordinate ``h = sqrt(V - v)`` (``V = max v``). So the goals that are
cheapest for a robot after prices are its nearest neighbours among the lifted goals, which a
k-d tree finds exactly; this both checks the optimality certificate over every pair and proposes
the candidate pairs that break it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree


def cheapest_goals(
    starts: NDArray[np.float64], goals: NDArray[np.float64], v: NDArray[np.float64], k: int
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """For each robot, the ``k`` goals of least ``|s_i - g_j|^2 - v_j`` and those values, both
    (n, k) in increasing order."""
    top = float(v.max())
    lifted = np.column_stack([goals, np.sqrt(np.maximum(top - v, 0.0))])
    k = min(k, len(goals))
    dist, idx = cKDTree(lifted).query(np.column_stack([starts, np.zeros(len(starts))]), k=k)
    dist, idx = dist.reshape(len(starts), k), idx.reshape(len(starts), k)
    return dist**2 - top, idx.astype(np.intp)
