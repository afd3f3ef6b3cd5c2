"""One planning request end to end, on types parsed once: the plan (goals, trajectory,
certificate, integrator) or the goals only.

A smooth request (``planner.smoothness`` "smooth", the default) judges every certified linear
candidate by :func:`api.pipeline.checks.smooth_check` (smooth it, certify the curve, sample
waypoints that certify as a linear plan, track the curve); the response is built from what that
check found (:mod:`api.pipeline.responses`). The check of a plan someone else made is
:mod:`api.pipeline.validate`, its export :mod:`api.pipeline.export`.

The CLI, the service (in its planning pool) and batch jobs all call these functions with an
already validated :mod:`api.contract.schemas` model and get back the typed response, so a plan is
judged and written the same way wherever it comes from. Invalid input raises
``InvalidInputError``; a well-formed request with no safe plan is a response with a status.
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace

from api.contract import schemas as s
from api.contract.convert import goals_response, plan_response, request_from_schema
from api.contract.encode import encode
from api.pipeline.advice import plan_warnings
from api.pipeline.checks import SmoothOutcome, integrator_check, linear_report, smooth_check
from api.pipeline.deadline import Deadline
from api.pipeline.outcome import outcome_for
from api.pipeline.plan_length import max_plan_s
from api.pipeline.responses import rejected_smooth_response, smooth_response
from planner.errors import InfeasibleError, SolverError, TimeLimitError
from planner.problem import Status
from planner.transformation import (
    plan_transformation,
    resolve_goals,
    with_warnings,
)

log = logging.getLogger(__name__)


def goals(request: s.TransformRequest) -> s.PlanResponse:
    """Goals, assignment and case only (``formation goals``). Raises InvalidInputError."""
    return goals_response(resolve_goals(request_from_schema(request)))


def plan(request: s.TransformRequest, deadline: Deadline | None = None) -> s.PlanResponse:
    """The plan response of ``request``: planned, certified and validated, every candidate plan
    once (``auto`` goes on past a plan the check rejects), all within ``planner.time_limit_s``.

    With ``planner.smoothness`` "smooth" (the default) the check is :func:`smooth_check` and an
    ok plan carries its certified, tracked ``trajectory``; with "linear" it is the integrator
    on the waypoint plan (:func:`integrator_check`) and there is no trajectory. A non-ok plan
    is the linear candidate as it was, the smooth check's findings under
    ``details.smoothing``. Raises InvalidInputError for an invalid request.

    ``deadline`` is the request's one deadline (:mod:`api.pipeline.deadline`), made by the
    caller before it parsed the request; without one, it is ``planner.time_limit_s`` from now.
    Reading the obstacles, goals, planning, checking and sampling all watch it."""
    if deadline is None:
        deadline = Deadline.start(request.planner.time_limit_s)
    smoothness = request.planner.smoothness
    smooth = smoothness != "linear"
    accept = (
        smooth_check(request.output.sample_dt, c2=smoothness == "c2")
        if smooth
        else integrator_check
    )
    try:
        req = replace(request_from_schema(request, deadline.at), max_plan_s=max_plan_s())
        result = plan_transformation(req, accept=accept, deadline=deadline.at)
    except (InfeasibleError, TimeLimitError, SolverError) as exc:
        return outcome_for(exc)
    linear = result.result.plan
    if linear is None:
        return plan_response(result)
    verdict = result.result.verdict
    found = verdict.report if verdict is not None else None
    if result.result.status is Status.OK:
        # The warnings of the plan answered: the smooth curve when it is the plan, else the
        # linear plan.
        smooth_curve = found.trajectory if isinstance(found, SmoothOutcome) else None
        lower = result.metrics.get("makespan_lower_bound")
        warned = plan_warnings(result.problem, smoothness, linear, smooth_curve, lower)
        result = with_warnings(result, *warned)
    if isinstance(found, SmoothOutcome):
        if result.result.status is Status.OK:
            return smooth_response(result, found)
        out = rejected_smooth_response(result, found, deadline.at)
    else:
        # A plan the check never saw (it failed the certificate): its report still helps, if
        # there is time left for it (past the deadline the answer is due now, without one).
        report = found
        if report is None and deadline.left() > 0:
            report = linear_report(result.problem, linear, deadline.at)
        out = plan_response(result, report)
    if out.status != "ok":
        log.info("returning a %s plan: %s", out.status, out.reason)
    return out


def plan_json(job: tuple[s.TransformRequest, float, float]) -> str:
    """:func:`plan` as the JSON text the service answers, made where it is planned (a pool
    worker), so the service's event loop neither unpickles nor encodes a plan. ``job`` is the
    request, the wall-clock instant (``time.time()``) it was submitted, and the seconds the
    server had already spent on it (reading, checking): the wait between is the plan's
    ``queue_wait_s``, not counted; the seconds spent are, so the deadline covers the request
    from its arrival to the encoded answer."""
    request, submitted, spent_s = job
    waited = max(0.0, time.time() - submitted)
    deadline = Deadline.start(request.planner.time_limit_s, spent_s)
    outcome = encoded_within(plan(request, deadline), deadline)
    outcome.queue_wait_s = waited
    return encode(outcome)


def encoded_within(outcome: s.PlanResponse, deadline: Deadline) -> s.PlanResponse:
    """``outcome``, or a ``time_limit`` answer if ``deadline`` passed before an ``ok`` plan
    could be encoded (the answer's size is bounded separately, so encoding it is quick); an
    answer that is not ``ok`` already says why and is kept."""
    if outcome.status != "ok":
        return outcome
    try:
        deadline.check("before the answer could be encoded")
    except TimeLimitError as exc:
        return outcome_for(exc)
    return outcome


def plan_line(request: s.TransformRequest) -> s.PlanResponse:
    """:func:`plan` that never raises (batch lines): any exception becomes the response that
    reports it, per the error table."""
    try:
        return plan(request)
    except Exception as exc:  # noqa: BLE001 - one bad line must never stop a batch
        return outcome_for(exc)


__all__ = ["encoded_within", "goals", "plan", "plan_json", "plan_line"]
