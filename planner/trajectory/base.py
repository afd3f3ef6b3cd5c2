"""The narrow interface every trajectory planner implements, and the registry behind ``auto``.

A planner is a function ``(Problem, PlanOptions) -> PlanResult``, registered with a cost rank and,
if it only suits some problems (the identity, method 1's own path), a ``why_not`` that says why
it does not apply to a problem. It may return a plan that is not safe; :func:`plan_trajectory`
certifies every plan, so no planner can mark its own work ``ok``. A planner watches
``PlanOptions.remaining()`` and stops with a TIME_LIMIT result or :class:`TimeLimitError`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

from planner.certificate import certify
from planner.errors import InvalidInputError, PlannerError, SolverError, TimeLimitError
from planner.problem import PlanResult, Problem, SolverInfo, Status
from planner.trajectory._checks import endpoint_obstacle_reason

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlanOptions:
    """Options common to every planner. ``deadline`` is a ``time.monotonic()`` instant."""

    time_limit_s: float = 10.0
    deadline: float | None = None
    #: After the first certified plan, spend the remaining time shortening it (refine.py).
    refine: bool = False

    def with_deadline(self) -> PlanOptions:
        if self.deadline is not None:
            return self
        return replace(self, deadline=time.monotonic() + self.time_limit_s)

    def remaining(self) -> float:
        """Seconds left before the deadline (the whole time limit if none is set)."""
        if self.deadline is None:
            return self.time_limit_s
        return self.deadline - time.monotonic()


PlannerFn = Callable[[Problem, PlanOptions], PlanResult]
#: None if the planner applies to the problem, else why not, in words a user can act on.
WhyNotFn = Callable[[Problem], str | None]


def applies_always(problem: Problem) -> str | None:
    return None


@dataclass(frozen=True)
class PlannerEntry:
    name: str
    fn: PlannerFn
    cost_rank: int  # auto tries lower ranks first
    description: str
    why_not: WhyNotFn = applies_always


PLANNERS: dict[str, PlannerEntry] = {}


def register(
    name: str, cost_rank: int, description: str, why_not: WhyNotFn = applies_always
) -> Callable[[PlannerFn], PlannerFn]:
    """Decorator adding a planner to the registry under ``name``; ``auto`` skips it where
    ``why_not(problem)`` gives a reason, and naming it there raises InvalidInputError."""

    def wrap(fn: PlannerFn) -> PlannerFn:
        PLANNERS[name] = PlannerEntry(name, fn, cost_rank, description, why_not)
        return fn

    return wrap


def _run_one(entry: PlannerEntry, problem: Problem, options: PlanOptions) -> PlanResult:
    start = time.perf_counter()
    try:
        result = entry.fn(problem, options)
    except TimeLimitError as exc:
        return PlanResult(
            Status.TIME_LIMIT,
            None,
            SolverInfo(entry.name, solve_time_s=time.perf_counter() - start),
            reason=str(exc) or f"time limit of {options.time_limit_s:g} s ran out",
        )
    except SolverError as exc:
        return PlanResult(
            Status.SOLVER_ERROR,
            None,
            SolverInfo(
                entry.name,
                solve_time_s=time.perf_counter() - start,
                solver_status=exc.solver_status,
            ),
            reason=str(exc),
        )
    except PlannerError as exc:
        return PlanResult(
            Status.INFEASIBLE,
            None,
            SolverInfo(entry.name, solve_time_s=time.perf_counter() - start),
            reason=str(exc),
        )
    if result.plan is None:
        return result
    cert = certify(problem, result.plan)
    if result.status is Status.OK and not cert.ok:
        return replace(
            result,
            status=Status.NOT_CERTIFIED,
            reason="; ".join(cert.violations),
            certificate=cert,
        )
    return replace(result, certificate=cert)


def available_methods() -> list[str]:
    """Every planner name, in the order ``auto`` tries them (skipping those whose ``why_not``
    objects to the problem)."""
    return [e.name for e in sorted(PLANNERS.values(), key=lambda e: e.cost_rank)]


def plan_trajectory(
    problem: Problem, method: str = "auto", options: PlanOptions | None = None
) -> PlanResult:
    """Plan and certify; with ``options.refine``, then shorten the plan in the time left."""
    opts = (options or PlanOptions()).with_deadline()
    result = _plan_trajectory(problem, method, opts)
    if opts.refine and result.status is Status.OK:
        from planner.trajectory.refine import refine_plan

        result = refine_plan(problem, result, opts)
    return result


def _plan_trajectory(problem: Problem, method: str, options: PlanOptions) -> PlanResult:
    """Plan and certify. ``method`` is a registered planner name or ``auto`` (the planners that
    apply, cheapest first; the first certified plan wins). Naming a planner that does not apply
    raises InvalidInputError; an infeasible instance never raises: the status says so."""
    from planner.trajectory import load_planners

    load_planners()
    opts = (options or PlanOptions()).with_deadline()
    if method != "auto":
        if method not in PLANNERS:
            raise InvalidInputError(
                "planner.method",
                f"unknown planner {method!r}; choose auto or one of {available_methods()}",
            )
        why_not = PLANNERS[method].why_not(problem)
        if why_not is not None:
            raise InvalidInputError("planner.method", why_not)
    # Every path, the identity included, refuses a start or goal within R of an obstacle.
    blocked = endpoint_obstacle_reason(problem)
    if blocked is not None:
        return PlanResult(Status.INFEASIBLE, None, SolverInfo(method), reason=blocked)
    if method != "auto":
        return _run_one(PLANNERS[method], problem, opts)
    attempts: list[tuple[str, str]] = []
    last: PlanResult | None = None
    for name in available_methods():
        if PLANNERS[name].why_not(problem) is not None:
            continue
        if opts.remaining() <= 0:
            break
        result = _run_one(PLANNERS[name], problem, opts)
        attempts.append((name, result.status.value if result.status is not Status.OK else "ok"))
        log.debug("auto: %s -> %s (%s)", name, result.status.value, result.reason)
        if result.status is Status.OK:
            return replace(result, solver=replace(result.solver, attempts=tuple(attempts)))
        last = result
    if last is None:
        return PlanResult(
            Status.TIME_LIMIT,
            None,
            SolverInfo("auto", attempts=tuple(attempts)),
            reason=f"time limit of {opts.time_limit_s:g} s ran out before any planner finished",
        )
    if opts.remaining() <= 0 and last.status is not Status.INFEASIBLE:
        status = Status.TIME_LIMIT
        reason = (
            f"no certified plan within the time limit of {opts.time_limit_s:g} s; "
            f"last attempt ({last.solver.method}): {last.reason}"
        )
    else:
        status = last.status
        reason = (
            "no planner produced a certified plan: "
            + "; ".join(f"{m}: {o}" for m, o in attempts)
            + f". Last reason: {last.reason}"
        )
    return replace(
        last, status=status, reason=reason, solver=replace(last.solver, attempts=tuple(attempts))
    )
