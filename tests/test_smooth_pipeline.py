"""Smooth plans through the pipeline (api.pipeline): the bench's five cases are ok with a
trajectory certified on the curve, tracked within 1e-3 R, and waypoints that are samples of it and
certify as a linear plan (checked here independently); ``planner.smoothness`` "linear" is today's
plan; ``output.sample_dt`` resamples; ``/validate``, ``formation validate`` and ``/export``
accept a trajectory (and reject a broken one)."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from collections.abc import Iterator
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from api.contract import schemas as s
from api.contract.convert import (
    parse_model,
    parse_request,
    problem_from_request,
    request_from_schema,
    trajectory_from_schema,
)
from api.pipeline import run
from api.pipeline.validate import validate as validate_plan
from api.service.app import create_app
from api.service.settings import Settings
from bench.smooth_bench import CASES, TRACKING_TOL, R, SmoothCase, with_smoothness
from planner.certificate import certify
from planner.problem import Plan
from planner.smooth import MAX_DEGREE, Trajectory, sampling
from planner.transformation import plan_transformation

ROOT = Path(__file__).resolve().parents[1]
CASE = {case.name: case for case in CASES}


@cache
def planned(
    name: str, smoothness: str = "smooth", sample_dt: float | None = None
) -> s.PlanResponse:
    request = with_smoothness(CASE[name].request, smoothness)
    if sample_dt is not None:
        request = {**request, "output": {"sample_dt": sample_dt}}
    return run.plan(parse_request(request))


def trajectory_of(plan: s.PlanResponse) -> Trajectory:
    assert plan.trajectory is not None
    return trajectory_from_schema(plan.trajectory)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_every_case_is_ok_with_a_certified_tracked_trajectory(case: SmoothCase) -> None:
    plan = planned(case.name)
    assert plan.status == "ok", plan.reason
    assert plan.trajectory is not None
    spec = plan.trajectory
    assert spec.basis == "monomial" and spec.time_origin == 0.0 and spec.degree <= MAX_DEGREE
    traj = trajectory_of(plan)
    assert traj.n == case.n
    # The trajectory's own certificate and the integrator's report of tracking it.
    assert plan.certificate is not None and plan.certificate.ok is True
    assert plan.validation is not None and plan.validation.ok is True
    assert plan.validation.tracking_error < TRACKING_TOL * R
    assert plan.metrics.makespan == pytest.approx(traj.makespan)
    assert plan.metrics.linear_makespan is not None
    # C1 at every joint, checked here.
    edges = traj.times[1:-1]
    before, after = edges - 1e-12, edges
    for order in (0, 1):
        f = traj.evaluate if order == 0 else traj.velocity
        gap = np.abs(f(np.nextafter(edges, -np.inf)) - f(after)).max() if edges.size else 0.0
        assert gap < 1e-6, (order, gap)
    assert before.shape == after.shape
    # Waypoints: samples of the curve at `times`, every breakpoint among them, certified as a
    # linear plan by the certificate itself (and reported so under certificate.linear).
    times = np.asarray(plan.times)
    waypoints = np.asarray(plan.waypoints)
    np.testing.assert_allclose(waypoints, traj.evaluate(times), atol=1e-12)
    assert np.isin(np.round(traj.times, 9), np.round(times, 9)).all()
    problem = problem_from_request(parse_request(case.request))
    assert certify(problem, Plan(times, waypoints)).ok
    assert plan.certificate.linear.ok is True


@pytest.mark.parametrize("smoothness", ["smooth", "linear"])
@pytest.mark.parametrize("name", list(CASE))
def test_a_plan_response_is_valid_against_its_own_model(name: str, smoothness: str) -> None:
    """Responses are constructed without re-validation; the JSON they encode to still parses
    as the contract's PlanResponse, field for field."""
    plan = planned(name, smoothness)
    text = plan.model_dump_json()
    again = s.PlanResponse.model_validate_json(text)
    assert again.model_dump_json() == text


def test_linear_smoothness_is_todays_plan() -> None:
    name = "macroscopic_to_line"
    plan = planned(name, "linear")
    assert plan.status == "ok" and plan.trajectory is None
    written = json.loads(plan.model_dump_json())
    assert "linear" not in written["certificate"]
    assert "linear_makespan" not in written["metrics"]
    request = parse_request(with_smoothness(CASE[name].request, "linear"))
    today = plan_transformation(request_from_schema(request)).result.plan
    assert today is not None
    np.testing.assert_allclose(plan.times or [], today.times)
    np.testing.assert_allclose(plan.waypoints or [], today.positions)
    assert plan.metrics.makespan == pytest.approx(today.makespan)
    # The smooth plan starts from that same linear candidate.
    smooth = planned(name)
    assert smooth.metrics.linear_makespan == pytest.approx(today.makespan)


def test_sample_dt_resamples_the_curve() -> None:
    name = "antipodal_swap"
    coarse, fine = planned(name), planned(name, sample_dt=0.01)
    assert coarse.trajectory == fine.trajectory
    traj = trajectory_of(fine)
    times = np.asarray(fine.times)
    assert len(times) > len(coarse.times or [])
    assert np.diff(times).max() <= 0.01 + 1e-12
    assert fine.details.smoothing is not None and fine.details.smoothing.sample_dt is not None
    assert fine.details.smoothing.sample_dt <= 0.01
    assert np.isin(np.round(traj.times, 9), np.round(times, 9)).all()
    np.testing.assert_allclose(np.asarray(fine.waypoints), traj.evaluate(times), atol=1e-12)
    assert fine.certificate is not None and fine.certificate.linear.ok is True


def test_the_default_sample_step_keeps_a_large_plans_waypoints_bounded() -> None:
    """2,000 robots for over a minute: the default step grows so that about
    DEFAULT_SAMPLE_POSITIONS positions are sampled (plus the breakpoints), and they certify."""
    from planner.problem import Problem, RobotLimits
    from planner.smooth import rest_to_rest_plan

    side = np.arange(50) * 0.5
    starts = np.stack(np.meshgrid(side, side[:40]), axis=2).reshape(-1, 2)
    goals = starts + [40.0, 0.0]
    problem = Problem.build(starts, goals, RobotLimits(0.1, 1.0, 2.0))
    traj = rest_to_rest_plan(problem, Plan(np.array([0.0, 80.0]), np.stack([starts, goals])))
    waypoints, cert, step = sampling.sample_waypoints(problem, traj)
    assert cert.ok, cert.violations
    assert step == pytest.approx(traj.makespan * problem.n / sampling.DEFAULT_SAMPLE_POSITIONS)
    rows = len(waypoints.times)
    assert rows * problem.n <= sampling.DEFAULT_SAMPLE_POSITIONS + (traj.pieces + 2) * problem.n
    assert sampling.default_sample_dt(traj) > sampling.DEFAULT_SAMPLE_DT


def test_sample_dt_is_bounded() -> None:
    request = {**CASE["antipodal_swap"].request, "output": {"sample_dt": 0.0}}
    with pytest.raises(Exception, match="output.sample_dt"):
        parse_request(request)


# --- /validate, formation validate, /export --------------------------------------------------


def plan_fields(plan: s.PlanResponse) -> dict[str, Any]:
    doc = json.loads(plan.model_dump_json())
    return {k: doc[k] for k in ("times", "waypoints", "goals", "trajectory")}


def broken(fields: dict[str, Any]) -> dict[str, Any]:
    """Twice as fast: every limit doubled, and the waypoints no longer on the curve."""
    out = copy.deepcopy(fields)
    traj = out["trajectory"]
    traj["durations"] = [d / 2 for d in traj["durations"]]
    traj["coefficients"] = [
        [[[c * 2**k for k, c in enumerate(axis)] for axis in robot] for robot in piece]
        for piece in traj["coefficients"]
    ]
    return out


def validate(name: str, fields: dict[str, Any]) -> s.ValidationResponse:
    body = {"request": CASE[name].request, "plan": fields}
    return validate_plan(parse_model(body, s.ValidateRequest))


def test_validate_judges_the_trajectory() -> None:
    name = "corridor_polygon"
    fields = plan_fields(planned(name))
    report = validate(name, fields)
    assert report.ok and report.certificate.ok and report.certificate.linear.ok
    bad = validate(name, broken(fields))
    assert bad.certificate.ok is False
    assert any("speed" in v for v in bad.certificate.violations)
    assert not bad.ok and any("from the trajectory" in v for v in bad.violations)
    # Without the trajectory, today's check of the waypoints.
    linear = validate(name, {k: fields[k] for k in ("times", "waypoints", "goals")})
    assert linear.ok and linear.certificate.ok and linear.certificate.linear is None
    assert "linear" not in json.loads(linear.model_dump_json())["certificate"]


def test_validate_names_a_trajectory_of_the_wrong_size() -> None:
    name = "corridor_polygon"
    fields = plan_fields(planned(name))
    fields["trajectory"]["coefficients"] = [p[:-1] for p in fields["trajectory"]["coefficients"]]
    with pytest.raises(Exception) as info:
        validate(name, fields)
    assert getattr(info.value, "field", "") == "plan.trajectory.coefficients"


def test_formation_validate_accepts_a_trajectory(tmp_path: Path) -> None:
    name = "corridor_polygon"
    request = tmp_path / "request.json"
    request.write_text(json.dumps(CASE[name].request))
    plan = tmp_path / "plan.json"
    plan.write_text(planned(name).model_dump_json())
    done = subprocess.run(
        [sys.executable, "-m", "api.cli", "validate", str(request), str(plan)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "linear" in json.loads(done.stdout)["certificate"]
    plan.write_text(json.dumps(broken(plan_fields(planned(name)))))
    done = subprocess.run(
        [sys.executable, "-m", "api.cli", "validate", str(request), str(plan)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 1, done.stderr
    assert json.loads(done.stdout)["certificate"]["ok"] is False


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    settings = Settings(pool_size=1, max_robots=1000, max_time_limit_s=60)
    with TestClient(create_app(settings)) as c:
        yield c


def test_http_transform_validate_and_export(client: TestClient) -> None:
    name = "corridor_polygon"
    plan = client.post("/transform", json=CASE[name].request).json()
    assert plan["status"] == "ok", plan["reason"]
    assert set(plan["trajectory"]) == {
        "basis",
        "degree",
        "time_origin",
        "durations",
        "coefficients",
    }
    fields = {k: plan[k] for k in ("times", "waypoints", "goals", "trajectory")}
    report = client.post("/validate", json={"request": CASE[name].request, "plan": fields})
    assert report.status_code == 200, report.text
    assert report.json()["ok"] and report.json()["certificate"]["ok"]
    bad = client.post("/validate", json={"request": CASE[name].request, "plan": broken(fields)})
    assert bad.status_code == 200 and bad.json()["certificate"]["ok"] is False
    out = client.post("/export", json={"plan": fields, "format": "crazyswarm", "altitude": 0.8})
    assert out.status_code == 200, out.text
    body = out.json()
    # The optimised curve fits a Crazyflie (31 pieces); the blends, kept when the optimiser
    # finds nothing in its time, may not: then a warning, and a refit within 31.
    too_many = len(plan["trajectory"]["durations"]) > 31
    assert len(body["files"]) == 6 and bool(body["warnings"]) == too_many
    fitted = client.post(
        "/export", json={"plan": fields, "max_pieces": 31, "request": CASE[name].request}
    ).json()
    assert fitted["refit"] == too_many and fitted["pieces"] <= 31 and fitted["certificate"]["ok"]
    impossible = client.post(
        "/export", json={"plan": fields, "max_pieces": 1, "request": CASE[name].request}
    )
    assert impossible.status_code == 422
    assert impossible.json()["errors"][0]["field"] == "max_pieces"
    linear = {k: plan[k] for k in ("times", "waypoints", "goals")}
    missing = client.post("/export", json={"plan": linear})
    assert missing.status_code == 422
    assert missing.json()["errors"][0]["field"] == "plan.trajectory"
