"""What every planner is given and what a caller's acceptance check answers: the options common
to every planner (:class:`PlanOptions`, with the deadline the planners and the certificate watch)
and the :class:`Verdict` of the caller's own test of a certified plan (``PlanOptions.accept``).

Kept apart from the registry (:mod:`planner.trajectory.registry`) and the ``auto`` loop
(:mod:`planner.trajectory.auto`), so a planner and the loop that runs it both import these
without importing each other.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from planner.problem import Plan, Problem, Status


@dataclass(frozen=True)
class Verdict:
    """What an acceptance check says of a certified plan.

    ``reason`` is None if the plan is accepted, else why not, in words a user can act on;
    ``report`` is whatever the caller wants back with the plan (the integrator's report, say);
    ``status`` is what a rejected plan becomes: NOT_VALIDATED, or TIME_LIMIT when the check ran
    out of time before it could judge.
    """

    reason: str | None = None
    report: Any = None
    status: Status = Status.NOT_VALIDATED

    @property
    def accepted(self) -> bool:
        return self.reason is None


#: ``accept(problem, plan, deadline)``: the caller's test of a certified plan; ``deadline`` is the
#: ``time.monotonic()`` instant it should respect. None means accepted, with nothing to report.
AcceptFn = Callable[[Problem, Plan, float | None], Verdict | None]


@dataclass(frozen=True)
class PlanOptions:
    """Options common to every planner. ``deadline`` is a ``time.monotonic()`` instant."""

    time_limit_s: float = 10.0
    deadline: float | None = None
    #: After the first certified plan, spend the remaining time shortening it (refine.py).
    refine: bool = False
    #: The caller's acceptance test of every certified plan (see the module docstring).
    accept: AcceptFn | None = None

    def with_deadline(self) -> PlanOptions:
        if self.deadline is not None:
            return self
        return replace(self, deadline=time.monotonic() + self.time_limit_s)

    def remaining(self) -> float:
        """Seconds left before the deadline (the whole time limit if none is set)."""
        if self.deadline is None:
            return self.time_limit_s
        return self.deadline - time.monotonic()


__all__ = ["AcceptFn", "PlanOptions", "Verdict"]
