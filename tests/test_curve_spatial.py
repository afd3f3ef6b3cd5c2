"""The curve optimiser in three dimensions (issue 21): C2 Bézier curves for ellipsoid robots,
separated in the ellipsoid metric, off the prisms, inside the workspace, within the speed and
acceleration limits (the rows of planner/limit_polytope.py); certified, and through the
pipeline with the default smoothness and "c2"."""

from __future__ import annotations

import time
from functools import cache
from typing import Any

import numpy as np
import pytest

from api.contract.convert import parse_request, trajectory_from_schema
from api.pipeline.run import plan
from planner.bounds import makespan_lower_bound
from planner.certificate import REL_TOL, certify
from planner.prism import band, points_clearance
from planner.problem import Obstacle, Plan, Problem, RobotLimits, Status
from planner.smooth import certify_trajectory, rest_to_rest_plan, smooth_plan
from planner.smooth.optimise import CurveResult, hull_min_norm, optimise_curve, piece_count
from planner.smooth.optimise_spatial import body_support, prism_planes
from planner.smooth.trajectory import Trajectory
from planner.trajectory import plan_trajectory
from planner.workspace import Workspace
from tests.test_curve import joint_jumps

#: A Crazyflie's ellipsoid (0.12 m, 0.3 m), 1 m/s and 2 m/s^2, flying at 1.5 m.
R, H, V, A = 0.12, 0.3, 1.0, 2.0
ROBOT = RobotLimits(R, V, A, height=H)
Z = 1.5
PILLAR = [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]
#: The room whose centres' box is the band 1.35 <= z <= 1.65.
BAND = Workspace.of_room([-3.0, -3.0, 1.35 - H], [3.0, 3.0, 1.65 + H], R, H)
#: A swap on the band's ceiling and floor (0.3 m apart: not enough, 2H is 0.6), passing 0.24 m
#: apart sideways at half-time; a certified linear plan by hand.
BAND_STARTS = np.array([[0.0, 0.0, 1.65], [2.0, 0.0, 1.35]])
BAND_GOALS = np.array([[2.0, 0.0, 1.65], [0.0, 0.0, 1.35]])
BAND_MIDDLE = np.array([[1.0, 0.12, 1.65], [1.0, -0.12, 1.35]])


def at_altitude(points: list[list[float]]) -> np.ndarray:
    return np.column_stack([np.asarray(points, float), np.full(len(points), Z)])


def columns(k: int = 2, gap: float = 0.5, start: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Two columns of ``k`` crossing at right angles through the origin (the bench's, small)."""
    i = np.arange(k)
    travel = 2 * start + (k - 1) * gap
    a0 = np.column_stack([-start - i * gap, np.zeros(k)])
    b0 = np.column_stack([np.zeros(k), -start - i * gap])
    starts, goals = np.vstack([a0, b0]), np.vstack([a0 + [travel, 0.0], b0 + [0.0, travel]])
    return at_altitude(starts.tolist()), at_altitude(goals.tolist())


def build(name: str) -> Problem:
    if name == "swap":
        return Problem.build(at_altitude([[0, 0], [2, 0]]), at_altitude([[2, 0], [0, 0]]), ROBOT)
    if name == "columns":
        return Problem.build(*columns(), ROBOT)
    if name == "prism":  # a block from 1 m to 2 m: over (z >= 2.3), under (<= 0.7) or around
        block = Obstacle.from_points(PILLAR, "obstacles[0].polygon", 1.0, 2.0)
        starts, goals = at_altitude([[-1.5, 0], [-1.5, 0.6]]), at_altitude([[1.5, 0], [1.5, 0.6]])
        return Problem.build(starts, goals, ROBOT, (block,))
    if name in ("band", "unbounded"):
        room = BAND if name == "band" else None
        return Problem.build(BAND_STARTS, BAND_GOALS, ROBOT, workspace=room)
    raise KeyError(name)


@cache
def linear(name: str) -> tuple[Problem, Plan]:
    problem = build(name)
    if name in ("band", "unbounded"):
        by_hand = Plan(np.array([0.0, 1.5, 3.0]), np.stack([BAND_STARTS, BAND_MIDDLE, BAND_GOALS]))
        assert certify(problem, by_hand).ok
        return problem, by_hand
    result = plan_trajectory(problem, "auto")
    assert result.status is Status.OK and result.plan is not None, result.reason
    return problem, result.plan


@cache
def optimised(name: str) -> CurveResult:
    problem, linear_plan = linear(name)
    found = optimise_curve(problem, linear_plan, time.monotonic() + 40.0)
    assert found is not None
    return found


def ellipsoid_distance(d: np.ndarray) -> np.ndarray:
    """The certificates' distance for offsets (..., 3): >= 2R exactly when apart."""
    horizontal = (d[..., 0] ** 2 + d[..., 1] ** 2) / (2 * R) ** 2
    return 2 * R * np.sqrt(horizontal + d[..., 2] ** 2 / (2 * H) ** 2)


def dense(trajectory: Trajectory, samples: int = 20_001) -> np.ndarray:
    return trajectory.evaluate(np.linspace(trajectory.times[0], trajectory.times[-1], samples))


def assert_curve(problem: Problem, found: CurveResult) -> Trajectory:
    """Certified (again, independently), C2, degree 5, within the limits, apart when sampled."""
    traj = found.trajectory
    cert = certify_trajectory(problem, traj)
    assert cert.ok, cert.violations
    assert traj.dim == 3 and traj.degree == 5 and traj.pieces <= 31
    for order in (0, 1, 2):  # C2 exactly: the joints are fixed by the control map
        assert joint_jumps(traj, order) < 1e-9 * (1 + traj.makespan) * 10**order, order
    assert cert.max_speed <= V * (1 + REL_TOL) and cert.max_accel <= A * (1 + REL_TOL)
    t = np.linspace(traj.times[0], traj.times[-1], 4001)
    assert np.linalg.norm(traj.derivative(t, 1), axis=2).max() <= V * (1 + 1e-6)
    assert np.linalg.norm(traj.derivative(t, 2), axis=2).max() <= A * (1 + 1e-6)
    points = dense(traj)
    i, j = np.triu_indices(problem.n, 1)
    assert ellipsoid_distance(points[:, i] - points[:, j]).min() >= 2 * R
    return traj


@pytest.mark.parametrize("name", ["swap", "columns"])
def test_a_3d_curve_is_certified_c2_and_shorter_than_rest_to_rest(name: str) -> None:
    problem, linear_plan = linear(name)
    traj = assert_curve(problem, optimised(name))
    stop = rest_to_rest_plan(problem, linear_plan)
    assert traj.makespan < stop.makespan
    lower = float(makespan_lower_bound(problem.starts, problem.goals, V, A))
    assert traj.makespan < 1.25 * lower  # near the bound, where rest to rest is far off it


def test_a_3d_curve_clears_a_prism() -> None:
    problem, _ = linear("prism")
    traj = assert_curve(problem, optimised("prism"))
    block = problem.obstacles[0]
    clearance = points_clearance(
        dense(traj).reshape(-1, 3), block.vertices, band(block.z_min, block.z_max, H)
    )
    assert clearance.min() >= R


def test_a_3d_curve_keeps_the_workspace_band() -> None:
    problem, linear_plan = linear("band")
    traj = assert_curve(problem, optimised("band"))
    z = dense(traj)[..., 2]
    assert z.min() >= BAND.lo[2] - 1e-9 and z.max() <= BAND.hi[2] + 1e-9
    cp = traj.control_points()
    assert problem.workspace is not None and problem.workspace.margin(cp) >= -1e-9
    assert traj.makespan < rest_to_rest_plan(problem, linear_plan).makespan
    # Without the room the optimiser spreads the pair vertically, out of the band.
    free = optimised("unbounded").trajectory
    heights = free.control_points()[..., 2]
    assert heights.max() > BAND.hi[2] + 1e-3 or heights.min() < BAND.lo[2] - 1e-3


def test_prism_planes_keep_every_point_beyond_them_clear() -> None:
    rng = np.random.default_rng(3)
    vertices = np.asarray(PILLAR, float)
    for z_min, z_max in ((1.0, 2.0), (-np.inf, 2.0), (1.0, np.inf), (-np.inf, np.inf)):
        sets = rng.uniform([-1.5, -1.5, -0.5], [1.5, 1.5, 3.5], size=(400, 6, 3))
        horizontal = rng.normal(size=(400, 5, 2))
        horizontal /= np.linalg.norm(horizontal, axis=2, keepdims=True)
        normals, top = prism_planes(sets, horizontal, vertices, z_min, z_max, R, H)
        assert np.all(np.isfinite(top))
        assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
        if not np.isfinite(z_max):
            assert np.all(normals[:, 2] <= 0.0)
        if not np.isfinite(z_min):
            assert np.all(normals[:, 2] >= 0.0)
        demand = top + body_support(normals, R, H)
        # Points on or beyond each plane, near the prism: all of them clear it.
        probes = rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 3.0], size=(400, 200, 3))
        beyond = np.einsum("mkd,md->mk", probes, normals) >= demand[:, None]
        got = probes[beyond]
        assert got.shape[0] > 1000
        z_range = band(z_min, z_max, H)
        assert points_clearance(got, vertices, z_range).min() >= R - 1e-12


def test_hull_min_norm_finds_a_face_in_space() -> None:
    # The closest point of a triangle facing the origin is inside its face: no vertex or edge.
    tri = np.array([[[1.0, 0.0, 1.0], [-1.0, 1.0, 1.0], [-1.0, -1.0, 1.0]]])
    best, outside = hull_min_norm(tri)
    assert outside[0] and np.allclose(best[0], [0.0, 0.0, 1.0])
    rng = np.random.default_rng(5)
    pts = rng.normal(size=(200, 6, 3)) + rng.normal(scale=3.0, size=(200, 1, 3))
    best, outside = hull_min_norm(pts)
    w = rng.dirichlet(np.ones(6), size=20000)
    for m in range(200):
        dense_min = np.linalg.norm(w @ pts[m], axis=1).min()
        if outside[m]:  # optimal: the hull lies beyond the plane through it, normal to it
            assert np.linalg.norm(best[m]) <= dense_min + 1e-12
            assert (pts[m] @ best[m]).min() >= best[m] @ best[m] * (1 - 1e-9) - 1e-15
        else:  # only a hull that holds the origin is not found outside
            assert dense_min < 0.1


def test_3d_pieces_keep_the_limit_rows_within_budget() -> None:
    from planner.smooth.optimise import CurveSettings

    s = CurveSettings()
    rows = 9 * 48  # hodograph points a piece (degree 5: 5 + 4) times the polytope's rows
    assert piece_count(2.0, 1, s, 3) == s.max_pieces
    for n in (2, 4, 7):  # as many pieces as keep the rows in the aim
        pieces = piece_count(10.0, n, s, 3)
        assert s.spatial_min_pieces <= pieces <= s.max_pieces
        assert pieces * n * rows <= s.spatial_rows
    for n in (10, 20):  # ... but never fewer than the fewest, within the cap
        assert piece_count(10.0, n, s, 3) == s.spatial_min_pieces
        assert s.spatial_min_pieces * n * rows <= s.spatial_max_rows
    assert piece_count(10.0, 30, s, 3) < s.spatial_min_pieces  # declined: too many rows
    assert piece_count(10.0, 30, s, 2) >= s.min_pieces  # the plane's budget is its own


# --- through the pipeline ----------------------------------------------------------------------


def request(smoothness: str | None) -> dict[str, Any]:
    body: dict[str, Any] = {
        "start": {"points": at_altitude([[0, 0], [2, 0]]).tolist()},
        "target": {"points": at_altitude([[2, 0], [0, 0]]).tolist()},
        "robot": {"radius": R, "height": H, "max_speed": V, "max_accel": A},
        "planner": {"assignment": "keep"},
    }
    if smoothness is not None:
        body["planner"]["smoothness"] = smoothness
    return body


@pytest.mark.parametrize("smoothness", [None, "c2"])
def test_a_3d_request_is_certified_and_validated(smoothness: str | None) -> None:
    out = plan(parse_request(request(smoothness)))
    assert out.status == "ok", out.reason
    assert out.certificate is not None and out.certificate.ok
    assert out.validation is not None and out.validation.ok
    assert out.trajectory is not None
    traj = trajectory_from_schema(out.trajectory)
    assert traj.dim == 3
    points = dense(traj)
    assert ellipsoid_distance(points[:, 0] - points[:, 1]).min() >= 2 * R
    if smoothness == "c2":
        for order in (0, 1, 2):
            assert joint_jumps(traj, order) < 1e-6 * (1 + traj.makespan), order
        # the optimiser's curve (its pieces share one duration); rest to rest at the NLP's
        # corners takes about four times the 2.5 s bound
        assert np.allclose(traj.durations, traj.durations[0], rtol=1e-9)
        assert traj.makespan < 2 * 2.5


def test_smooth_plan_optimises_in_3d() -> None:
    problem, linear_plan = linear("swap")
    traj = smooth_plan(problem, linear_plan, "optimise", deadline=time.monotonic() + 20.0)
    assert traj.dim == 3 and certify_trajectory(problem, traj).ok
    assert traj.makespan < rest_to_rest_plan(problem, linear_plan).makespan


def test_a_3d_request_past_a_prism_in_a_room_is_c2_certified_and_validated() -> None:
    body = request("c2")
    body["start"] = {"points": at_altitude([[-1.5, 0.0], [-1.5, 0.6]]).tolist()}
    body["target"] = {"points": at_altitude([[1.5, 0.0], [1.5, 0.6]]).tolist()}
    body["obstacles"] = [{"polygon": PILLAR, "z_min": 1.0, "z_max": 2.0}]
    body["workspace"] = {"min": [-3.0, -3.0, 1.5 - 0.4 - H], "max": [3.0, 3.0, 1.5 + 0.4 + H]}
    out = plan(parse_request(body))
    assert out.status == "ok", out.reason
    assert out.certificate is not None and out.certificate.ok
    assert out.validation is not None and out.validation.ok and out.trajectory is not None
    traj = trajectory_from_schema(out.trajectory)
    for order in (0, 1, 2):
        assert joint_jumps(traj, order) < 1e-6 * (1 + traj.makespan), order
    # the optimiser's curve: its pieces share one duration (rest to rest lasts what each
    # stretch of the linear plan needs), and here it is shorter than the linear plan
    assert traj.pieces >= 6 and np.allclose(traj.durations, traj.durations[0], rtol=1e-9)
    linear_makespan = out.metrics.linear_makespan
    assert linear_makespan is not None and traj.makespan < linear_makespan
    points = dense(traj)
    assert points[..., 2].min() >= 1.1 - 1e-9 and points[..., 2].max() <= 1.9 + 1e-9
    block = Obstacle.from_points(PILLAR, "obstacles[0].polygon", 1.0, 2.0)
    clear = points_clearance(points.reshape(-1, 3), block.vertices, band(1.0, 2.0, H))
    assert clear.min() >= R
