"""The plan response of a smooth request, built from what :func:`api.pipeline.checks.smooth_check`
found: an accepted candidate (:func:`smooth_response`) or one the check rejected
(:func:`rejected_smooth_response`)."""

from __future__ import annotations

from api.contract import schemas as s
from api.contract.convert import (
    certificate_schema,
    details_schema,
    metrics_schema,
    plan_response,
    smoothing_details,
    trajectory_schema,
)
from api.pipeline.checks import SmoothOutcome, linear_report
from planner.transformation import TransformationResult


def smooth_response(result: TransformationResult, found: SmoothOutcome) -> s.PlanResponse:
    """The ok plan response of an accepted smooth candidate: waypoints sampled from the curve,
    ``trajectory``, the trajectory's ``certificate`` (the waypoints' own linear certificate as
    ``certificate.linear``), the integrator's report of tracking the curve as ``validation``,
    and the smooth makespan (the linear candidate's as ``metrics.linear_makespan``)."""
    assert found.trajectory is not None and found.certificate is not None
    assert found.waypoints is not None and found.linear_certificate is not None
    assert found.report is not None
    trajectory, waypoints = found.trajectory, found.waypoints
    robot = result.problem.robot
    metrics = {
        **result.metrics,
        "makespan": trajectory.makespan,
        "linear_makespan": found.linear.makespan,
        "path_length_sum": float(waypoints.path_lengths.sum()),
        "min_separation": found.certificate.min_separation,
    }
    smoothing = smoothing_details(
        robot, pieces=trajectory.pieces, degree=trajectory.degree, sample_dt=found.sample_dt
    )
    return plan_response(
        result,
        found.report,
        waypoints=waypoints,
        trajectory=trajectory_schema(trajectory),
        certificate=certificate_schema(found.certificate, robot, found.linear_certificate),
        metrics=metrics_schema(metrics),
        details=details_schema(result.goals.details, smoothing),
    )


def rejected_smooth_response(
    result: TransformationResult, found: SmoothOutcome, deadline: float
) -> s.PlanResponse:
    """A candidate the smooth check rejected: the linear plan and its integrator report (within
    ``deadline``, ``time.monotonic()`` s), and what the check found (trajectory certificate,
    tracking report) in ``details.smoothing``."""
    assert result.result.plan is not None
    report = linear_report(result.problem, result.result.plan, deadline)
    smoothing = smoothing_details(
        result.problem.robot,
        certificate=found.certificate,
        linear_certificate=found.linear_certificate,
        report=found.report,
    )
    return plan_response(result, report, details=details_schema(result.goals.details, smoothing))


__all__ = ["rejected_smooth_response", "smooth_response"]
