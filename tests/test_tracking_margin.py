"""The tracking error bound of linear plans (planner/tracking_margin.py, docs/model.md section 7.4)
and the linear planners that plan with it: their certified plans also validate."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest

import planner.trajectory.scp as scp
from api.contract.schemas import TransformRequest
from api.pipeline import run
from bench.quality_bench import exchange
from planner.problem import Obstacle, Plan, Problem, RobotLimits, Status
from planner.tracking_margin import KD, KP, check_tracking, tracking_error
from planner.trajectory.options import PlanOptions
from sim.integrator import simulate_plan
from tests.stepping_reference import simulate_stepping

warnings.filterwarnings("ignore", message="OSQP exited")

ROBOT = RobotLimits(0.1, 1.0, 2.0)


def _exchange(n: int) -> Problem:
    raw = exchange(n)
    return Problem.build(raw["start"]["points"], raw["target"]["points"], ROBOT)


def _swerve() -> tuple[Problem, Plan]:
    """Two robots passing each other, each swerving at a middle waypoint (velocity jumps)."""
    starts = np.array([[-1.0, 0.0], [1.0, 0.3]])
    goals = np.array([[1.0, 0.0], [-1.0, 0.3]])
    middle = np.array([[0.0, -0.02], [0.0, 0.25]])
    plan = Plan(np.array([0.0, 2.0, 4.0]), np.stack([starts, middle, goals]))
    return Problem.build(starts, goals, ROBOT), plan


def test_the_error_is_the_integrators():
    # The same closed loop, computed two ways: the grid's largest error bounds the
    # integrator's exact samples from above, and barely.
    problem, plan = _swerve()
    ours = tracking_error(plan, ROBOT.radius)
    report = simulate_plan(problem, plan)
    assert ours.command < ROBOT.max_accel  # the law is linear on this plan
    assert report.tracking_error <= ours.largest <= report.tracking_error * 1.01 + 1e-5


def test_tracked_separation_bound_is_below_the_stepped_motion():
    problem, plan = _swerve()
    found = check_tracking(problem, plan)
    # The fine stepping of the same law: its tracked pair distance is (up to its step) the true
    # one, so the bound is below it, and close.
    stepped = simulate_stepping(problem, plan, dt=2e-4)
    assert found.ok
    assert stepped.min_separation - 1e-3 < found.min_separation <= stepped.min_separation + 1e-5


def test_the_error_is_at_most_the_kernel_bound_and_meets_it_on_a_slow_ramp():
    # e is w = v_ff - r' filtered by the positive kernel (1 + w0 t) exp(-w0 t) of integral
    # 2 / w0, so |e| <= (2 / w0) sup|w|. One slow segment from rest: w starts at -v and
    # ramps back to 0 over half the segment, so the error nearly reaches the bound.
    w0 = math.sqrt(KP)
    assert KD * KD == pytest.approx(4.0 * KP)
    v = 0.1
    starts, goals = np.array([[0.0, 0.0], [0.0, 1.0]]), np.array([[4.0, 0.0], [4.0, 1.0]])
    plan = Plan(np.array([0.0, 40.0]), np.stack([starts, goals]))
    largest = tracking_error(plan, ROBOT.radius).largest
    bound = 2.0 / w0 * v
    assert 0.9 * bound < largest <= bound


def test_a_single_turn_between_long_segments_costs_about_a_fifth_of_the_jump():
    # 0.4 |dv| / 2 with equal segments (w0 = 5): the sawtooth w has amplitude |dv| / 2.
    t = np.array([0.0, 20.0, 40.0, 60.0])
    robot = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [6.0, 0.0]])
    turn = np.array([[0.0, 2.0], [2.0, 2.0], [4.0, 4.0], [6.0, 4.0]])  # dv = 0.1 at t = 20, 40
    plan = Plan(t, np.stack([robot, turn], axis=1))
    tracked = tracking_error(plan, ROBOT.radius)
    g0, g1 = np.searchsorted(tracked.times, [15.0, 45.0])
    around = np.linalg.norm(tracked.error[g0:g1, 1], axis=1).max()
    dv = 0.1  # |(0.1, 0.1) - (0.1, 0)|; the start's jump (0.1 at t = 0) has died out by 15 s
    assert 0.9 * 0.2 * dv < around <= 0.2 * dv * (1 + 1e-6) + 1e-6


def test_scp_exchange_of_20_validates():
    # On main the plan SCP certified here was not_validated: tracked robots 0.1944 m apart.
    problem = _exchange(20)
    result = scp.plan_scp(problem, PlanOptions(time_limit_s=20.0).with_deadline())
    assert result.status is Status.OK and result.plan is not None
    report = simulate_plan(problem, result.plan)
    assert report.ok, report.violations
    assert "tracking_unproven" not in result.extra
    assert result.extra["tracked_separation_bound"] >= 2.0 * ROBOT.radius
    assert 0.0 < result.extra["tracking_margin"] < ROBOT.radius
    assert report.min_separation >= 2.0 * ROBOT.radius


def test_scp_answers_the_first_certified_plan_with_why_when_the_bound_never_proves_one(
    monkeypatch: pytest.MonkeyPatch,
):
    problem = _exchange(10)
    real = scp.check_tracking

    def never(problem: Problem, plan: Plan, tracked: object = None):  # the bound, never ok
        return replace(real(problem, plan), reason="tracked robots may come too close (test)")

    monkeypatch.setattr(scp, "check_tracking", never)
    result = scp.plan_scp(problem, PlanOptions(time_limit_s=20.0).with_deadline())
    assert result.status is Status.OK and result.plan is not None
    assert result.extra["tracking_unproven"] == "tracked robots may come too close (test)"


def test_tracked_clearance_bound_is_below_the_stepped_motion():
    problem, plan = _swerve()
    box = Obstacle.from_points([[-0.5, -0.6], [0.5, -0.6], [0.5, -0.2], [-0.5, -0.2]])
    problem = Problem.build(problem.starts, problem.goals, ROBOT, (box,))
    found = check_tracking(problem, plan)
    stepped = simulate_stepping(problem, plan, dt=2e-4)
    assert found.ok
    assert stepped.min_clearance - 1e-3 < found.min_clearance <= stepped.min_clearance + 1e-5


def _linear_request(n: int) -> TransformRequest:
    body = exchange(n)
    body["planner"]["smoothness"] = "linear"
    return TransformRequest.model_validate(body)


def test_the_answer_reports_the_margin():
    response = run.plan(_linear_request(20))
    assert response.status == "ok" and response.solver is not None
    assert response.solver.method == "scp"
    assert response.details.tracking_margin is not None
    assert 0.0 < response.details.tracking_margin < ROBOT.radius
    assert not response.warnings


def test_an_unproven_plan_is_answered_with_a_warning_that_says_why(
    monkeypatch: pytest.MonkeyPatch,
):
    real = scp.check_tracking

    def never(problem: Problem, plan: Plan, tracked: object = None):  # the bound, never ok
        return replace(real(problem, plan), reason="tracked robots may come too close (test)")

    monkeypatch.setattr(scp, "check_tracking", never)
    response = run.plan(_linear_request(10))
    assert response.status == "ok"  # the integrator still accepts it
    assert any(
        "does not prove" in w and "tracked robots may come too close (test)" in w
        for w in response.warnings
    )
