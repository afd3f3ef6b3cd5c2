"""The plan response of a smooth request, built from what :func:`api.pipeline.checks.smooth_check`
found: an accepted candidate (:func:`smooth_response`) or one the check rejected
(:func:`rejected_smooth_response`)."""

from __future__ import annotations

from typing import Any

from api.contract import schemas as s
from api.contract.convert import (
    certificate_fields,
    json_safe,
    plan_response,
    trajectory_schema,
)
from api.pipeline.checks import SmoothOutcome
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


def rejected_smooth_response(
    result: TransformationResult, found: SmoothOutcome, deadline: float
) -> s.PlanResponse:
    """A candidate the smooth check rejected: the linear plan and its integrator report (within
    ``deadline``, ``time.monotonic()`` s), and what the check found (trajectory certificate,
    tracking report) in ``details.smoothing``."""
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


__all__ = ["rejected_smooth_response", "smooth_response"]
