"""Three dimensions (issue 21, first slice): points of [x, y, z], robots as ellipsoids (horizontal
radius R, vertical semi-axis H = robot.height), separation certified and validated in the
ellipsoid metric, planned by straight, timing and nlp (auto), answered and exported with z, and
everything not yet in 3D refused by name."""

from __future__ import annotations

import json
from typing import Any

import httpx
import numpy as np
import pytest

from api.contract import schemas as s
from api.contract.convert import parse_request, trajectory_from_schema
from api.contract.encode import encode
from api.pipeline.export import export
from api.pipeline.run import plan
from api.pipeline.validate import validate
from planner.certificate import certify
from planner.errors import InvalidInputError
from planner.prism import band, points_clearance, segments_clearance
from planner.problem import Obstacle, Plan, Problem, RobotLimits, Status
from planner.smooth import Trajectory, certify_trajectory, rest_to_rest_plan, smooth_certified
from planner.trajectory import plan_trajectory
from planner.workspace import Workspace
from sim.integrator import simulate_plan, simulate_trajectory
from tests.servers import running_server

#: A Crazyflie's ellipsoid: 0.12 m radius, 0.3 m vertical semi-axis (downwash).
R, H = 0.12, 0.3
CRAZYFLIE = RobotLimits(R, 1.0, 2.0, height=H)


def apart(d: np.ndarray, radius: float = R, height: float = H) -> np.ndarray:
    """The ellipsoid test on offsets (..., 3), written out as the issue states it."""
    horizontal = (d[..., 0] ** 2 + d[..., 1] ** 2) / (2 * radius) ** 2
    return horizontal + d[..., 2] ** 2 / (2 * height) ** 2 >= 1.0


def ellipsoid_distance(d: np.ndarray, radius: float = R, height: float = H) -> np.ndarray:
    """The distance the certificates report for offsets (..., 3): 2R times the square root of
    the ellipsoid test's left side (so >= 2R exactly when apart)."""
    horizontal = (d[..., 0] ** 2 + d[..., 1] ** 2) / (2 * radius) ** 2
    return 2 * radius * np.sqrt(horizontal + d[..., 2] ** 2 / (2 * height) ** 2)


def brute_min_separation(positions: np.ndarray) -> float:
    """Smallest ellipsoid distance over every pair of densely sampled positions (M, N, 3)."""
    i, j = np.triu_indices(positions.shape[1], 1)
    return float(ellipsoid_distance(positions[:, i] - positions[:, j]).min())


def request(**over: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "start": {"points": [[0.0, 0.0, 1.0], [2.0, 0.0, 1.0]]},
        "target": {"points": [[2.0, 0.0, 1.0], [0.0, 0.0, 1.0]]},
        "robot": {"radius": R, "height": H, "max_speed": 1.0, "max_accel": 2.0},
        "planner": {"assignment": "keep"},
    }
    body.update(over)
    return body


# --- the metric ------------------------------------------------------------------------------


def test_the_metric_is_the_ellipsoid_test() -> None:
    rng = np.random.default_rng(21)
    d = rng.uniform(-0.8, 0.8, size=(20_000, 3))
    scaled = CRAZYFLIE.metric(d)
    assert np.array_equal(np.linalg.norm(scaled, axis=1) >= 2 * R, apart(d))
    assert np.allclose(np.linalg.norm(scaled, axis=1), ellipsoid_distance(d))
    planar = rng.normal(size=(5, 2))
    assert CRAZYFLIE.metric(planar) is planar  # a planar problem is measured as it always was


def test_linear_certificate_against_brute_force() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        starts = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
        goals = starts[[1, 2, 0]] + rng.normal(scale=0.05, size=(3, 3))
        problem = Problem.build(starts, goals, CRAZYFLIE)
        times = np.linspace(0.0, 6.0, 7)
        mid = rng.normal(scale=0.5, size=(5, 3, 3)) + 0.5 * (starts + goals)
        positions = np.concatenate([starts[None], mid, goals[None]])
        cert = certify(problem, Plan(times, positions))
        s_ = np.linspace(0.0, 1.0, 2001)[:, None, None]
        dense = np.concatenate(
            [a + s_ * (b - a) for a, b in zip(positions[:-1], positions[1:], strict=True)]
        )
        brute = brute_min_separation(dense)
        assert cert.min_separation <= brute + 1e-12
        assert brute - cert.min_separation < 1e-3
        assert (cert.min_separation >= 2 * R) == ("robots" not in " ".join(cert.violations))


def test_curve_certificate_against_brute_force() -> None:
    # The certificate's minimum is exact among the pairs that can come within 2R (above 2R it
    # may report a farther pair's): it never exceeds the true minimum where that is below 2R,
    # never falls below it, and says apart exactly when the ellipsoids are.
    rng = np.random.default_rng(7)
    checked = violated = 0
    for _ in range(40):
        coefficients = rng.normal(scale=0.25, size=(2, 3, 3, 4))
        coefficients[:, :, 2, 0] += 1.0
        trajectory = Trajectory(np.array([1.0, 1.5]), coefficients)
        ends = trajectory.evaluate(trajectory.times[[0, -1]])
        try:
            problem = Problem.build(ends[0], ends[1], RobotLimits(R, 50.0, 50.0, height=H))
        except InvalidInputError:
            continue  # ends closer than the ellipsoids allow: not a problem
        cert = certify_trajectory(problem, trajectory)
        brute = brute_min_separation(trajectory.evaluate(np.linspace(0.0, 2.5, 50_001)))
        assert cert.min_separation >= brute - 1e-4
        if brute < 2 * R:
            assert cert.min_separation <= brute + 1e-12
            violated += 1
        separated = not any("apart" in v for v in cert.violations)
        assert separated == (cert.min_separation >= 2 * R - 1e-9)
        if abs(brute - 2 * R) > 1e-3:
            assert separated == (brute >= 2 * R)
        checked += 1
    assert checked >= 20 and violated >= 5


def test_a_pair_stacked_closer_than_2h_is_refused() -> None:
    with pytest.raises(InvalidInputError) as err:
        Problem.build([[0, 0, 1.0], [0, 0, 1.5]], [[1, 0, 1.0], [1, 0, 1.7]], CRAZYFLIE)
    assert err.value.field == "start"
    # 0.7 m apart vertically is apart for H = 0.3 (2H = 0.6), but not for a taller robot.
    Problem.build([[0, 0, 1.0], [0, 0, 1.7]], [[1, 0, 1.0], [1, 0, 1.7]], CRAZYFLIE)
    with pytest.raises(InvalidInputError):
        Problem.build(
            [[0, 0, 1.0], [0, 0, 1.7]], [[1, 0, 1.0], [1, 0, 1.7]], RobotLimits(R, 1, 2, height=0.4)
        )


# --- planning, certified and validated -------------------------------------------------------


def test_a_swap_passes_above_and_below_certified_and_validated() -> None:
    problem = Problem.build([[0, 0, 1.0], [2, 0, 1.0]], [[2, 0, 1.0], [0, 0, 1.0]], CRAZYFLIE)
    result = plan_trajectory(problem, "nlp")  # (auto's scp passes aside)
    assert result.status is Status.OK, result.reason
    assert result.plan is not None and result.certificate.ok
    z = result.plan.positions[:, :, 2]
    assert z[:, 0].max() > 1.0 + H / 2 and z[:, 1].min() < 1.0 - H / 2  # one above, one below
    trajectory, cert = smooth_certified(problem, result.plan)
    assert cert.ok and trajectory.dim == 3
    dense = trajectory.evaluate(np.linspace(trajectory.times[0], trajectory.times[-1], 20_001))
    assert brute_min_separation(dense) >= 2 * R
    report = simulate_trajectory(problem, trajectory)
    assert report.ok, report.violations
    assert report.min_separation >= 2 * R * (1 - 1e-3)


def test_the_integrator_judges_pairs_in_the_metric() -> None:
    # Robot 1 dips to 0.7 m above robot 0 half-way (1 m above it at both ends): apart for
    # H = 0.3 (2H = 0.6), not for H = 0.36 (2H = 0.72), whatever the horizontal radius says.
    starts, goals = np.array([[0, 0, 1.0], [0, 0, 2.0]]), np.array([[2, 0, 1.0], [2, 0, 2.0]])
    middle = np.array([[1, 0, 1.0], [1, 0, 1.7]])
    waypoints = Plan(np.array([0.0, 3.0, 6.0]), np.stack([starts, middle, goals]))
    problem = Problem.build(starts, goals, CRAZYFLIE)
    trajectory = rest_to_rest_plan(problem, waypoints)
    assert certify_trajectory(problem, trajectory).ok
    assert simulate_trajectory(problem, trajectory).ok
    taller = Problem.build(starts, goals, RobotLimits(R, 1.0, 2.0, height=0.36))
    assert not certify_trajectory(taller, trajectory).ok
    report = simulate_trajectory(taller, trajectory)
    assert not report.ok and any("tracked robots" in v for v in report.violations)
    assert report.min_separation == pytest.approx(2 * R * 0.7 / 0.72)


def test_timing_waits_for_a_crossing_robot_in_3d() -> None:
    problem = Problem.build([[-1, 0, 1.0], [0, -1, 1.1]], [[1, 0, 1.0], [0, 1, 1.1]], CRAZYFLIE)
    assert plan_trajectory(problem, "straight").status is Status.NOT_CERTIFIED
    result = plan_trajectory(problem, "timing")
    assert result.status is Status.OK and result.certificate.ok
    assert result.certificate.min_separation >= 2 * R


def test_planar_planners_refuse_3d_by_name() -> None:
    # lanes, outside level problems (tests/test_level.py); scp plans in 3D (tests/test_scp_spatial)
    problem = Problem.build([[0, 0, 1.0], [2, 0, 1.2]], [[2, 0, 1.0], [0, 0, 1.2]], CRAZYFLIE)
    with pytest.raises(InvalidInputError) as err:
        plan_trajectory(problem, "lanes")
    assert err.value.field == "planner.method" and "at one height" in err.value.reason
    attempts = dict(plan_trajectory(problem, "auto").solver.attempts)
    assert "lanes" not in attempts


# --- the contract ----------------------------------------------------------------------------


def test_a_3d_request_answers_three_columns() -> None:
    out = plan(parse_request(request()))
    assert out.status == "ok", out.reason
    assert np.asarray(out.goals).shape == (2, 3)
    assert np.asarray(out.waypoints).shape[1:] == (2, 3)
    assert out.trajectory is not None
    trajectory = trajectory_from_schema(out.trajectory)
    assert trajectory.dim == 3
    assert out.validation is not None and out.validation.ok
    assert out.certificate is not None and out.certificate.ok
    assert out.certificate.linear is not None and out.certificate.linear.ok


@pytest.mark.parametrize(
    ("body", "field"),
    [
        (request(target={"points": [[2.0, 0.0], [0.0, 0.0]]}), "target.points"),
        (request(start={"points": [[0.0, 0.0], [2.0, 0.0]]}), "target.points"),
        (request(start={"points": [[0.0, 0.0, 1.0], [2.0, 0.0]]}), "start.points[1]"),
        (  # a method target acts in the points' plane: a tilted one is neither level nor upright
            request(
                start={"points": [[0, 0, 1.0], [2, 0, 1.0], [0, 2, 1.5]]},
                target={"elementary": {"rotate_deg": 90}},
            ),
            "start.points",
        ),  # fmt: skip
        (request(robot={"radius": R, "height": 0.0}), "robot.height"),
    ],
)
def test_what_is_not_3d_is_refused_naming_the_field(body: dict[str, Any], field: str) -> None:
    with pytest.raises(InvalidInputError) as err:
        plan(parse_request(body))
    assert err.value.field == field


def test_a_2d_request_ignores_height() -> None:
    planar = {
        "start": {"points": [[0.0, 0.0], [1.0, 0.0]]},
        "target": {"points": [[0.0, 2.0], [1.0, 2.0]]},
    }
    tall = {**planar, "robot": {"radius": 0.1, "height": 5.0}}
    a, b = plan(parse_request(planar)), plan(parse_request(tall))
    assert a.status == b.status == "ok"
    assert a.waypoints == b.waypoints and a.trajectory == b.trajectory


def test_a_plan_of_the_wrong_dimension_is_refused_by_name() -> None:
    doc = json.loads(encode(plan(parse_request(request()))))
    planar = {
        "start": {"points": [[0.0, 0.0], [2.0, 0.0]]},
        "target": {"points": [[2.0, 0.0], [0.0, 0.0]]},
        "robot": {"radius": R},
    }
    cases = [
        ({"request": planar, "plan": doc}, "plan.waypoints"),
        (
            {"request": request(), "plan": {**doc, "waypoints": [[[0, 0, 1], [2, 0]]] * 2}},
            "plan.waypoints",
        ),
    ]
    for body, field in cases:
        with pytest.raises(InvalidInputError) as err:
            validate(s.ValidateRequest.model_validate(body))
        assert err.value.field == field, body
    planar_doc = json.loads(encode(plan(parse_request(planar))))
    spatial_curve = {**planar_doc, "trajectory": doc["trajectory"]}
    with pytest.raises(InvalidInputError) as err:
        validate(s.ValidateRequest.model_validate({"request": planar, "plan": spatial_curve}))
    assert err.value.field == "plan.trajectory.coefficients"


def test_crazyswarm_export_writes_the_planned_z() -> None:
    out = plan(parse_request(request()))
    body = s.ExportRequest.model_validate({"plan": json.loads(encode(out)), "request": request()})
    files = export(body).files
    assert out.trajectory is not None
    trajectory = trajectory_from_schema(out.trajectory)
    for robot, name in enumerate(sorted(files)):
        rows = np.loadtxt(files[name].splitlines(), delimiter=",", skiprows=1, ndmin=2)
        ends = np.concatenate([[0.0], np.cumsum(rows[:, 0])])
        for k, row in enumerate(rows):
            tau = np.linspace(0.0, row[0], 5)
            z = np.polynomial.polynomial.polyval(tau, row[17:25])
            want = trajectory.evaluate(trajectory.times[0] + ends[k] + tau)[:, robot, 2]
            assert np.allclose(z, want, atol=1e-9)
    with pytest.raises(InvalidInputError) as err:  # the starts are at 1 m: less than H above
        export(body.model_copy(update={"takeoff": 0.8}))
    assert err.value.field == "takeoff"


def test_a_3d_request_over_http() -> None:
    with running_server(pool_size="1") as url:
        answer = httpx.post(url + "/transform", json=request(), timeout=60.0)
        assert answer.status_code == 200, answer.text
        doc = answer.json()
        assert doc["status"] == "ok"
        assert np.asarray(doc["goals"]).shape == (2, 3)
        assert np.asarray(doc["waypoints"]).shape[1:] == (2, 3)
        assert np.asarray(doc["trajectory"]["coefficients"]).shape[2] == 3
        bad = httpx.post(
            url + "/transform",
            json=request(target={"points": [[2.0, 0.0], [0.0, 0.0]]}),
            timeout=60.0,
        )
        assert bad.status_code == 422
        assert [e["field"] for e in bad.json()["errors"]] == ["target.points"]
        checked = httpx.post(
            url + "/validate", json={"request": request(), "plan": doc}, timeout=60.0
        )
        assert checked.status_code == 200, checked.text
        assert checked.json()["ok"] and checked.json()["certificate"]["ok"]
        assert json.loads(httpx.get(url + "/version").text)["contract_version"] == "1.4.0"


# --- the workspace ---------------------------------------------------------------------------


def near_the_floor(**over: Any) -> dict[str, Any]:
    """A head-on swap 0.4 m up: without a floor one robot would dip under it."""
    body = request(
        start={"points": [[0.0, 0.0, 0.4], [2.0, 0.0, 0.4]]},
        target={"points": [[2.0, 0.0, 0.4], [0.0, 0.0, 0.4]]},
        workspace={"min": [-1.0, -1.0, 0.0], "max": [3.0, 1.0, 2.0]},
    )
    body.update(over)
    return body


def test_a_swap_near_the_floor_stays_in_the_room() -> None:
    out = plan(parse_request(near_the_floor()))
    assert out.status == "ok", out.reason
    assert out.trajectory is not None and out.validation is not None and out.validation.ok
    trajectory = trajectory_from_schema(out.trajectory)
    dense = trajectory.evaluate(np.linspace(trajectory.times[0], trajectory.times[-1], 20_001))
    assert dense[..., 2].min() >= H - 1e-9  # the body never touches the floor
    assert dense[..., 2].max() <= 2.0 - H + 1e-9
    assert np.abs(dense[..., 1]).max() <= 1.0 - R + 1e-9
    assert brute_min_separation(dense) >= 2 * R
    # nlp's altitude guess sends one robot under the other (auto's scp passes aside)
    nlp = {"assignment": "keep", "method": "nlp"}
    free = {k: v for k, v in near_the_floor(planner=nlp).items() if k != "workspace"}
    unbounded = plan(parse_request(free))
    assert np.asarray(unbounded.waypoints)[..., 2].min() < H  # what the room prevents
    # ... and without the room the answer says so, with what to give (no floor is assumed)
    (warning,) = [w for w in unbounded.warnings if "nothing bounds z" in w]
    assert "below its lowest start or goal (z = 0.4 m)" in warning
    assert "workspace.min[2]" in warning
    assert not [w for w in out.warnings if "nothing bounds z" in w]


def test_the_certificates_and_the_integrator_keep_the_workspace() -> None:
    room = Workspace.of_room([-1.0, -1.0, 0.0], [3.0, 1.0, 2.0], R, H)
    starts, goals = np.array([[0, 0, 0.5], [0, 0.5, 1.5]]), np.array([[2, 0, 0.5], [2, 0.5, 1.5]])
    problem = Problem.build(starts, goals, CRAZYFLIE, workspace=room)
    # Robot 0 ducks to 0.2 m half-way: its body (H = 0.3) would go through the floor.
    middle = np.array([[1, 0, 0.2], [1, 0.5, 1.5]])
    waypoints = Plan(np.array([0.0, 3.0, 6.0]), np.stack([starts, middle, goals]))
    assert any("workspace" in v for v in certify(problem, waypoints).violations)
    trajectory = rest_to_rest_plan(problem, waypoints)
    assert any("workspace" in v for v in certify_trajectory(problem, trajectory).violations)
    report = simulate_trajectory(problem, trajectory)
    assert not report.ok and any("workspace" in v for v in report.violations)
    free = Problem.build(starts, goals, CRAZYFLIE)
    assert certify_trajectory(free, trajectory).ok and simulate_trajectory(free, trajectory).ok


@pytest.mark.parametrize(
    ("room", "field"),
    [
        ({"min": [-1.0, -1.0, 0.5], "max": [3.0, 1.0, 2.0]}, "start"),  # starts' bodies too low
        ({"min": [-1.0, -1.0, 0.0], "max": [3.0, 1.0, 0.5]}, "workspace.max"),  # under 2H high
        ({"min": [-1.0, -1.0], "max": [3.0, 1.0]}, "workspace"),  # planar room, points in space
        ({"min": [-1.0, -1.0, 0.0], "max": [3.0, 1.0]}, "workspace"),
    ],
)
def test_a_bad_workspace_is_refused_naming_the_field(room: dict[str, Any], field: str) -> None:
    with pytest.raises(InvalidInputError) as err:
        plan(parse_request(near_the_floor(workspace=room)))
    assert err.value.field == field


def test_a_planar_workspace() -> None:
    planar = {
        "start": {"points": [[0.0, 0.0], [1.0, 0.0]]},
        "target": {"points": [[0.0, 2.0], [1.0, 2.0]]},
        "workspace": {"min": [-0.5, -0.5], "max": [1.5, 2.5]},
    }
    out = plan(parse_request(planar))
    assert out.status == "ok" and out.validation is not None and out.validation.ok
    problem = Problem.build(
        [[0, 0], [1, 0]], [[0, 2], [1, 2]], RobotLimits(0.1, 1, 2),
        workspace=Workspace.of_room([-0.5, -0.5], [1.5, 2.5], 0.1, 0.1),
    )  # fmt: skip
    detour = Plan(np.array([0.0, 2.0, 4.0]), np.array([[[0, 0], [1, 0]], [[-0.45, 1], [1, 1]],
                                                       [[0, 2], [1, 2]]], dtype=float))  # fmt: skip
    assert any("workspace" in v for v in certify(problem, detour).violations)
    assert any("workspace" in v for v in simulate_plan(problem, detour).violations)


# --- a polygon placed in space ---------------------------------------------------------------


def placed(placement: dict[str, Any], target: dict[str, Any], **polygon: Any) -> dict[str, Any]:
    return {
        "start": {"polygon": {"n": 6, "radius": 1.0, **polygon, "placement": placement}},
        "target": target,
        "robot": {"radius": R, "height": H},
    }


def test_a_pattern_placed_at_an_altitude_transforms_in_its_plane() -> None:
    mobius = {"mobius": {"map": "circle_to_line"}}
    flat = plan(parse_request({"start": {"polygon": {"n": 6, "radius": 1.0}}, "target": mobius,
                               "robot": {"radius": R}}))  # fmt: skip
    up = plan(parse_request(placed({"altitude": 1.2}, mobius)))
    assert up.status == "ok", up.reason
    goals = np.asarray(up.goals)
    assert goals.shape == (6, 3) and np.allclose(goals[:, 2], 1.2)
    assert np.allclose(goals[:, :2], np.asarray(flat.goals)) and up.case == flat.case
    assert np.allclose(np.asarray(up.waypoints)[..., 2], 1.2)


def test_a_pattern_placed_in_a_vertical_plane() -> None:
    body = placed(
        {"vertical": {"centroid_z": 2.0, "heading_deg": 90.0}},
        {"elementary": {"rotate_deg": 45.0}},
        n=8,
        radius=1.5,
        centroid=[1.0, -1.0],
    )
    out = plan(parse_request(body))
    assert out.status == "ok", out.reason
    waypoints = np.asarray(out.waypoints)
    # Facing +y (heading 90 deg): the plane is y = -1, the pattern's x along -x.
    assert np.allclose(waypoints[..., 1], -1.0)
    start = waypoints[0]
    assert np.allclose(start[0], [1.0 - 1.5, -1.0, 2.0])  # robot 0 at angle 0: local x = +1.5
    assert out.case == 1  # a rotation, in the plane and in space


def test_placement_errors_name_the_field() -> None:
    tight = placed({"vertical": {"centroid_z": 2.0}}, {"elementary": {}}, n=12, radius=0.5)
    with pytest.raises(InvalidInputError) as err:  # 2R apart in the plane, not 2H vertically
        plan(parse_request(tight))
    assert err.value.field == "start" and "ellipsoid" in err.value.reason
    target = {"polygon": {"n": 6, "radius": 2.0, "placement": {"altitude": 1.0}}}
    with pytest.raises(InvalidInputError) as err:
        plan(parse_request(placed({"altitude": 1.2}, target)))
    assert err.value.field == "target.polygon.placement"


# --- obstacles as vertical prisms ------------------------------------------------------------

PILLAR = [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]


def test_prism_clearance_against_brute_force() -> None:
    rng = np.random.default_rng(3)
    vertices = np.asarray(PILLAR, dtype=float)
    for z_min, z_max in ((-np.inf, np.inf), (-np.inf, 0.5), (0.8, 1.4)):
        z_range = band(z_min, z_max, H)
        a = rng.uniform([-1.5, -1, 0], [1.5, 1, 2], size=(300, 3))
        b = rng.uniform([-1.5, -1, 0], [1.5, 1, 2], size=(300, 3))
        exact = segments_clearance(a, b, vertices, z_range)
        s_ = np.linspace(0.0, 1.0, 4001)
        dense = a[:, None] + s_[None, :, None] * (b - a)[:, None]
        brute = points_clearance(dense.reshape(-1, 3), vertices, z_range).reshape(300, -1)
        brute = brute.min(axis=1)
        assert np.all(exact <= brute + 1e-12)  # never above the true clearance
        finite = np.isfinite(brute)
        assert np.all(np.isfinite(exact) >= finite)
        assert np.max(brute[finite] - exact[finite]) < 2e-3  # the sampling's resolution


def prism_request(**obstacle: Any) -> dict[str, Any]:
    return request(
        start={"points": [[-1.5, 0.0, 1.0], [-1.5, 1.0, 1.0]]},
        target={"points": [[1.5, 0.0, 1.0], [1.5, 1.0, 1.0]]},
        obstacles=[{"polygon": PILLAR, **obstacle}],
    )


def test_robots_fly_over_a_low_box_and_around_or_over_a_taller_one() -> None:
    over = plan(parse_request(prism_request(z_max=0.5)))  # 1.0 m up clears 0.5 + H
    assert over.status == "ok" and over.solver is not None and over.solver.method == "straight"
    assert over.certificate is not None and over.certificate.min_clearance is None  # never near
    for tall in ({"z_max": 0.75}, {}, {"z_min": 1.2}):  # 0.75 + H and 1.2 - H reach z = 1
        out = plan(parse_request(prism_request(**tall)))
        assert out.status == "ok", (tall, out.reason)
        assert out.solver is not None and out.solver.method != "straight"
        assert out.trajectory is not None and out.validation is not None and out.validation.ok
        clearance = None if out.certificate is None else out.certificate.min_clearance
        assert clearance is not None and clearance >= R * (1 - 1e-9)
        trajectory = trajectory_from_schema(out.trajectory)
        dense = trajectory.evaluate(np.linspace(trajectory.times[0], trajectory.times[-1], 8001))
        xyz = dense.reshape(-1, 3)
        # The prism rule on the flown curve: R away horizontally, or H above its top (the
        # altitude planner flies over the 0.75 m box) or below its floor.
        z_range = band(tall.get("z_min", -np.inf), tall.get("z_max", np.inf), H)
        assert points_clearance(xyz, np.asarray(PILLAR, float), z_range).min() >= R - 1e-9


def test_a_prism_the_straight_line_clips_is_not_certified() -> None:
    starts, goals = [[-1.5, 0.0, 1.0], [-1.5, 1.0, 1.0]], [[1.5, 0.0, 1.0], [1.5, 1.0, 1.0]]
    box = Obstacle.from_points(PILLAR, "obstacles[0].polygon", None, 0.75)
    problem = Problem.build(starts, goals, CRAZYFLIE, (box,))
    straight = plan_trajectory(problem, "straight")
    assert straight.status is Status.NOT_CERTIFIED and "obstacle" in (straight.reason or "")
    low = Obstacle.from_points(PILLAR, "obstacles[0].polygon", None, 0.69)  # 0.69 + H < 1
    assert plan_trajectory(Problem.build(starts, goals, CRAZYFLIE, (low,)), "straight").status is (
        Status.OK
    )
    with pytest.raises(InvalidInputError) as err:
        Problem.build([[0, 0, 0.6], [1, 1, 1.0]], [[2, 0, 1.0], [2, 1, 1.0]], CRAZYFLIE, (box,))
    assert err.value.field == "start"  # robot 0 sits on the box's top (0.6 < 0.75 + H)


def test_z_limits_need_points_in_space() -> None:
    planar = {
        "start": {"points": [[0.0, -1.0], [1.0, -1.0]]},
        "target": {"points": [[0.0, 1.0], [1.0, 1.0]]},
        "obstacles": [{"polygon": PILLAR, "z_max": 1.0}],
    }
    with pytest.raises(InvalidInputError) as err:
        plan(parse_request(planar))
    assert err.value.field == "obstacles[0].z_max"
