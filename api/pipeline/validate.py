"""The check of a plan someone else made (``POST /validate``, ``formation validate``): the
integrator's report and the exact certificate, on the curve when the plan has a trajectory."""

from __future__ import annotations

import numpy as np

from api.contract import schemas as s
from api.contract.convert import certificate_fields, json_safe, trajectory_from_schema
from api.pipeline.submitted import submitted_problem
from planner.certificate import certify
from planner.smooth import certify_trajectory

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

    problem, waypoints = submitted_problem(body.request, body.plan)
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


__all__ = ["ON_CURVE_TOL", "validate"]
