"""One request end to end, on types parsed once: plan (goals, trajectory, certificate,
integrator), goals only, the check of a plan someone else made, or the export of a smooth plan.

A smooth request (``planner.smoothness`` "smooth", the default) judges every certified linear
candidate by :func:`smooth_check` (smooth it, certify the curve, sample waypoints that certify as
a linear plan, track the curve); the response is built from what that check found.

The CLI, the service (in its planning pool) and batch jobs all call these functions with an
already validated :mod:`api.contract.schemas` model and get back the typed response, so a plan is
judged and written the same way wherever it comes from. Invalid input raises
``InvalidInputError``; a well-formed request with no safe plan is a response with a status.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from api.contract import schemas as s
from api.contract.convert import (
    certificate_fields,
    goals_response,
    json_safe,
    plan_response,
    problem_from_request,
    request_from_schema,
    trajectory_from_schema,
    trajectory_schema,
)
from api.contract.encode import encode
from api.pipeline.outcome import outcome_for
from planner._types import FloatArray
from planner.certificate import Certificate, certify
from planner.errors import InfeasibleError, InvalidInputError, SolverError, TimeLimitError
from planner.problem import Plan, Problem, Status
from planner.smooth import Trajectory, certify_trajectory, smooth_certified
from planner.trajectory.base import AcceptFn, Verdict
from planner.transformation import TransformationResult, plan_transformation, resolve_goals

if TYPE_CHECKING:
    from sim.integrator import ValidationReport

log = logging.getLogger(__name__)


def goals(request: s.TransformRequest) -> s.PlanResponse:
    """Goals, assignment and case only (``formation goals``). Raises InvalidInputError."""
    return goals_response(resolve_goals(request_from_schema(request)))


def integrator_check(problem: Problem, trajectory: Plan, deadline: float | None) -> Verdict:
    """The acceptance check of every certified plan (``PlanOptions.accept``): the closed-loop
    integrator, within ``deadline``. Its report comes back as the verdict's ``report``."""
    from sim.integrator import simulate_plan

    report = simulate_plan(problem, trajectory, deadline=deadline)
    if report.ok:
        return Verdict(report=report)
    if report.timed_out:
        return Verdict(
            "the time limit ran out before the integrator finished checking the plan; "
            "raise planner.time_limit_s",
            report,
            Status.TIME_LIMIT,
        )
    return Verdict("the integrator rejected the plan: " + "; ".join(report.violations), report)


#: Default largest step (s) between waypoints sampled from a smooth plan; halved (up to
#: SAMPLE_HALVINGS times) until the samples certify as a linear plan.
DEFAULT_SAMPLE_DT = 0.05
SAMPLE_HALVINGS = 8
#: Robot positions (rows times robots) the default step aims at, at most: past it the default
#: step grows (a 1,000-robot, 90 s plan at 0.05 s would be 3.6 million numbers, 70 MB of JSON).
DEFAULT_SAMPLE_POSITIONS = 100_000


def default_sample_dt(trajectory: Trajectory) -> float:
    """:data:`DEFAULT_SAMPLE_DT`, or coarser so that about :data:`DEFAULT_SAMPLE_POSITIONS`
    positions are sampled (breakpoints come on top, and halving still refines the step)."""
    rows = DEFAULT_SAMPLE_POSITIONS / max(1, trajectory.n)
    return max(DEFAULT_SAMPLE_DT, trajectory.makespan / max(1.0, rows))


@dataclass(frozen=True)
class SmoothOutcome:
    """What the smooth acceptance check found for one certified linear candidate: the
    trajectory, its certificate, the waypoints sampled from it (``sample_dt`` s apart at most)
    with their linear certificate, and the integrator's report of tracking it. A field is None
    when the check stopped before it (the verdict's reason says why)."""

    linear: Plan
    trajectory: Trajectory | None = None
    certificate: Certificate | None = None
    waypoints: Plan | None = None
    linear_certificate: Certificate | None = None
    sample_dt: float | None = None
    report: ValidationReport | None = None


def sample_waypoints(
    problem: Problem,
    trajectory: Trajectory,
    max_step: float | None = None,
    deadline: float | None = None,
) -> tuple[Plan, Certificate, float]:
    """Waypoints through ``trajectory`` at every breakpoint and at most ``max_step`` s apart
    (default :func:`default_sample_dt`), the step halved until they certify as a linear plan.

    Rest-to-rest pieces certify at any step (their chords stay on the linear plan's own joint
    path); blends cut corners, and a chord of a piece with |a| <= a_max strays at most
    ``a_max dt**2 / 8`` from it, so they certify once that is inside the blends' margin.
    Returns the plan, its certificate (not ok if no step certified) and the step used."""
    step = default_sample_dt(trajectory) if max_step is None else float(max_step)
    for attempt in range(SAMPLE_HALVINGS + 1):
        waypoints = _pinned(problem, trajectory.sample(trajectory.sample_times(step)))
        cert = certify(problem, waypoints, deadline)
        if cert.ok or attempt == SAMPLE_HALVINGS:
            break
        step /= 2.0
    return waypoints, cert, step


def _pinned(problem: Problem, waypoints: Plan) -> Plan:
    """``waypoints`` whose first and last rows are the starts and goals to the bit (the curve
    ends there to round-off; the contract says ``waypoints[-1]`` equals ``goals``)."""
    positions = np.array(waypoints.positions, dtype=float)
    positions[0] = problem.starts
    positions[-1] = problem.goals
    return replace(waypoints, positions=positions)


def smooth_check(sample_dt: float | None = None) -> AcceptFn:
    """The acceptance check of a smooth request (``PlanOptions.accept``): for each certified
    linear candidate, :func:`planner.smooth.smooth_certified` (the curve and its certificate,
    :func:`planner.smooth.certify_trajectory`), waypoints sampled from it that
    certify as a linear plan (:func:`sample_waypoints`), and the integrator tracking the curve
    (``sim.integrator.simulate_trajectory``). Any failure rejects the candidate, with the reason,
    so ``auto`` goes on; the :class:`SmoothOutcome` is the verdict's report."""

    def check(problem: Problem, plan: Plan, deadline: float | None) -> Verdict:
        from sim.integrator import simulate_trajectory

        trajectory, cert = smooth_certified(problem, plan, deadline=deadline)
        found = SmoothOutcome(plan, trajectory, cert)
        if not cert.ok:
            return Verdict("the smooth plan did not certify: " + "; ".join(cert.violations), found)
        waypoints, linear_cert, step = sample_waypoints(problem, trajectory, sample_dt, deadline)
        found = replace(found, waypoints=waypoints, linear_certificate=linear_cert, sample_dt=step)
        if not linear_cert.ok:
            return Verdict(
                "the waypoints sampled from the smooth plan do not certify as a linear plan: "
                + "; ".join(linear_cert.violations),
                found,
            )
        report = simulate_trajectory(
            problem,
            trajectory,
            deadline=deadline,
            curve_separation=(cert.min_separation, cert.worst_pair),
        )
        found = replace(found, report=report)
        if report.ok:
            return Verdict(report=found)
        if report.timed_out:
            return Verdict(
                "the time limit ran out before the integrator finished tracking the smooth "
                "plan; raise planner.time_limit_s",
                found,
                Status.TIME_LIMIT,
            )
        return Verdict(
            "the integrator rejected the smooth plan: " + "; ".join(report.violations), found
        )

    return check


def _smooth_response(result: TransformationResult, found: SmoothOutcome) -> s.PlanResponse:
    """The ok plan response of an accepted smooth candidate: waypoints sampled from the curve,
    ``trajectory``, the trajectory's ``certificate`` (the waypoints' own linear certificate as
    ``certificate.linear``), the integrator's report of tracking the curve as ``validation``,
    and the smooth makespan (the linear candidate's as ``metrics.linear_makespan``)."""
    assert found.trajectory is not None and found.certificate is not None
    assert found.waypoints is not None and found.linear_certificate is not None
    assert found.report is not None
    trajectory, waypoints = found.trajectory, found.waypoints
    robot = result.problem.robot
    certificate = certificate_fields(found.certificate, robot)
    certificate["linear"] = certificate_fields(found.linear_certificate, robot)
    metrics = json_safe(result.metrics)
    metrics.update(
        makespan=trajectory.makespan,
        linear_makespan=found.linear.makespan,
        path_length_sum=float(waypoints.path_lengths.sum()),
        min_separation=json_safe(found.certificate.min_separation),
    )
    details = json_safe(result.goals.details)
    details["smoothing"] = {
        "pieces": trajectory.pieces,
        "degree": trajectory.degree,
        "sample_dt": found.sample_dt,
    }
    return plan_response(
        result,
        found.report.to_dict(),
        waypoints=waypoints,
        trajectory=trajectory_schema(trajectory),
        certificate=certificate,
        metrics=metrics,
        details=details,
    )


def plan(request: s.TransformRequest) -> s.PlanResponse:
    """The plan response of ``request``: planned, certified and validated, every candidate plan
    once (``auto`` goes on past a plan the check rejects), all within ``planner.time_limit_s``.

    With ``planner.smoothness`` "smooth" (the default) the check is :func:`smooth_check` and an
    ok plan carries its certified, tracked ``trajectory``; with "linear" it is the integrator
    on the waypoint plan (:func:`integrator_check`) and there is no trajectory. A non-ok plan
    is the linear candidate as it was, the smooth check's findings under
    ``details.smoothing``. Raises InvalidInputError for an invalid request."""
    from sim.integrator import simulate_plan

    deadline = time.monotonic() + request.planner.time_limit_s
    smooth = request.planner.smoothness == "smooth"
    accept = smooth_check(request.output.sample_dt) if smooth else integrator_check
    req = request_from_schema(request)
    try:
        result = plan_transformation(req, accept=accept)
    except (InfeasibleError, TimeLimitError, SolverError) as exc:
        return outcome_for(exc)
    linear = result.result.plan
    if linear is None:
        return plan_response(result)
    verdict = result.result.verdict
    found = verdict.report if verdict is not None else None
    if isinstance(found, SmoothOutcome):
        if result.result.status is Status.OK:
            return _smooth_response(result, found)
        out = _rejected_smooth(result, found, deadline)
    else:
        # A plan the check never saw (it failed the certificate): its report still helps.
        report = found or simulate_plan(result.problem, linear, deadline=deadline)
        out = plan_response(result, report.to_dict())
    if out.status != "ok":
        log.info("returning a %s plan: %s", out.status, out.reason)
    return out


def plan_json(job: tuple[s.TransformRequest, float]) -> str:
    """:func:`plan` as the JSON text the service answers, made where it is planned (a pool
    worker), so the service's event loop neither unpickles nor encodes a plan. ``job`` is the
    request and the wall-clock instant (``time.time()``) it was submitted; the wait until now
    is the plan's ``queue_wait_s``."""
    request, submitted = job
    waited = max(0.0, time.time() - submitted)
    outcome = plan(request)
    outcome.queue_wait_s = waited
    return encode(outcome)


def _rejected_smooth(
    result: TransformationResult, found: SmoothOutcome, deadline: float
) -> s.PlanResponse:
    """A candidate the smooth check rejected: the linear plan and its integrator report, and
    what the check found (trajectory certificate, tracking report) in ``details.smoothing``."""
    from sim.integrator import simulate_plan

    assert result.result.plan is not None
    report = simulate_plan(result.problem, result.result.plan, deadline=deadline)
    out = plan_response(result, report.to_dict())
    findings: dict[str, Any] = {}
    if found.certificate is not None:
        findings["certificate"] = found.certificate.to_dict()
    if found.linear_certificate is not None:
        findings["linear_certificate"] = found.linear_certificate.to_dict()
    if found.report is not None:
        findings["validation"] = found.report.to_dict()
    details = dict(out.details)
    details["smoothing"] = json_safe(findings)
    return out.model_copy(update={"details": details})


def plan_line(request: s.TransformRequest) -> s.PlanResponse:
    """:func:`plan` that never raises (batch lines): any exception becomes the response that
    reports it, per the error table."""
    try:
        return plan(request)
    except Exception as exc:  # noqa: BLE001 - one bad line must never stop a batch
        return outcome_for(exc)


def _array(value: Any, field: str, ndim: int) -> FloatArray:
    out = np.asarray(value, dtype=float)
    if out.ndim != ndim:
        want = {1: "(K+1,)", 2: "(N, 2)", 3: "(K+1, N, 2)"}[ndim]
        raise InvalidInputError(field, f"must have shape {want}, got {out.shape}")
    return out


def _ragged(rows: list[list[list[float]]]) -> bool:
    return len({len(row) for row in rows}) > 1


def _checked_problem(request: s.TransformRequest, plan_in: s.PlanInput) -> tuple[Problem, Plan]:
    """The problem a submitted plan is judged against (the request's starts, limits and
    obstacles, the plan's goals) and the plan's waypoints; InvalidInputError names the field
    (``request.*`` or ``plan.*``)."""
    try:
        base = problem_from_request(request)
    except InvalidInputError as exc:
        raise InvalidInputError(f"request.{exc.field}", exc.reason) from None
    if _ragged(plan_in.waypoints):
        raise InvalidInputError("plan.waypoints", "rows of different lengths (the array is ragged)")
    times = _array(plan_in.times, "plan.times", 1)
    waypoints = _array(plan_in.waypoints, "plan.waypoints", 3)
    goals_in = plan_in.goals
    goal_points = waypoints[-1] if goals_in is None else _array(goals_in, "plan.goals", 2)
    if waypoints.shape[1] != base.n:
        raise InvalidInputError(
            "plan.waypoints", f"{waypoints.shape[1]} robots per row, the request has {base.n}"
        )
    if goal_points.shape[0] != base.n:
        raise InvalidInputError(
            "plan.goals", f"{goal_points.shape[0]} goals, the request has {base.n}"
        )
    try:
        problem = Problem.build(base.starts, goal_points, base.robot, base.obstacles)
    except InvalidInputError as exc:
        # The plan's goals stand in for the request's target; any other field is the request's.
        if exc.field.startswith("target"):
            raise InvalidInputError(
                exc.field.replace("target", "plan.goals", 1), exc.reason
            ) from None
        raise InvalidInputError(f"request.{exc.field}", exc.reason) from None
    return problem, Plan(times=times, positions=waypoints)


#: How far (m) a submitted waypoint may lie from its trajectory at its time.
ON_CURVE_TOL = 1e-6


def validate(body: s.ValidateRequest) -> s.ValidationResponse:
    """The integrator's report of ``body.plan`` for ``body.request``, with the exact certificate
    as ``certificate`` (``POST /validate``, ``formation validate``).

    A plan with a ``trajectory`` is judged on the curve: the integrator tracks it
    (``simulate_trajectory``), ``certificate`` is :func:`certify_trajectory`'s, with the
    waypoints' own linear certificate as ``certificate.linear``; waypoints farther than
    :data:`ON_CURVE_TOL` from the curve at their times make the report not ok."""
    from sim.integrator import simulate_plan, simulate_trajectory

    problem, waypoints = _checked_problem(body.request, body.plan)
    if body.plan.trajectory is None:
        report = json_safe(simulate_plan(problem, waypoints).to_dict())
        report["certificate"] = certificate_fields(certify(problem, waypoints), problem.robot)
        return s.ValidationResponse(**report)
    trajectory = trajectory_from_schema(body.plan.trajectory, problem.n)
    report = json_safe(simulate_trajectory(problem, trajectory).to_dict())
    off = np.linalg.norm(trajectory.evaluate(waypoints.times) - waypoints.positions, axis=2)
    if float(off.max()) > ON_CURVE_TOL:
        k, i = (int(x) for x in np.unravel_index(int(np.argmax(off)), off.shape))
        report["ok"] = False
        report["violations"] = [
            *report.get("violations", []),
            f"waypoint {k} of robot {i} is {float(off.max()):.3g} m from the trajectory at "
            f"t = {waypoints.times[k]:.4g} s",
        ]
    certificate = certificate_fields(certify_trajectory(problem, trajectory), problem.robot)
    certificate["linear"] = certificate_fields(certify(problem, waypoints), problem.robot)
    report["certificate"] = certificate
    return s.ValidationResponse(**report)


def export(body: s.ExportRequest) -> s.ExportResponse:
    """The files of ``body.plan``'s trajectory in ``body.format`` (``formation export``,
    ``POST /export``), with a warning when it has more pieces than a Crazyflie holds.

    With ``max_pieces`` a trajectory with more pieces is refitted first
    (:func:`planner.smooth.refit.refit_within`: the plan's certified waypoints simplified,
    certified, smoothed rest to rest and certified again), against ``body.request``'s limits
    and obstacles. Raises InvalidInputError (no trajectory, no request) or InfeasibleError
    (field ``max_pieces``: it cannot fit)."""
    from api.export import EXPORTERS, ExportOptions
    from api.export.crazyswarm import CRAZYFLIE_MAX_PIECES, piece_count_warning
    from planner.smooth.refit import refit_within

    spec = body.plan.trajectory
    if spec is None:
        raise InvalidInputError(
            "plan.trajectory", "missing: only a smooth plan (planner.smoothness 'smooth') exports"
        )
    trajectory = trajectory_from_schema(spec)
    refit = False
    certificate: dict[str, Any] | None = None
    if body.max_pieces is not None and trajectory.pieces > body.max_pieces:
        if body.request is None:
            raise InvalidInputError(
                "request", "required with max_pieces (the limits and obstacles to certify)"
            )
        problem, waypoints = _checked_problem(body.request, body.plan)
        trajectory = refit_within(problem, waypoints, body.max_pieces)
        certificate = certificate_fields(certify_trajectory(problem, trajectory), problem.robot)
        refit = True
    if body.format == "json":
        files = {"trajectory.json": encode(trajectory_schema(trajectory), indent=2) + "\n"}
    else:
        options = ExportOptions(altitude=body.altitude, dt=body.dt)
        files = EXPORTERS[body.format](trajectory, options)
    warnings = []
    if body.format == "crazyswarm":
        limit = CRAZYFLIE_MAX_PIECES if body.max_pieces is None else body.max_pieces
        warning = piece_count_warning(trajectory, min(limit, CRAZYFLIE_MAX_PIECES))
        if warning is not None:
            warnings.append(warning)
    pieces = trajectory.pieces
    if body.format == "crazyswarm":
        from api.export.crazyswarm import at_least_two_pieces

        pieces = at_least_two_pieces(trajectory).pieces
    return s.ExportResponse(
        format=body.format,
        files=files,
        pieces=pieces,
        makespan=trajectory.makespan,
        refit=refit,
        certificate=certificate,
        warnings=warnings,
    )


__all__ = [
    "export",
    "goals",
    "integrator_check",
    "plan",
    "plan_line",
    "sample_waypoints",
    "smooth_check",
    "validate",
]
