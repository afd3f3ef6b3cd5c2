"""``plan_trajectory``: the one entry point to the planners, and the ``auto`` loop over them.

Any planner may return a plan that is not safe; every plan is certified here
(:func:`planner.certificate.certify`), so no planner can mark its own work ``ok``. A planner
watches ``PlanOptions.remaining()`` and stops with a TIME_LIMIT result or
:class:`TimeLimitError`; the certificate watches the same deadline.

A caller may add its own test of a certified plan (``PlanOptions.accept``; the service passes the
closed-loop integrator, which ``planner`` must not import). A plan it rejects is NOT_VALIDATED
and ``auto`` goes on to the next planner, so the first plan that is both certified and accepted
wins; the check's report travels with the result as ``PlanResult.verdict``. With
``PlanOptions.refine`` the winner is then shortened in the time left (:mod:`.refine`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace

from planner.certificate import certify
from planner.errors import InvalidInputError, PlannerError, SolverError, TimeLimitError
from planner.problem import PlanResult, Problem, SolverInfo, Status
from planner.trajectory._checks import endpoint_obstacle_reason
from planner.trajectory.options import PlanOptions, Verdict
from planner.trajectory.refine import refine_plan
from planner.trajectory.registry import PLANNERS, PlannerEntry, available_methods, load_planners

log = logging.getLogger(__name__)


def _time_limit_result(
    method: str, options: PlanOptions, start: float, exc: TimeLimitError
) -> PlanResult:
    return PlanResult(
        Status.TIME_LIMIT,
        None,
        SolverInfo(method, solve_time_s=time.perf_counter() - start),
        reason=str(exc) or f"time limit of {options.time_limit_s:g} s ran out",
    )


def _run_one(entry: PlannerEntry, problem: Problem, options: PlanOptions) -> PlanResult:
    start = time.perf_counter()
    try:
        result = entry.fn(problem, options)
    except TimeLimitError as exc:
        return _time_limit_result(entry.name, options, start, exc)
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
    try:
        cert = certify(problem, result.plan, options.deadline)
    except TimeLimitError as exc:
        # A plan whose check did not finish is never ok, and an unchecked plan is not returned.
        return _time_limit_result(entry.name, options, start, exc)
    if result.status is Status.OK and not cert.ok:
        return replace(
            result,
            status=Status.NOT_CERTIFIED,
            reason="; ".join(cert.violations),
            certificate=cert,
        )
    result = replace(result, certificate=cert)
    if result.status is Status.OK:
        result = _accepted(problem, result, options)
    return result


def _accepted(problem: Problem, result: PlanResult, options: PlanOptions) -> PlanResult:
    """``result`` (ok, with a certified plan) judged by ``options.accept``: its verdict attached,
    and NOT_VALIDATED (or TIME_LIMIT) with the check's reason if the check rejects it."""
    if options.accept is None or result.plan is None:
        return result
    try:
        verdict = options.accept(problem, result.plan, options.deadline) or Verdict()
    except TimeLimitError as exc:
        verdict = Verdict(
            str(exc) or "the time limit ran out while checking the plan", None, Status.TIME_LIMIT
        )
    if verdict.accepted:
        return replace(result, verdict=verdict)
    return replace(result, status=verdict.status, reason=verdict.reason, verdict=verdict)


def plan_trajectory(
    problem: Problem, method: str = "auto", options: PlanOptions | None = None
) -> PlanResult:
    """Plan, certify and (with ``options.accept``) accept; with ``options.refine``, then shorten
    the plan in the time left. A refined plan must pass the same check, else the first stays."""
    opts = (options or PlanOptions()).with_deadline()
    result = _plan_trajectory(problem, method, opts)
    if opts.refine and result.status is Status.OK:
        refined = refine_plan(problem, result, opts)
        if refined.plan is not result.plan:
            refined = _accepted(problem, replace(refined, verdict=None), opts)
            if refined.status is not Status.OK:
                log.debug("refined plan rejected: %s", refined.reason)
                attempts = refined.solver.attempts
                if attempts:  # refine's own entry: certified, but not accepted
                    attempts = attempts[:-1] + ((attempts[-1][0], refined.status.value),)
                refined = replace(result, solver=replace(result.solver, attempts=attempts))
        result = refined
    return result


def _plan_trajectory(problem: Problem, method: str, options: PlanOptions) -> PlanResult:
    """Plan and certify. ``method`` is a registered planner name or ``auto`` (the planners that
    apply, cheapest first; the first certified and accepted plan wins). Naming a planner that
    does not apply raises InvalidInputError; an infeasible instance never raises: the status
    says so."""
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
    rejected: PlanResult | None = None  # the first certified plan the caller's check rejected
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
        if result.status is Status.NOT_VALIDATED and rejected is None:
            rejected = result
        last = result
    wanted = "certified and accepted" if opts.accept is not None else "certified"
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
            f"no {wanted} plan within the time limit of {opts.time_limit_s:g} s; "
            f"last attempt ({last.solver.method}): {last.reason}"
        )
    else:
        # A certified plan that only the caller's check rejected says more than a later failure.
        if rejected is not None:
            last = rejected
        status = last.status
        reason = (
            f"no planner produced a {wanted} plan: "
            + "; ".join(f"{m}: {o}" for m, o in attempts)
            + f". {'First rejection' if rejected is not None else 'Last reason'}"
            + f" ({last.solver.method}): {last.reason}"
        )
    return replace(
        last, status=status, reason=reason, solver=replace(last.solver, attempts=tuple(attempts))
    )


__all__ = ["plan_trajectory"]
