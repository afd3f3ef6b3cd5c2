"""Flying plans on rotorpy's Crazyflie (sim.flight, ``formation fly``, ``POST /fly``): a short
2-robot plan flies ok and its report says what the vehicles did (checked against the flown
tracks' own numbers); a plan whose robots pass closer than 2R is not ok and names the pair; the
margin recommended is the one the report states; without rotorpy the product says how to get
it."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from functools import cache
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from api.contract import schemas as s
from api.contract.convert import parse_model, parse_request, trajectory_from_schema
from api.pipeline import run
from formation_client import Client
from planner.errors import InvalidInputError
from planner.problem import Obstacle, Problem, RobotLimits
from planner.smooth import Trajectory
from tests.servers import ROOT, running_server

pytest.importorskip("rotorpy")

from api.pipeline.fly import fly_plan  # noqa: E402
from sim.flight import GOAL_TOL, fly, recommended_margin  # noqa: E402
from sim.flight.fly import fly_vehicle  # noqa: E402
from sim.flight.report import covering_margin  # noqa: E402

R = 0.1
#: Two robots side by side, 1 m forward: a plan of about 2 s (kept short: tests fly it).
REQUEST: dict[str, Any] = {
    "start": {"points": [[0.0, 0.0], [0.6, 0.0]]},
    "target": {"points": [[0.0, 1.0], [0.6, 1.0]]},
    "robot": {"radius": R, "max_speed": 1.0, "max_accel": 2.0},
    "planner": {"assignment": "keep"},
}


@cache
def planned() -> s.PlanResponse:
    plan = run.plan(parse_request(REQUEST))
    assert plan.status == "ok" and plan.trajectory is not None
    return plan


def plan_fields(plan: s.PlanResponse) -> dict[str, Any]:
    assert plan.trajectory is not None
    return {
        "times": plan.times,
        "waypoints": plan.waypoints,
        "goals": plan.goals,
        "trajectory": plan.trajectory.model_dump(),
    }


def problem_of(plan: s.PlanResponse) -> Problem:
    robot = RobotLimits(R, 1.0, 2.0)
    return Problem.build(np.asarray(plan.waypoints)[0], np.asarray(plan.goals), robot)


def quintic(start: list[float], goal: list[float], duration: float) -> np.ndarray:
    """Coefficients (2, 6) of a rest-to-rest quintic from ``start`` to ``goal``."""
    a, b = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    d = b - a
    c = np.zeros((2, 6))
    c[:, 0] = a
    c[:, 3], c[:, 4], c[:, 5] = 10 * d / duration**3, -15 * d / duration**4, 6 * d / duration**5
    return c


def test_a_short_plan_flies_ok_and_the_report_is_the_tracks_own() -> None:
    plan = planned()
    problem, trajectory = problem_of(plan), trajectory_from_schema(plan.trajectory)  # type: ignore[arg-type]
    report = fly(problem, trajectory, "crazyflie", workers=2)
    assert report.ok, report.violations
    assert report.vehicle == "crazyflie" and report.altitude == 1.0 and report.height is None
    assert report.flown_s == pytest.approx(trajectory.makespan + 2.0, abs=0.011)
    # The swarm numbers are the per-robot ones; every vehicle settles at its goal.
    assert report.max_tracking_error == max(r.max_tracking_error for r in report.per_robot)
    assert 0.0 < report.max_tracking_error < 0.2
    assert all(r.final_tracking_error < GOAL_TOL for r in report.per_robot)
    assert all(0.0 < r.max_tilt_deg < 45.0 for r in report.per_robot)
    assert all(0.0 <= r.saturated_fraction <= 1.0 for r in report.per_robot)
    assert report.min_separation >= 2 * R and report.separation_pair == (0, 1)
    assert report.recommended_margin == recommended_margin(report.max_tracking_error)
    assert report.compute_cpu_s > 0.0
    assert report.recommended_margin >= 1.25 * report.max_tracking_error + 0.01 - 1e-12
    # Flying robot 0 alone (one process) gives the same track: vehicles do not interact.
    times = np.arange(0, int(round(report.flown_s / report.dt)) + 1) * report.dt
    alone = Trajectory(trajectory.durations, trajectory.coefficients[:, :1])
    positions, tilt, _ = fly_vehicle("crazyflie", alone, times, 1.0)
    ref = np.concatenate([alone.evaluate(times)[:, 0], np.ones((times.size, 1))], axis=1)
    assert np.linalg.norm(positions - ref, axis=1).max() == pytest.approx(
        report.per_robot[0].max_tracking_error, rel=1e-9
    )
    assert math.degrees(tilt.max()) == pytest.approx(report.per_robot[0].max_tilt_deg, rel=1e-9)


def test_robots_passing_closer_than_2r_are_not_ok_and_the_pair_and_time_are_named() -> None:
    # Robot 0 flies 1 m past robot 1, which hovers 0.19 m (< 2R) beside the middle of its path.
    c = np.stack([quintic([0.0, 0.0], [1.0, 0.0], 2.0), quintic([0.5, 0.19], [0.5, 0.19], 2.0)])
    trajectory = Trajectory(np.array([2.0]), c[None])
    robot = RobotLimits(R, 1, 2)
    problem = Problem.build([[0.0, 0.0], [0.5, 0.19]], [[1.0, 0.0], [0.5, 0.19]], robot)
    report = fly(problem, trajectory, settle_s=0.5)
    assert not report.ok
    assert report.separation_pair == (0, 1) and report.min_separation < 2 * R
    assert 0.5 < report.separation_time < 2.0
    assert any("vehicles 0 and 1" in v for v in report.violations)


def test_an_obstacle_closer_than_r_to_a_flown_vehicle_is_not_ok() -> None:
    plan = planned()
    wall = [[0.15, 0.4], [0.45, 0.4], [0.45, 0.6], [0.15, 0.6]]  # 0.15 m from robot 0's lane
    base = problem_of(plan)
    problem = Problem.build(base.starts, base.goals, base.robot, (Obstacle.from_points(wall),))
    report = fly(problem, trajectory_from_schema(plan.trajectory))  # type: ignore[arg-type]
    assert report.min_clearance == pytest.approx(0.15, abs=0.05)
    assert report.ok  # 0.15 m > R
    tight = [[0.05, 0.4], [0.45, 0.4], [0.45, 0.6], [0.05, 0.6]]  # 0.05 m: closer than R
    problem = Problem.build(base.starts, base.goals, base.robot, (Obstacle.from_points(tight),))
    report = fly(problem, trajectory_from_schema(plan.trajectory))  # type: ignore[arg-type]
    assert not report.ok and any("obstacle" in v for v in report.violations)


def test_bad_arguments_name_their_field() -> None:
    plan = planned()
    problem, trajectory = problem_of(plan), trajectory_from_schema(plan.trajectory)  # type: ignore[arg-type]
    cases: list[tuple[dict[str, Any], str]] = [
        ({"vehicle": "blimp"}, "vehicle"),
        ({"altitude": -1.0}, "altitude"),
        ({"altitude": 0.0}, "altitude"),
        ({"dt": 0.0}, "dt"),
    ]
    for kwargs, field in cases:
        with pytest.raises(InvalidInputError) as err:
            fly(problem, trajectory, **kwargs)
        assert err.value.field == field


def formation(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "api.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env=env,
    )


def test_formation_fly_writes_the_report_prints_a_table_and_exits_0(tmp_path: Path) -> None:
    plan_path, req_path, out = tmp_path / "plan.json", tmp_path / "req.json", tmp_path / "r.json"
    plan_path.write_text(planned().model_dump_json())
    req_path.write_text(json.dumps(REQUEST))
    done = formation("fly", str(plan_path), "--request", str(req_path), "--out", str(out))
    assert done.returncode == 0, done.stderr
    report = json.loads(out.read_text())
    assert report["ok"] and report["vehicle"] == "crazyflie" and len(report["per_robot"]) == 2
    assert "recommended robot.margin" in done.stderr and "max err" in done.stderr
    # Without --request the plan's certificate gives R; the report goes to stdout.
    done = formation("fly", str(plan_path), "--workers", "1")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["radius"] == R


def test_formation_fly_of_a_plan_that_collides_exits_1(tmp_path: Path) -> None:
    c = np.stack([quintic([0.0, 0.0], [1.0, 0.0], 1.5), quintic([0.5, 0.19], [0.5, 0.19], 1.5)])
    spec = {
        "degree": 5,
        "durations": [1.5],
        "coefficients": c[None].tolist(),
    }
    plan = {"times": [0.0, 1.5], "waypoints": [[[0, 0], [0.5, 0.19]], [[1, 0], [0.5, 0.19]]]}
    plan_path = tmp_path / "plan.json"
    plan_path.write_text(json.dumps({**plan, "trajectory": spec, "certificate": {"radius": R}}))
    done = formation("fly", str(plan_path), "--out", str(tmp_path / "r.json"))
    assert done.returncode == 1, done.stderr
    assert "NOT ok" in done.stderr and "vehicles 0 and 1" in done.stderr


def test_without_rotorpy_fly_says_how_to_install_it(tmp_path: Path) -> None:
    plan_path = tmp_path / "plan.json"
    plan_path.write_text(planned().model_dump_json())
    blocker = tmp_path / "block"
    blocker.mkdir()
    # A sitecustomize that makes `import rotorpy` fail, as on an install without the extra.
    (blocker / "sitecustomize.py").write_text("import sys\nsys.modules['rotorpy'] = None\n")
    env = {**os.environ, "PYTHONPATH": f"{blocker}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    done = formation("fly", str(plan_path), env=env)
    assert done.returncode == 2
    assert "pip install -e '.[flight]'" in done.stderr


def test_post_fly_flies_one_plan_in_the_pool_and_refuses_past_the_time_limit() -> None:
    body = {"plan": plan_fields(planned()), "request": REQUEST}
    with running_server(pool_size="1") as url:
        out = httpx.post(url + "/fly", json=body, timeout=120)
        assert out.status_code == 200, out.text
        report = out.json()
        assert report["ok"] and report["separation_pair"] == [0, 1]
        assert report["recommended_margin"] >= 1.25 * report["max_tracking_error"] + 0.01 - 1e-9
        missing = httpx.post(url + "/fly", json={"plan": plan_fields(planned())}, timeout=60)
        assert missing.status_code == 422 and "request" in missing.text
        with Client(url, timeout=120) as client:  # the plan exactly as /transform answered it
            plan = client.transform(REQUEST)
            flown = client.fly(plan, REQUEST)
            assert flown["ok"] and flown["vehicle"] == "crazyflie"
            files = client.export(plan, takeoff=0.3, land=True, request=REQUEST)["files"]
            assert sorted(files) == ["robot_000.csv", "robot_001.csv"]
    with running_server(pool_size="1", validate_time_limit_s="0.2") as url:
        out = httpx.post(url + "/fly", json=body, timeout=120)
        assert out.status_code == 413 and "FORMATION_VALIDATE_TIME_LIMIT_S" in out.text


def test_fly_request_parses_the_contract() -> None:
    body = parse_model({"plan": plan_fields(planned()), "radius": R}, s.FlyRequest)
    assert body.vehicle == "crazyflie" and body.altitude is None  # a planar plan's: 1 m
    with pytest.raises(InvalidInputError) as err:
        parse_model({"plan": plan_fields(planned()), "altitude": -1}, s.FlyRequest)
    assert err.value.field == "altitude"


#: A Crazyflie's ellipsoid (0.12 m radius, 0.3 m vertical semi-axis): a 1 m head-on swap 1 m up,
#: planned by nlp, whose robots pass above and below each other (auto's scp passes aside).
R3, H3 = 0.12, 0.3
SWAP3D: dict[str, Any] = {
    "start": {"points": [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]},
    "target": {"points": [[1.0, 0.0, 1.0], [0.0, 0.0, 1.0]]},
    "robot": {"radius": R3, "height": H3, "max_speed": 1.0, "max_accel": 2.0},
    "planner": {"assignment": "keep", "method": "nlp"},
}


@cache
def planned_3d() -> s.PlanResponse:
    plan = run.plan(parse_request(SWAP3D))
    assert plan.status == "ok" and plan.trajectory is not None
    return plan


def ellipsoid_distance(d: np.ndarray) -> np.ndarray:
    """2R times the square root of the ellipsoid test's left side, written out: >= 2R apart."""
    horizontal = (d[..., 0] ** 2 + d[..., 1] ** 2) / (2 * R3) ** 2
    return 2 * R3 * np.sqrt(horizontal + d[..., 2] ** 2 / (2 * H3) ** 2)


def test_a_3d_swap_flies_its_own_z_and_passes_above_and_below_in_the_metric() -> None:
    body = parse_model({"plan": plan_fields(planned_3d()), "request": SWAP3D}, s.FlyRequest)
    report = fly_plan(body, workers=2)
    assert report.ok, report.violations
    assert report.altitude is None and report.height == H3 and report.radius == R3
    assert report.min_separation >= 2 * R3
    assert all(r.final_tracking_error < GOAL_TOL for r in report.per_robot)
    assert report.recommended_margin == recommended_margin(report.max_tracking_error, R3, H3)
    # The vehicles, flown again one by one on the plan's own z: one passes above, one below,
    # they meet head-on (horizontally at the same place), and the report's separation is the
    # ellipsoid metric of their tracks.
    trajectory = trajectory_from_schema(planned_3d().trajectory)  # type: ignore[arg-type]
    times = np.arange(0, int(round(report.flown_s / report.dt)) + 1) * report.dt
    tracks = []
    for i in range(2):
        alone = Trajectory(trajectory.durations, trajectory.coefficients[:, i : i + 1])
        positions, _, _ = fly_vehicle("crazyflie", alone, times, None)
        assert np.linalg.norm(positions[0] - SWAP3D["start"]["points"][i]) < 1e-9
        tracks.append(positions)
    a, b = tracks
    assert max(a[:, 2].max(), b[:, 2].max()) > 1.0 + H3 / 2
    assert min(a[:, 2].min(), b[:, 2].min()) < 1.0 - H3 / 2
    assert np.linalg.norm(a[:, :2] - b[:, :2], axis=1).min() < 2 * R3  # closer than 2R flat
    assert ellipsoid_distance(a - b).min() == pytest.approx(report.min_separation, rel=1e-9)


def test_a_3d_plan_refuses_an_altitude_and_needs_its_request(tmp_path: Path) -> None:
    fields = plan_fields(planned_3d())
    body = parse_model({"plan": fields, "request": SWAP3D, "altitude": 1.0}, s.FlyRequest)
    with pytest.raises(InvalidInputError) as err:
        fly_plan(body)
    assert err.value.field == "altitude" and "planar" in err.value.reason
    without = parse_model({"plan": fields, "radius": R3}, s.FlyRequest)
    with pytest.raises(InvalidInputError) as err:
        fly_plan(without)
    assert err.value.field == "request" and "robot.height" in err.value.reason
    plan_path, req_path = tmp_path / "plan.json", tmp_path / "req.json"
    plan_path.write_text(planned_3d().model_dump_json())
    req_path.write_text(json.dumps(SWAP3D))
    done = formation("fly", str(plan_path), "--request", str(req_path), "--altitude", "1.5")
    assert done.returncode == 2 and "altitude" in done.stderr, done.stderr


def test_the_3d_margin_covers_the_error_for_a_margin_on_r_and_h() -> None:
    # In the plane the margin that covers an error is the error; in 3D, with the margin added to
    # R and H, a slanted direction grows by less than the margin, so it takes a little more:
    # the body ellipsoid grown by a ball of the error fits in the grown one (checked on many
    # directions), and by no smaller margin.
    assert covering_margin(0.05, R) == 0.05
    assert recommended_margin(0.05) == recommended_margin(0.05, R) == 0.073
    e = 0.05
    m = covering_margin(e, R3, H3)
    assert e < m < 1.15 * e
    t = np.linspace(0.0, 1.0, 100_001)  # the squared horizontal part of a unit direction

    def growth(margin: float) -> np.ndarray:
        grown = np.sqrt((R3 + margin) ** 2 * t + (H3 + margin) ** 2 * (1 - t))
        return grown - np.sqrt(R3**2 * t + H3**2 * (1 - t))

    assert growth(m).min() >= e - 1e-9
    assert growth(0.999 * m).min() < e
    assert covering_margin(e, R3, R3) == pytest.approx(e)  # a sphere: the plane's rule


def test_a_3d_flight_counts_an_obstacle_only_within_h_of_its_floor_and_top() -> None:
    # A box under the crossing: the lower vehicle (down to about 0.68 m) flies over one whose top
    # is more than H below it, and over, but within H of, a taller one: clear, then not.
    trajectory = trajectory_from_schema(planned_3d().trajectory)  # type: ignore[arg-type]
    box = [[0.45, -0.05], [0.55, -0.05], [0.55, 0.05], [0.45, 0.05]]
    robot = RobotLimits(R3, 1.0, 2.0, height=H3)
    starts, goals = SWAP3D["start"]["points"], SWAP3D["target"]["points"]
    for top, clear in ((0.15, True), (0.6, False)):
        obstacle = Obstacle.from_points(box, z_min=0.0, z_max=top)
        problem = Problem.build(starts, goals, robot, (obstacle,))
        report = fly(problem, trajectory, workers=2)
        assert report.ok is clear, (top, report.violations)
        if clear:
            assert report.min_clearance == math.inf
        else:
            assert report.min_clearance < R3 and any("obstacle" in v for v in report.violations)
