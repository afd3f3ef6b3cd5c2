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

A second opinion: a certified plan from a planner that searches for the shortest makespan
(:data:`SEARCHERS`) that is more than :data:`SECOND_OPINION_GAIN` times the makespan lower bound
waits, unchecked, when the next planner is a searcher too, and so does a plan of
:data:`ALTITUDE` (in 3D) more than :data:`ALTITUDE_GAIN` times the bound, while the planners
after it run, each on at most :data:`SECOND_OPINION_SHARE` of the time left, until one certifies
a plan; then
the shorter of the certified plans is checked first and the other is the fallback (its attempt
says ``longer`` if it was not needed). (SCP's plan
of ten robots exchanging places can be 2.5 times the bound where the NLP's is 1.01: the plan a
smooth request optimises its curve from should be the better one.)
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace

from planner.bounds import makespan_lower_bound
from planner.certificate import certify
from planner.errors import InvalidInputError, PlannerError, SolverError, TimeLimitError
from planner.problem import PlanResult, Problem, SolverInfo, Status
from planner.trajectory._checks import endpoint_obstacle_reason
from planner.trajectory.options import PlanOptions, Verdict
from planner.trajectory.refine import refine_plan
from planner.trajectory.registry import PLANNERS, PlannerEntry, available_methods, load_planners

log = logging.getLogger(__name__)

#: The planners that search for the shortest makespan (not the identity: nobody moves).
SEARCHERS = frozenset({"scp", "nlp"})
#: Planners whose certified plan always waits for the next planner's (3D: crossing streams
#: passing above and below each other).
ALTITUDE = frozenset({"altitude"})
#: ... unless it is within this factor of the makespan lower bound: no plan is shorter by more.
ALTITUDE_GAIN = 1.05
#: A certified plan of a SEARCHER longer than this times the makespan lower bound waits for the
#: next planner's, when that is a SEARCHER too (the module docstring) ...
SECOND_OPINION_GAIN = 1.3
#: ... which runs on at most this share of the time left.
SECOND_OPINION_SHARE = 0.75
#: The attempt outcome of a held plan while it waits, and once a shorter plan was accepted.
HELD = "held"
LONGER = "longer"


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
    """``entry``'s plan, certified and, if ok, accepted (``options.accept``)."""
    result = _run_certified(entry, problem, options)
    if result.status is Status.OK:
        result = _accepted(problem, result, options)
    return result


def _run_certified(entry: PlannerEntry, problem: Problem, options: PlanOptions) -> PlanResult:
    """``entry``'s plan and its certificate (NOT_CERTIFIED if it fails), not yet accepted."""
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
    return replace(result, certificate=cert)


def _outcome(result: PlanResult) -> str:
    return "ok" if result.status is Status.OK else result.status.value


def _makespan(result: PlanResult) -> float:
    return result.plan.makespan if result.plan is not None else float("inf")


def _lower_bound(problem: Problem) -> float:
    lim = problem.robot
    return float(makespan_lower_bound(problem.starts, problem.goals, lim.max_speed, lim.max_accel))


def _wants_second_opinion(problem: Problem, name: str, following: str, result: PlanResult) -> bool:
    """Whether ``name``'s certified ``result`` waits for the plan of the planner that follows:
    a SEARCHER's long plan when a SEARCHER follows, and :data:`ALTITUDE`'s unless it is within
    :data:`ALTITUDE_GAIN` of the bound (passing above and below costs 2H of climb where passing
    beside costs 2R: which is shorter depends on the crossing, so the next plan decides)."""
    if name in ALTITUDE:
        return _makespan(result) > ALTITUDE_GAIN * _lower_bound(problem)
    return (
        name in SEARCHERS
        and following in SEARCHERS
        and _makespan(result) > SECOND_OPINION_GAIN * _lower_bound(problem) > 0.0
    )


def _second_opinion_options(options: PlanOptions) -> PlanOptions:
    """``options`` with a deadline :data:`SECOND_OPINION_SHARE` of the time left from now, so a
    plan held for a second opinion keeps time for its own check."""
    share = SECOND_OPINION_SHARE * max(0.0, options.remaining())
    return replace(options, deadline=time.monotonic() + share)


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
    apply, cheapest first; the first certified and accepted plan wins, but for a second opinion,
    see the module docstring). Naming a planner that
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
    names = [name for name in available_methods() if PLANNERS[name].why_not(problem) is None]
    attempts: list[tuple[str, str]] = []
    last: PlanResult | None = None
    rejected: PlanResult | None = None  # the first certified plan the caller's check rejected
    held: list[tuple[int, PlanResult]] = []  # a certified plan waiting for a second opinion

    def check(candidates: list[tuple[int, PlanResult]]) -> PlanResult | None:
        """The first of ``candidates`` (attempt index, certified result), shortest first, that
        the caller's check accepts, with the attempts so far; None if it rejects them all."""
        nonlocal last, rejected
        for at, candidate in sorted(candidates, key=lambda c: _makespan(c[1])):
            checked = _accepted(problem, candidate, opts)
            attempts[at] = (attempts[at][0], _outcome(checked))
            if checked.status is Status.OK:
                done = tuple((m, LONGER if o == HELD else o) for m, o in attempts)
                return replace(checked, solver=replace(checked.solver, attempts=done))
            if checked.status is Status.NOT_VALIDATED and rejected is None:
                rejected = checked
            last = checked
        return None

    for k, name in enumerate(names):
        if opts.remaining() <= 0:
            break
        run_opts = _second_opinion_options(opts) if held else opts
        result = _run_certified(PLANNERS[name], problem, run_opts)
        attempts.append((name, _outcome(result)))
        log.debug("auto: %s -> %s (%s)", name, result.status.value, result.reason)
        candidates = [(len(attempts) - 1, result)] if result.status is Status.OK else []
        if result.status is not Status.OK:
            last = result
        if (
            candidates
            and not held
            and k + 1 < len(names)
            and _wants_second_opinion(problem, name, names[k + 1], result)
        ):
            held, candidates = candidates, []
            attempts[-1] = (name, HELD)
            continue
        if held:
            if not candidates and k + 1 < len(names):
                continue  # no second opinion yet: the one after may give it
            candidates, held = candidates + held, []
        if candidates:
            found = check(candidates)
            if found is not None:
                return found
    if held:
        found = check(held)
        if found is not None:
            return found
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
