"""SCP in three dimensions (issue 21): the QP's 3D rows (pairs in the ellipsoid metric, planes off
prisms, the workspace's box, speed and acceleration polytopes) and whole 3D requests planned by
``scp``, certified on the curve and validated; refinement of a 3D plan; 2D plans unchanged."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from api.contract.convert import parse_request, trajectory_from_schema
from api.pipeline.run import plan
from planner.bounds import makespan_lower_bound
from planner.geometry import points_polygon_distance
from planner.prism import band, segments_clearance
from planner.problem import Plan, Problem, RobotLimits, Status
from planner.tracking_margin import check_tracking
from planner.trajectory import plan_trajectory
from planner.trajectory._scpqp import QpSettings, prism_planes, solve_subproblem
from planner.trajectory.altitude import altitude_guess
from planner.trajectory.guesses import straight_guess
from planner.trajectory.options import PlanOptions
from planner.trajectory.refine import refine_plan
from planner.trajectory.scp import ranked_guesses
from planner.workspace import Workspace
from tests import problems

R, H = 0.12, 0.3
CRAZYFLIE = RobotLimits(R, 1.0, 2.0, height=H)
PILLAR = [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]


def ellipsoid_distance(d: np.ndarray) -> np.ndarray:
    """The certificates' distance of offsets (..., 3): >= 2R exactly when the ellipsoids are
    apart."""
    horizontal = (d[..., 0] ** 2 + d[..., 1] ** 2) / (2 * R) ** 2
    return 2 * R * np.sqrt(horizontal + d[..., 2] ** 2 / (2 * H) ** 2)


def dense_curve(out: Any, samples: int = 8001) -> np.ndarray:
    """The answered curve sampled densely, (samples, N, 3)."""
    trajectory = trajectory_from_schema(out.trajectory)
    return trajectory.evaluate(np.linspace(trajectory.times[0], trajectory.times[-1], samples))


def brute_separation(dense: np.ndarray) -> float:
    i, j = np.triu_indices(dense.shape[1], 1)
    return float(ellipsoid_distance(dense[:, i] - dense[:, j]).min())


def scp_request(starts: list[list[float]], goals: list[list[float]], **over: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "start": {"points": starts},
        "target": {"points": goals},
        "robot": {"radius": R, "height": H, "max_speed": 1.0, "max_accel": 2.0},
        "planner": {"assignment": "keep", "method": "scp"},
    }
    body.update(over)
    return body


def planned_by_scp(body: dict[str, Any]) -> Any:
    """The answer to ``body``: ok, by scp, certified (linear plan and curve) and validated."""
    out = plan(parse_request(body))
    assert out.status == "ok", out.reason
    assert out.solver is not None and out.solver.method == "scp"
    assert out.certificate is not None and out.certificate.ok
    assert out.certificate.linear is not None and out.certificate.linear.ok
    assert out.validation is not None and out.validation.ok
    return out


# --- whole requests --------------------------------------------------------------------------


def test_a_head_on_swap_in_space_by_scp() -> None:
    out = planned_by_scp(scp_request([[0, 0, 1.5], [2, 0, 1.5]], [[2, 0, 1.5], [0, 0, 1.5]]))
    dense = dense_curve(out)
    assert brute_separation(dense) >= 2 * R
    # Head on, the two must leave the line: above and below, or aside.
    assert np.abs(dense[..., 1:] - [0.0, 1.5]).max() > R


def columns(k: int, gap: float = 0.5, start: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """Two queues of k at z = 1.5, one along x and one along y, crossing at the origin."""
    i = np.arange(k)
    travel = 2 * start + (k - 1) * gap
    a0 = np.column_stack([-start - i * gap, np.zeros(k), np.full(k, 1.5)])
    b0 = np.column_stack([np.zeros(k), -start - i * gap, np.full(k, 1.5)])
    starts = np.vstack([a0, b0])
    return starts, np.vstack([a0 + [travel, 0, 0], b0 + [0, travel, 0]])


def test_two_crossing_columns_by_scp() -> None:
    starts, goals = columns(4)
    out = planned_by_scp(scp_request(starts.tolist(), goals.tolist()))
    assert brute_separation(dense_curve(out)) >= 2 * R


def test_the_altitude_guess_is_tried_in_space_only() -> None:
    starts, goals = columns(4)
    spatial = Problem.build(starts, goals, CRAZYFLIE)
    names = [name for name, _ in ranked_guesses(spatial, 24)]
    assert sorted(names) == ["altitude", "straight", "vortex"]
    planar = Problem.build(starts[:, :2], goals[:, :2], RobotLimits(R, 1.0, 2.0))
    assert sorted(name for name, _ in ranked_guesses(planar, 24)) == ["straight", "vortex"]
    # Crossing streams: the altitude guess parts them vertically where the lines meet.
    altitude = dict(ranked_guesses(spatial, 24))["altitude"]
    assert np.ptp(altitude[..., 2]) > 2 * H


def pillar_request(**obstacle: Any) -> dict[str, Any]:
    return scp_request(
        [[-1.5, 0.0, 1.0], [-1.5, 1.0, 1.0]],
        [[1.5, 0.0, 1.0], [1.5, 1.0, 1.0]],
        obstacles=[{"polygon": PILLAR, **obstacle}],
    )


@pytest.mark.parametrize("obstacle", [{}, {"z_max": 0.75}, {"z_min": 1.2}])
def test_scp_keeps_clear_of_a_prism_the_straight_line_meets(obstacle: dict[str, Any]) -> None:
    out = planned_by_scp(pillar_request(**obstacle))
    assert out.certificate.min_clearance is not None
    assert out.certificate.min_clearance >= R * (1 - 1e-9)
    dense = dense_curve(out).reshape(-1, 3)
    z_min, z_max = obstacle.get("z_min", -np.inf), obstacle.get("z_max", np.inf)
    lo, hi = band(z_min, z_max, H)
    inside = (dense[:, 2] > lo) & (dense[:, 2] < hi)
    assert inside.any()  # the robot is at the prism's height somewhere ...
    vertices = np.asarray(PILLAR, dtype=float)
    assert points_polygon_distance(dense[inside, :2], vertices).min() >= R - 1e-9  # ... and clear


def test_a_swap_near_the_floor_stays_in_the_room() -> None:
    body = scp_request(
        [[0.0, 0.0, 0.4], [2.0, 0.0, 0.4]],
        [[2.0, 0.0, 0.4], [0.0, 0.0, 0.4]],
        workspace={"min": [-1.0, -0.15, 0.0], "max": [3.0, 0.15, 2.0]},
    )
    out = planned_by_scp(body)
    waypoints = np.asarray(out.waypoints)
    assert waypoints[..., 2].min() >= H - 1e-9  # every centre at least H above the floor
    assert np.abs(waypoints[..., 1]).max() <= 0.15 - R + 1e-9  # no room to pass aside
    dense = dense_curve(out)
    assert dense[..., 2].min() >= H - 1e-9
    assert brute_separation(dense) >= 2 * R


# --- the rows --------------------------------------------------------------------------------


def test_the_limit_polytopes_keep_speed_and_acceleration_within_the_limits() -> None:
    # A climb along a diagonal near the makespan lower bound: the QP is pushed against its
    # limits, and every feasible point of the polytopes keeps the true norms below them.
    starts = np.array([[0.0, 0.0, 0.5], [3.0, 0.0, 0.5]])
    goals = starts + [[2.0, 1.0, 2.0], [-1.0, 2.0, 1.0]]
    problem = Problem.build(starts, goals, CRAZYFLIE)
    k_steps = 24
    v, a = CRAZYFLIE.max_speed, CRAZYFLIE.max_accel
    horizon = 1.15 * float(makespan_lower_bound(starts, goals, v, a))
    settings = QpSettings(eps=1e-7, max_iter=20_000)
    out = solve_subproblem(problem, straight_guess(problem, k_steps), horizon, settings, 30.0)
    dt = horizon / k_steps
    x = out.x
    speed = np.linalg.norm(np.diff(x, axis=0), axis=2) / dt
    inner = np.linalg.norm(x[2:] - 2 * x[1:-1] + x[:-2], axis=2) / dt**2
    ends = 2 * np.linalg.norm(np.stack([x[1] - x[0], x[-2] - x[-1]]), axis=2) / dt**2
    tol = 1e-5
    assert speed.max() <= settings.limit_margin * v + tol
    assert max(inner.max(), ends.max()) <= settings.limit_margin * a + tol
    assert speed.max() > 0.85 * v  # the limits are what holds it back


def test_the_box_rows_lift_a_guess_off_the_floor() -> None:
    # The altitude guess of the swap without a room dips to z = 0.4 - 1.25 H, under the floor's
    # lowest centre (H): one QP with the room's rows keeps every inner waypoint inside the
    # box the QP sees, QpSettings.box_inset R inside the room's (a clip alone would leave them
    # on its face).
    starts, goals = [[0.0, 0.0, 0.4], [2.0, 0.0, 0.4]], [[2.0, 0.0, 0.4], [0.0, 0.0, 0.4]]
    room = Workspace.of_room([-1.0, -1.0, 0.0], [3.0, 1.0, 2.0], R, H)
    free = Problem.build(starts, goals, CRAZYFLIE)
    boxed = Problem.build(starts, goals, CRAZYFLIE, workspace=room)
    guess = altitude_guess(free, 24)
    assert guess[..., 2].min() < room.lo[2]
    settings = QpSettings(eps=1e-7, max_iter=20_000)
    horizon = 1.5 * float(makespan_lower_bound(free.starts, free.goals, 1.0, 2.0))
    out = solve_subproblem(boxed, guess, horizon, settings, 30.0)
    inset = settings.box_inset * R
    assert out.x[1:-1, :, 2].min() >= room.lo[2] + 0.5 * inset


def test_a_plane_off_a_prism_keeps_the_segment_clear() -> None:
    rng = np.random.default_rng(21)
    vertices = np.asarray(PILLAR, dtype=float)
    checked = 0
    for z_span in ((-np.inf, np.inf), (-np.inf, 0.8), (0.9, 1.3), (0.7, np.inf)):
        a = rng.uniform([-1.2, -1.2, 0.0], [1.2, 1.2, 2.0], size=(4000, 3))
        b = a + rng.normal(scale=0.2, size=a.shape)
        normals, offsets, supports = prism_planes(a, b, vertices, z_span, R, H)
        assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
        holds = np.minimum(np.einsum("md,md->m", normals, a), np.einsum("md,md->m", normals, b))
        kept = holds >= offsets + supports
        exact = segments_clearance(a[kept], b[kept], vertices, band(*z_span, H))
        assert np.all(exact >= R - 1e-12)
        checked += int(kept.sum())
    assert checked > 1000


# --- refinement ------------------------------------------------------------------------------


def test_refine_shortens_a_3d_timing_plan() -> None:
    # One robot waits for the other to cross (timing); SCP lets both fly at once.
    problem = Problem.build([[-1, 0, 1.0], [0, -1, 1.1]], [[1, 0, 1.0], [0, 1, 1.1]], CRAZYFLIE)
    first = plan_trajectory(problem, "timing")
    assert first.status is Status.OK and first.plan is not None
    refined = refine_plan(problem, first, PlanOptions(time_limit_s=30.0).with_deadline())
    assert ("refine", "ok") in refined.solver.attempts
    assert refined.solver.method == "timing+scp"
    assert refined.plan is not None and refined.plan.makespan < first.plan.makespan
    assert refined.certificate is not None and refined.certificate.ok


# --- the plane is as it was ------------------------------------------------------------------


def test_planar_scp_is_unchanged() -> None:
    # Horizons are products of the search's factors, so these are exact: the values the planar
    # SCP gave before the 3D rows were added beside it.
    crossing = plan_trajectory(problems.crossing_pair(), "scp")
    assert crossing.status is Status.OK and crossing.extra["guess"] == "straight"
    assert crossing.extra["horizon_factor"] == 1.08
    tunnel = plan_trajectory(problems.tunnel(), "scp")
    assert tunnel.status is Status.OK and tunnel.extra["guess"] == "straight"
    assert tunnel.extra["horizon_factor"] == pytest.approx(1.08 * 1.12, rel=1e-12)
    assert tunnel.plan is not None and tunnel.plan.makespan == pytest.approx(4.2336, rel=1e-12)


@pytest.mark.parametrize("in_a_room", [False, True])
def test_an_antipodal_climb_is_planned_over_its_symmetry(in_a_room: bool) -> None:
    # Eight robots on a circle at z = 1 to the opposite points at z = 2: the turn about the
    # vertical through the centre maps the problem onto itself, so SCP plans one robot per orbit
    # (each lane horizontal, z moving along it) and turns its path into the others; in a room
    # whose floor and ceiling are the starts' and goals' heights too (rows a turn keeps).
    ring = 1.0 * np.column_stack(
        [np.cos(2 * np.pi * np.arange(8) / 8), np.sin(2 * np.pi * np.arange(8) / 8)]
    )
    starts = np.column_stack([ring, np.full(8, 1.0)])
    goals = np.column_stack([-ring, np.full(8, 2.0)])
    room = (
        Workspace.of_room([-1.5, -1.5, 1.0 - H], [1.5, 1.5, 2.0 + H], R, H) if in_a_room else None
    )
    problem = Problem.build(starts, goals, CRAZYFLIE, workspace=room)
    result = plan_trajectory(problem, "scp")
    assert result.status is Status.OK, result.reason
    assert result.extra["guess"] == "roundabout" and result.extra["symmetry"] == 8
    assert result.certificate.ok and result.certificate.min_separation >= 2 * R
    assert result.plan is not None
    z = result.plan.positions[..., 2]
    assert np.allclose(z, z[:, :1])  # every copy at its representative's height
    assert z.min() >= 1.0 - 1e-9 and z.max() <= 2.0 + 1e-9


def test_a_level_problem_in_space_takes_the_planar_horizon() -> None:
    # Crossing columns all at one z: nothing calls for a climb, and the 3D rows (the limit
    # polytope's equator is the planar octagon) allow the horizon the plane does.
    starts, goals = columns(4)
    spatial = plan_trajectory(Problem.build(starts, goals, CRAZYFLIE), "scp")
    planar_robot = RobotLimits(R, 1.0, 2.0)
    planar = plan_trajectory(Problem.build(starts[:, :2], goals[:, :2], planar_robot), "scp")
    assert spatial.status is Status.OK and planar.status is Status.OK
    assert spatial.plan is not None and planar.plan is not None
    assert spatial.plan.makespan == pytest.approx(planar.plan.makespan, rel=1e-12)


def test_the_tracking_bound_of_a_level_plan_is_the_planar_one() -> None:
    # A planar SCP plan lifted to z = 1: the tracker's error is the same on x and y and zero on
    # z, so with H >= R (no stretch) the 3D bound is the plane's; with H < R every error bound
    # counts R / H times in the metric, and the bound is lower.
    planar_problem = problems.crossing_pair()
    result = plan_trajectory(planar_problem, "scp")
    assert result.plan is not None
    planar = check_tracking(planar_problem, result.plan)
    lifted = Plan(
        result.plan.times,
        np.concatenate(
            [result.plan.positions, np.ones((*result.plan.positions.shape[:2], 1))], axis=2
        ),
    )
    starts, goals = lifted.positions[0], lifted.positions[-1]
    for height, same in ((0.3, True), (0.05, False)):
        robot = RobotLimits(planar_problem.robot.radius, 1.0, 2.0, height=height)
        spatial = check_tracking(Problem.build(starts, goals, robot), lifted)
        assert spatial.command == pytest.approx(planar.command, rel=1e-12)
        assert spatial.largest == pytest.approx(planar.largest, rel=1e-12)
        if same:
            assert spatial.min_separation == pytest.approx(planar.min_separation, rel=1e-12)
            assert spatial.margin == pytest.approx(planar.margin, rel=1e-12)
        else:
            assert spatial.min_separation < planar.min_separation


def test_a_linear_3d_plan_by_scp_is_tracked_in_the_metric() -> None:
    # The waypoints are the answer: SCP's tracking margin (pairs in the metric) is what the 3D
    # waypoint integrator then judges.
    starts, goals = columns(3)
    body = scp_request(starts.tolist(), goals.tolist())
    body["planner"]["smoothness"] = "linear"
    out = plan(parse_request(body))
    assert out.status == "ok", out.reason
    assert out.solver is not None and out.solver.method == "scp"
    assert out.trajectory is None and out.validation is not None and out.validation.ok
    assert out.validation.min_separation >= 2 * R
