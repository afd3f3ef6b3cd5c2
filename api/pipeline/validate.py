"""The check of a plan someone else made (``POST /validate``, ``formation validate``): the
integrator's report and the exact certificate, on the curve when the plan has a trajectory."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from api.contract import schemas as s
from api.contract.convert import certificate_schema, trajectory_from_schema, validation_response
from api.pipeline.submitted import submitted_problem
from planner.certificate import certify
from planner.problem import Plan
from planner.smooth import certify_trajectory

#: How far (m) a submitted waypoint may lie from its trajectory at its time.
ON_CURVE_TOL = 1e-6


def without_repeats(plan: Plan) -> Plan:
    """``plan`` with each run of identical rows (every robot where it was) cut to the run's first
    and last rows: the same function of time, checked in time proportional to the rows that
    move (100,000 identical rows kept a planning process busy for 60 s)."""
    positions = plan.positions
    if positions.shape[0] <= 2:
        return plan
    same = np.all(positions[1:] == positions[:-1], axis=(1, 2))  # row k+1 equals row k
    # Keep a row unless it repeats the previous one and the next one repeats it.
    drop = np.zeros(positions.shape[0], dtype=bool)
    drop[1:-1] = same[:-1] & same[1:]
    if not drop.any():
        return plan
    keep = ~drop
    return Plan(times=plan.times[keep], positions=positions[keep])


def validate(body: s.ValidateRequest) -> s.ValidationResponse:
    """The integrator's report of ``body.plan`` for ``body.request``, with the exact certificate
    as ``certificate`` (``POST /validate``, ``formation validate``).

    A plan with a ``trajectory`` is judged on the curve: the integrator tracks it
    (``simulate_trajectory``), ``certificate`` is :func:`certify_trajectory`'s, with the
    waypoints' own linear certificate as ``certificate.linear``; waypoints farther than
    :data:`ON_CURVE_TOL` from the curve at their times make the report not ok."""
    from sim.integrator import simulate_plan, simulate_trajectory

    problem, waypoints = submitted_problem(body.request, body.plan)
    robot = problem.robot
    if body.plan.trajectory is None:
        waypoints = without_repeats(waypoints)
        report = simulate_plan(problem, waypoints)
        return validation_response(report, certificate_schema(certify(problem, waypoints), robot))
    trajectory = trajectory_from_schema(body.plan.trajectory, problem.n, dim=problem.dim)
    report = simulate_trajectory(problem, trajectory)
    off = np.linalg.norm(trajectory.evaluate(waypoints.times) - waypoints.positions, axis=2)
    if float(off.max()) > ON_CURVE_TOL:
        k, i = (int(x) for x in np.unravel_index(int(np.argmax(off)), off.shape))
        far = (
            f"waypoint {k} of robot {i} is {float(off.max()):.3g} m from the trajectory at "
            f"t = {waypoints.times[k]:.4g} s"
        )
        report = replace(report, ok=False, violations=(*report.violations, far))
    certificate = certificate_schema(
        certify_trajectory(problem, trajectory), robot, certify(problem, waypoints)
    )
    return validation_response(report, certificate)


__all__ = ["ON_CURVE_TOL", "validate", "without_repeats"]
