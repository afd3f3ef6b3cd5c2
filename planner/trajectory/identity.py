"""The identity (case 0 of docs/model.md section 2): nobody moves, so the plan is one still segment.

It applies only when every robot's goal is its start (to the certificate's position tolerance);
``auto`` tries it first, and the certificate still checks its plan like any other.
"""

from __future__ import annotations

import time

import numpy as np

from planner.certificate import POS_TOL
from planner.problem import PlanResult, Problem
from planner.trajectory._common import finished, out_of_time, single_segment
from planner.trajectory.options import PlanOptions
from planner.trajectory.registry import register

METHOD = "identity"


def why_not_identity(problem: Problem) -> str | None:
    """None if nobody moves more than ``POS_TOL`` (m), else which robot moves and how far."""
    moved = np.linalg.norm(problem.goals - problem.starts, axis=1)
    i = int(np.argmax(moved))
    if moved[i] <= POS_TOL:
        return None
    return (
        f"'identity' keeps every robot where it is, but robot {i} moves {moved[i]:.3g} m; "
        "choose auto or a planner that moves robots"
    )


@register(
    METHOD,
    cost_rank=0,
    description="nothing moves: one still segment",
    why_not=why_not_identity,
)
def plan_identity(problem: Problem, options: PlanOptions) -> PlanResult:
    """Two rows: the starts, then the goals (the same points to POS_TOL) 1 ms or more later."""
    started = time.perf_counter()
    if options.remaining() <= 0:
        return out_of_time(options, METHOD, started, "checking that nothing moves")
    return finished(single_segment(problem), METHOD, started, 1)
