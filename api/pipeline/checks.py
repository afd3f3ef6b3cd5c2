"""The acceptance checks a planned candidate must pass before it is an ``ok`` plan
(``PlanOptions.accept``): the closed-loop integrator on the waypoint plan
(:func:`integrator_check`, ``planner.smoothness`` "linear"), or the smooth check
(:func:`smooth_check`, "smooth", the default): smooth it, certify the curve, sample waypoints
that certify as a linear plan, track the curve.

A check that rejects a candidate says why in its :class:`~planner.trajectory.options.Verdict`, so
``auto`` goes on to the next method; what it found is the verdict's ``report``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from api.pipeline.answer_size import check_sample_dt, max_answer_positions
from planner.certificate import Certificate
from planner.problem import Plan, Problem, Status
from planner.smooth import Trajectory, smooth_certified
from planner.smooth.sampling import sample_waypoints
from planner.trajectory.options import AcceptFn, Verdict

if TYPE_CHECKING:
    from sim.integrator import ValidationReport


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


def linear_report(problem: Problem, plan: Plan, deadline: float | None) -> ValidationReport | None:
    """The integrator's report of a linear candidate an answer shows without having accepted it
    (a rejected or uncertified one)."""
    from sim.integrator import simulate_plan

    return simulate_plan(problem, plan, deadline=deadline)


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


def smooth_check(sample_dt: float | None = None, c2: bool = False) -> AcceptFn:
    """The acceptance check of a smooth request (``PlanOptions.accept``): for each certified
    linear candidate, :func:`planner.smooth.smooth_certified` (the curve and its certificate,
    :func:`planner.smooth.certify_trajectory`), waypoints sampled from it that
    certify as a linear plan (:func:`planner.smooth.sampling.sample_waypoints`), and the
    integrator tracking the curve (``sim.integrator.simulate_trajectory``); with ``c2``
    (``planner.smoothness`` "c2") the curve is C2 (the optimiser's, or rest-to-rest at every
    waypoint, whichever is shorter). Any failure rejects
    the candidate, with the reason, so ``auto`` goes on; the :class:`SmoothOutcome` is the
    verdict's report."""

    def check(problem: Problem, plan: Plan, deadline: float | None) -> Verdict:
        from sim.integrator import simulate_trajectory

        trajectory, cert = smooth_certified(problem, plan, deadline=deadline, c2=c2)
        found = SmoothOutcome(plan, trajectory, cert)
        if not cert.ok:
            return Verdict("the smooth plan did not certify: " + "; ".join(cert.violations), found)
        check_sample_dt(trajectory, sample_dt)  # the answer's size, before it is sampled
        waypoints, linear_cert, step = sample_waypoints(
            problem, trajectory, sample_dt, deadline, max_answer_positions()
        )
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


__all__ = ["SmoothOutcome", "integrator_check", "linear_report", "smooth_check"]
