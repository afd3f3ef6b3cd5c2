"""Linear plans in three dimensions (issue 21): a 3D request with ``planner.smoothness`` "linear"
is planned, certified and validated by the waypoint integrator, which tracks on all three axes and
judges pairs in the ellipsoid metric and obstacles as vertical prisms; its bounds are checked
against a dense stepping of the same closed loop, and on a plan at one height it gives the
planar numbers."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np
import pytest

from api.contract import schemas as s
from api.contract.convert import parse_request
from api.pipeline.run import plan
from api.pipeline.validate import validate
from planner.certificate import certify
from planner.prism import band, points_clearance
from planner.problem import Obstacle, Plan, Problem, RobotLimits
from planner.trajectory import PlanOptions, plan_trajectory
from planner.workspace import Workspace
from sim.integrator import TRACK_TOL, simulate_plan
from sim.integrator.checks import tracked_box_margins
from sim.integrator.exact import plan_intervals
from sim.integrator.law import plan_reference, position_correction
from sim.integrator.tracking import track
from tests.stepping_reference import _smooth_feedforward

#: A Crazyflie's ellipsoid: 0.12 m radius, 0.3 m vertical semi-axis.
R, H = 0.12, 0.3
ROBOT = RobotLimits(R, 1.0, 2.0, height=H)
PILLAR = [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]
Z = 1.5


def request(starts: list[list[float]], goals: list[list[float]], **over: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "start": {"points": starts},
        "target": {"points": goals},
        "robot": {"radius": R, "height": H, "max_speed": 1.0, "max_accel": 2.0},
        "planner": {"assignment": "keep", "smoothness": "linear"},
    }
    body.update(over)
    return body


def columns(n: int) -> dict[str, Any]:
    """Two columns of ``n`` crossing at right angles, all at one height."""
    ys = np.linspace(-1.0, 1.0, n).tolist()
    starts = [[-2.0, y, Z] for y in ys] + [[y, -2.0, Z] for y in ys]
    goals = [[2.0, y, Z] for y in ys] + [[y, 2.0, Z] for y in ys]
    return request(starts, goals)


CASES: dict[str, dict[str, Any]] = {
    "swap": request([[0.0, 0.0, Z], [2.0, 0.0, Z]], [[2.0, 0.0, Z], [0.0, 0.0, Z]]),
    "columns": columns(5),
    "prism": request(
        [[-1.5, 0.0, Z], [-1.5, 1.0, Z]],
        [[1.5, 0.0, Z], [1.5, 1.0, Z]],
        obstacles=[{"polygon": PILLAR}],
    ),
    # Over a box under a ceiling: centres at most 1.4 - H = 1.1 m up, the box's top 0.75 m.
    "room": request(
        [[-1.5, 0.0, 1.0], [-1.5, 1.0, 1.0]],
        [[1.5, 0.0, 1.0], [1.5, 1.0, 1.0]],
        obstacles=[{"polygon": PILLAR, "z_max": 0.75}],
        workspace={"min": [-2.0, -1.0, 0.0], "max": [2.0, 2.0, 1.4]},
    ),
}


def answered(name: str) -> tuple[s.PlanResponse, Problem, Plan]:
    """The pipeline's answer to case ``name``, its problem and its waypoint plan."""
    body = CASES[name]
    out = plan(parse_request(body))
    assert out.status == "ok", out.reason
    assert out.times is not None and out.waypoints is not None
    obstacles = tuple(
        Obstacle.from_points(o["polygon"], "o", o.get("z_min"), o.get("z_max"))
        for o in body.get("obstacles", [])
    )
    room = body.get("workspace")
    box = None if room is None else Workspace.of_room(room["min"], room["max"], R, H)
    problem = Problem.build(
        body["start"]["points"], body["target"]["points"], ROBOT, obstacles, workspace=box
    )
    return out, problem, Plan(np.asarray(out.times), np.asarray(out.waypoints))


def stepped(plan_: Plan, settle: float, dt: float = 2e-4) -> np.ndarray:
    """The closed loop of docs/model.md section 7.1 stepped finely (semi-implicit Euler, smooth
    feedforward, the saturated law), independent of the exact integrator: positions (M, N, D)."""
    t = np.arange(plan_.times[0], plan_.times[-1] + settle, dt)
    ref, _ = plan_reference(plan_, t)
    vff, aff = _smooth_feedforward(plan_, t)
    x = plan_.positions[0].astype(float).copy()
    v = np.zeros_like(x)
    out = np.empty_like(ref)
    a_lim = ROBOT.max_accel
    for k in range(t.size):
        out[k] = x
        a = aff[k] + position_correction(ref[k] - x, 25.0, 10.0, a_lim) + 10.0 * (vff[k] - v)
        norm = np.linalg.norm(a, axis=1)
        over = norm > a_lim
        a[over] *= (a_lim / norm[over])[:, None]
        v = v + dt * a
        x = x + dt * v
    return out


def ellipsoid_min(positions: np.ndarray) -> float:
    """Smallest ellipsoid distance (2R times the root of the ellipsoid test) over every pair of
    the samples (M, N, 3), written out from the test itself."""
    i, j = np.triu_indices(positions.shape[1], 1)
    d = positions[:, i] - positions[:, j]
    test = (d[..., 0] ** 2 + d[..., 1] ** 2) / (2 * R) ** 2 + d[..., 2] ** 2 / (2 * H) ** 2
    return float(2 * R * np.sqrt(test.min()))


@pytest.mark.parametrize("name", list(CASES))
def test_a_3d_linear_request_is_certified_and_validated(name: str) -> None:
    out, problem, waypoints = answered(name)
    assert out.trajectory is None  # the waypoints are the plan
    assert np.asarray(out.waypoints).shape == (waypoints.times.size, problem.n, 3)
    assert out.certificate is not None and out.certificate.ok
    assert out.validation is not None and out.validation.ok
    assert out.validation.min_separation is not None
    assert out.validation.min_separation >= 2 * R * (1 - TRACK_TOL)
    # The answer's validation is the 3D waypoint integrator's report of its waypoints.
    again = simulate_plan(problem, waypoints)
    assert again.ok and again.min_separation == pytest.approx(out.validation.min_separation)
    # And a submitted 3D linear plan is validated the same way (``POST /validate``).
    body = s.ValidateRequest.model_validate(
        {"request": CASES[name], "plan": {"times": out.times, "waypoints": out.waypoints}}
    )
    checked = validate(body)
    assert checked.ok and checked.certificate is not None and checked.certificate.ok


@pytest.mark.parametrize("name", ["swap", "columns"])
def test_the_tracked_separation_bounds_the_stepped_motion(name: str) -> None:
    _, problem, waypoints = answered(name)
    report = simulate_plan(problem, waypoints)
    dense = stepped(waypoints, report.settle_time)
    brute = ellipsoid_min(dense)
    # A sound lower bound on the tracked pairs (Euler's own error is far below 1e-4 m here) ...
    assert report.min_separation <= brute + 1e-4
    # ... and a close one: the tracking error takes no more than that from a pair.
    assert brute - report.min_separation < 0.01
    # The reference's own minimum is the certificate's, in the same metric.
    assert report.reference_min_separation == pytest.approx(
        certify(problem, waypoints).min_separation, abs=1e-9
    )
    lag = float(np.linalg.norm(dense - plan_reference(waypoints, _times(waypoints, dense))[0],
                               axis=2).max())  # fmt: skip
    assert report.tracking_error == pytest.approx(lag, rel=0.05, abs=1e-4)


def _times(plan_: Plan, dense: np.ndarray, dt: float = 2e-4) -> np.ndarray:
    return plan_.times[0] + dt * np.arange(dense.shape[0])


def test_a_pair_stacked_at_exactly_2h_is_measured_on_the_scaled_run() -> None:
    # Robot 1 dips 2H under robot 0 where their lines cross (the plan's ellipsoid distance is
    # exactly 2R there), both lagging their plan by up to 0.2 m: on the scaled run the tracked
    # pair is bounded to micrometres of the stepped one, and validated, where the reference's
    # separation minus both robots' errors would say nothing.
    over = np.array([[-2.0, 0, Z], [-0.6, 0, Z], [0.6, 0, Z], [2.0, 0, Z]])
    under = np.array([[0, -2.0, Z], [0, -0.6, Z - 2 * H], [0, 0.6, Z - 2 * H], [0, 2.0, Z]])
    times = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(under, axis=0), axis=1))])
    positions = np.stack([over, under], axis=1)
    problem = Problem.build(positions[0], positions[-1], ROBOT)
    stack = Plan(times / 0.7, positions)
    cert = certify(problem, stack)
    assert cert.ok and cert.min_separation == pytest.approx(2 * R, abs=1e-12)
    report = simulate_plan(problem, stack)
    assert report.ok and report.tracking_error > 0.15
    brute = ellipsoid_min(stepped(stack, report.settle_time))
    assert report.min_separation <= brute + 1e-4 and brute - report.min_separation < 1e-3


def test_the_tracked_clearance_bounds_the_stepped_motion() -> None:
    _, problem, waypoints = answered("prism")
    report = simulate_plan(problem, waypoints)
    dense = stepped(waypoints, report.settle_time)
    brute = points_clearance(dense.reshape(-1, 3), np.asarray(PILLAR), band(-np.inf, np.inf, H))
    assert report.min_clearance <= float(brute.min()) + 1e-4
    assert float(brute.min()) - report.min_clearance < 0.01


def _over_the_top(path: list[list[float]], top: float) -> tuple[Problem, Plan]:
    """Robot 0 along ``path`` at 0.6 m/s over the pillar (top ``top``), robot 1 the same path
    1.5 m to the side, away from it."""
    pts = np.asarray(path, dtype=float)
    times = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1) / 0.6)])
    positions = np.stack([pts, pts + [0.0, 1.5, 0.0]], axis=1)
    box = Obstacle.from_points(PILLAR, "obstacles[0].polygon", None, top)
    return Problem.build(positions[0], positions[-1], ROBOT, (box,)), Plan(times, positions)


def _clearance(problem: Problem, positions: np.ndarray) -> float:
    o = problem.obstacles[0]
    return float(points_clearance(positions, o.vertices, band(o.z_min, o.z_max, H)).min())


def test_a_certified_plan_whose_tracking_dips_onto_a_prism_is_not_validated() -> None:
    # Down onto exactly H above the pillar's top just before it, then level across: the plan
    # never enters the prism's band (certified, clearance infinite), but the tracker overshoots
    # the descent by centimetres while over the pillar, and so clips it.
    top = 1.0
    problem, dip = _over_the_top([[-1.5, 0, 1.6], [-0.4, 0, top + H], [1.5, 0, top + H]], top)
    cert = certify(problem, dip)
    assert cert.ok and cert.min_clearance == np.inf
    report = simulate_plan(problem, dip)
    dense = stepped(dip, report.settle_time)
    assert _clearance(problem, dense[:, 0]) < R  # the tracked robot really is in the pillar
    assert not report.ok and any("obstacle" in v for v in report.violations)
    assert report.min_clearance <= _clearance(problem, dense[:, 0]) + 1e-4
    # The same descent over a pillar 5 cm lower (the overshoot is below 3 cm), and level flight
    # at exactly H above the top (the tracker never leaves that height), are validated.
    for path, low in (
        ([[-1.5, 0, 1.6], [-0.4, 0, top + H], [1.5, 0, top + H]], top - 0.05),
        ([[-1.5, 0, top + H], [0.0, 0, top + H], [1.5, 0, top + H]], top),
    ):
        problem, ok_plan = _over_the_top(path, low)
        report = simulate_plan(problem, ok_plan)
        assert certify(problem, ok_plan).ok and report.ok, report.violations
        dense = stepped(ok_plan, report.settle_time)
        assert report.min_clearance <= _clearance(problem, dense[:, 0]) + 1e-4


def test_a_certified_plan_whose_tracking_overshoots_the_ceiling_is_not_validated() -> None:
    # Up to exactly the highest centre the room allows, then level: the certificate's waypoints
    # are in the box, the tracker overshoots the climb by centimetres. The window-by-window
    # bound on the tracked margin is sound and close; 5 cm lower the plan is validated.
    room = Workspace.of_room([-2.0, -1.0, 0.0], [2.0, 2.5, 1.6], R, H)  # centres up to 1.3 m
    for top, leaves in ((1.3, True), (1.25, False)):
        pts = np.array([[-1.5, 0, 1.0], [-0.4, 0, top], [1.5, 0, top]])
        times = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        positions = np.stack([pts, pts + [0.0, 1.5, 0.0]], axis=1)
        problem = Problem.build(positions[0], positions[-1], ROBOT, workspace=room)
        climb = Plan(times / 0.6, positions)
        assert certify(problem, climb).ok
        report = simulate_plan(problem, climb)
        assert report.ok is not leaves
        assert any("workspace" in v for v in report.violations) is leaves
        dense = stepped(climb, report.settle_time)
        truth = float(np.minimum(dense - room.lo, room.hi - dense).min())
        assert (truth < 0) is leaves
        ref = plan_intervals(climb, "smooth", report.settle_time)
        x0 = climb.positions[0]
        run = track(ref, x0, np.zeros_like(x0), kp=25.0, kd=10.0, a_lim=ROBOT.max_accel)
        bound = float(tracked_box_margins(run, 25.0, 10.0, room.lo, room.hi, 2.0).min())
        assert bound <= truth + 1e-4 and truth - bound < 0.005


def _planar_case() -> tuple[Problem, Plan]:
    """Six robots to their antipodes around a pillar, planned in the plane."""
    ang = 2 * np.pi * np.arange(6) / 6
    starts = 1.2 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    flat = RobotLimits(R, 1.0, 2.0)
    problem = Problem.build(starts, -starts, flat, (Obstacle.from_points(PILLAR, "o"),))
    result = plan_trajectory(problem, "auto", PlanOptions(time_limit_s=20.0))
    assert result.plan is not None
    return problem, result.plan


def _lift(problem: Problem, plan_: Plan) -> tuple[Problem, Plan]:
    up = np.concatenate([plan_.positions, np.full(plan_.positions.shape[:2] + (1,), Z)], axis=2)
    pillar = Obstacle.from_points(PILLAR, "o")  # no floor or top: a planar polygon's prism
    lifted = Problem.build(up[0], up[-1], ROBOT, (pillar,))
    return lifted, Plan(plan_.times, up)


@pytest.mark.parametrize("knobs", [{}, {"accel_factor": 0.4}, {"feedforward": "segment"}])
def test_a_plan_at_one_height_is_judged_as_in_the_plane(knobs: dict[str, Any]) -> None:
    # Every axis tracks alike and z never moves: the same numbers as the planar plan, the
    # command saturating (the fallback stepped) or not.
    problem, flat = _planar_case()
    lifted, up = _lift(problem, flat)
    planar, spatial = simulate_plan(problem, flat, **knobs), simulate_plan(lifted, up, **knobs)
    assert spatial.steps == planar.steps and spatial.ok == planar.ok
    assert spatial.violations == planar.violations
    for key, value in asdict(planar).items():
        if isinstance(value, float):
            assert getattr(spatial, key) == pytest.approx(value, rel=1e-12, abs=1e-15), key
