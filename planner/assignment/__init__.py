"""Which robot takes which goal (docs/model.md section 5): ``keep``, ``min_sum`` (the assignment
problem on squared distances; with synchronised straight lines this is CAPT) and ``bottleneck``
(minimise the longest distance, then the sum of squares among those).

Both optimising assignments are exact. They solve sparse candidate graphs and check a proof of
optimality at run time (:mod:`~planner.assignment.min_sum`, :mod:`~planner.assignment.bottleneck`);
when the proof fails they fall back to the dense solvers (:mod:`~planner.assignment.dense`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray
from planner.assignment.bottleneck import assign_bottleneck
from planner.assignment.min_sum import assign_min_sum
from planner.errors import InvalidInputError

AssignmentName = Literal["keep", "min_sum", "bottleneck"]
Assigner = Callable[[FloatArray, FloatArray], NDArray[np.intp]]

__all__ = [
    "ASSIGNERS",
    "AssignmentName",
    "assign_bottleneck",
    "assign_goals",
    "assign_keep",
    "assign_min_sum",
]


def assign_keep(starts: FloatArray, goals: FloatArray) -> NDArray[np.intp]:
    """Robot i takes goal i."""
    return np.arange(len(starts))


ASSIGNERS: dict[str, Assigner] = {
    "keep": assign_keep,
    "min_sum": assign_min_sum,
    "bottleneck": assign_bottleneck,
}


def assign_goals(starts: FloatArray, goals: FloatArray, method: str) -> NDArray[np.intp]:
    """Goal index for each robot, shape (N,): robot i goes to ``goals[result[i]]``."""
    if method not in ASSIGNERS:
        raise InvalidInputError(
            "planner.assignment",
            f"unknown assignment {method!r}; choose one of {sorted(ASSIGNERS)}",
        )
    if len(starts) != len(goals):
        raise InvalidInputError("target", f"{len(goals)} goals for {len(starts)} robots")
    return ASSIGNERS[method](starts, goals)
