"""Obstacles are any simple polygon, convex or not (issue 10, item 1).

Invalid polygons are refused naming the field; starts near an obstacle are refused on every path;
planners pass concave obstacles (an L-shaped wall, a U-bend); and every ``ok`` plan is checked
here independently of the certificate, by dense sampling with shapely's distances.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from api.contract.convert import parse_request, request_from_schema
from planner.certificate import certify, obstacle_clearance
from planner.errors import InvalidInputError
from planner.geometry import points_polygon_distance, segment_polygon_distance
from planner.polygon import convex_pieces, ear_clip, is_convex
from planner.problem import Obstacle, Plan, Problem, RobotLimits, Status
from planner.trajectory import PlanOptions, plan_trajectory
from planner.transformation import plan_transformation
from tests import requests as rq
from tests.problems import ROBOT

STAR = [(0, 3), (-1.7634, -2.4271), (2.8532, 0.9271), (-2.8532, 0.9271), (1.7634, -2.4271)]
L_WALL = [[0, 0], [3, 0], [3, 0.4], [0.4, 0.4], [0.4, 3], [0, 3]]
U_BEND = [[0, 0], [3, 0], [3, 0.4], [0.4, 0.4], [0.4, 2.6], [3, 2.6], [3, 3], [0, 3]]


def dense_clearance(plan: Plan, obstacles: tuple[Obstacle, ...], per_segment: int = 80) -> float:
    """Independent check: the smallest shapely distance from a robot centre to an obstacle over
    dense samples of the linear motion (it can only overestimate the true clearance)."""
    w = plan.positions
    s = np.linspace(0.0, 1.0, per_segment)[None, :, None, None]
    pts = (w[:-1, None] + s[0] * (w[1:] - w[:-1])[:, None]).reshape(-1, 2)
    pts = np.vstack([pts, w[-1]])
    geoms = shapely.points(pts)
    best = math.inf
    for o in obstacles:
        poly = shapely.Polygon(o.vertices)
        shapely.prepare(poly)
        best = min(best, float(shapely.distance(geoms, poly).min()))
    return best


def star_polygon(weights: list[float], radii: list[float], turn: float, centre=(0.0, 0.0)):
    """A polygon whose vertices, in order of angle around ``centre``, are at ``radii``: simple by
    construction, as every angular gap is below pi."""
    w = np.asarray(weights)
    ang = turn + 2 * np.pi * np.cumsum(w) / w.sum()
    r = np.asarray(radii)
    return np.column_stack([centre[0] + r * np.cos(ang), centre[1] + r * np.sin(ang)])


# --- invalid polygons ------------------------------------------------------------------------


def test_self_intersecting_star_is_refused() -> None:
    with pytest.raises(InvalidInputError) as err:
        Obstacle.from_points(STAR, "obstacles[0].polygon")
    assert err.value.field == "obstacles[0].polygon"
    assert "self-intersect" in err.value.reason


def test_the_star_request_of_the_issue_is_refused_not_planned() -> None:
    req = rq.request(
        {"points": [[0, 2.4], [10, 0]]}, {"points": [[0, 2.4], [10, 2]]}, assignment="keep"
    )
    req["robot"]["radius"] = 0.05
    req["obstacles"] = [{"polygon": [list(p) for p in STAR]}]
    with pytest.raises(InvalidInputError) as err:
        plan_transformation(request_from_schema(parse_request(req)))
    assert err.value.field == "obstacles[0].polygon"
    assert "self-intersect" in err.value.reason


@pytest.mark.parametrize(
    ("points", "why"),
    [
        ([[0, 0], [1, 1], [2, 2]], "zero area"),  # collinear
        ([[0, 0], [1, 1], [2, 2], [3, 3], [1, 1]], "zero area"),
        ([[0, 0], [2, 0], [1, 0]], "zero area"),  # a spike
        ([[0, 0], [0, 0], [1, 0]], "distinct"),  # repeated vertices
        ([[1, 1], [1, 1], [1, 1], [1, 1]], "distinct"),
        ([[0, 0], [1, 0], [0, 0], [1, 0]], "distinct"),
        ([[0, 0], [1, 0]], "distinct"),
        ([[0, 0], [1, 1], [1, 0], [0, 1]], "self-intersect"),  # bow tie
        ([[0, 0], [2, 0], [1, 1], [2, 2], [0, 2], [1, 1]], "self-intersect"),  # touches itself
        ([[0, 0], [3, 0], [3, 1], [1, 1], [1, -1], [0, -1]], "self-intersect"),
    ],
)
def test_degenerate_and_invalid_polygons_are_refused(points, why) -> None:
    with pytest.raises(InvalidInputError) as err:
        Obstacle.from_points(points, "obstacles[2].polygon")
    assert err.value.field == "obstacles[2].polygon"
    assert why in err.value.reason


def test_closed_clockwise_ring_is_accepted_counter_clockwise() -> None:
    ring = [list(p) for p in reversed(L_WALL)] + [list(L_WALL[-1])]
    o = Obstacle.from_points(ring, "obstacles[0].polygon")
    assert o.vertices.shape == (6, 2)
    assert shapely.Polygon(o.vertices).exterior.is_ccw
    assert not is_convex(o.vertices)


# --- convex pieces ----------------------------------------------------------------------------


def assert_exact_cover(vertices: np.ndarray, pieces) -> None:
    poly = shapely.Polygon(vertices)
    union = shapely.union_all([shapely.Polygon(p) for p in pieces])
    assert shapely.symmetric_difference(poly, union).area <= 1e-9 * poly.area
    assert sum(shapely.Polygon(p).area for p in pieces) == pytest.approx(poly.area, rel=1e-9)


@pytest.mark.parametrize("points", [L_WALL, U_BEND], ids=["L", "U"])
def test_concave_polygons_split_into_convex_pieces_that_cover_them(points) -> None:
    o = Obstacle.from_points(points)
    assert len(o.convex_parts) >= 2
    assert all(is_convex(p) for p in o.convex_parts)
    assert_exact_cover(o.vertices, o.convex_parts)
    tris = ear_clip(o.vertices)  # the fallback for shapely < 2.1
    assert len(tris) == len(points) - 2
    assert_exact_cover(o.vertices, tris)


def test_random_star_polygons_split_exactly() -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        n = int(rng.integers(4, 30))
        v = star_polygon(
            list(rng.uniform(1, 2, n)), list(rng.uniform(0.2, 2, n)), float(rng.uniform(0, 6))
        )
        o = Obstacle.from_points(v)
        assert all(is_convex(p) for p in o.convex_parts)
        assert_exact_cover(o.vertices, o.convex_parts)
        assert_exact_cover(o.vertices, ear_clip(o.vertices))
        assert convex_pieces(o.vertices)[0].shape[1] == 2


def test_a_thousand_vertex_star_splits_exactly_and_only_when_asked() -> None:
    # Issue 22 item 2: the split took about 0.2 s per 1,000-vertex polygon, for every request,
    # before its deadline started. Now it is made when a planner first needs it (scp, nlp), from
    # GEOS's constrained triangulation read out at once (bench/obstacle_bench.py times it).
    angles = np.linspace(0.0, 2 * np.pi, 1000, endpoint=False)
    radii = np.where(np.arange(1000) % 2 == 0, 1.0, 0.5)
    points = np.c_[radii * np.cos(angles), radii * np.sin(angles)]
    o = Obstacle.from_points(points)
    assert "convex_parts" not in o.__dict__  # reading the request made no pieces
    pieces = o.convex_parts
    assert 500 <= len(pieces) <= 998  # triangles, paired into quadrilaterals where convex
    assert all(is_convex(p) for p in pieces)
    assert_exact_cover(o.vertices, pieces)
    assert o.convex_parts is pieces  # made once


# --- exact distances --------------------------------------------------------------------------


def test_segment_and_point_distances_match_shapely_on_concave_polygons() -> None:
    rng = np.random.default_rng(11)
    for v in (np.array(L_WALL, float), np.array(U_BEND, float)):
        o = Obstacle.from_points(v)
        poly = shapely.Polygon(o.vertices)
        a = rng.uniform(-1, 4, (3000, 2))
        b = a + rng.normal(0, 0.8, (3000, 2))
        want = shapely.distance(shapely.linestrings(np.stack([a, b], axis=1)), poly)
        np.testing.assert_allclose(segment_polygon_distance(a, b, o.vertices), want, atol=1e-12)
        want_pts = shapely.distance(shapely.points(a), poly)
        np.testing.assert_allclose(points_polygon_distance(a, o.vertices), want_pts, atol=1e-12)


def test_certificate_is_exact_in_the_bays_of_concave_obstacles() -> None:
    r = RobotLimits(0.1, 10.0, 100.0)
    wall = Obstacle.from_points(L_WALL)

    # Across the L's inner corner: inside its convex hull, far from the wall; accepted.
    # (Robot 1 stands still far away.)
    def plan_of(a, b):
        return Plan(np.array([0.0, 1.0]), np.array([[a, [6.0, 6.0]], [b, [6.0, 6.0]]]))

    p = Problem.build([[2.0, 1.0], [6.0, 6.0]], [[1.0, 2.0], [6.0, 6.0]], r, (wall,))
    plan = plan_of([2.0, 1.0], [1.0, 2.0])
    want = shapely.distance(shapely.LineString([(2, 1), (1, 2)]), shapely.Polygon(L_WALL))
    assert obstacle_clearance(plan, p) == pytest.approx(want, abs=1e-12)
    assert certify(p, plan).ok
    # Through the corner of the L: both ends clear, the segment enters the wall; refused.
    p = Problem.build([[2.0, 2.0], [6.0, 6.0]], [[-1.0, -1.0], [6.0, 6.0]], r, (wall,))
    cert = certify(p, plan_of([2.0, 2.0], [-1.0, -1.0]))
    assert not cert.ok and cert.min_clearance == 0.0
    assert any("obstacle" in v for v in cert.violations)


# --- starts and goals near obstacles ----------------------------------------------------------


@pytest.mark.parametrize("start", [[0.2, 1.5], [0.45, 1.5], [1.5, 2.55]], ids=["in", "near", "bay"])
def test_start_near_an_obstacle_is_refused_even_when_nothing_moves(start) -> None:
    u = Obstacle.from_points(U_BEND)
    starts = [start, [5.0, 5.0]]
    with pytest.raises(InvalidInputError) as err:
        Problem.build(starts, starts, ROBOT, (Obstacle.from_points([[9, 9], [10, 9], [10, 10]]), u))
    assert err.value.field == "start"
    assert "obstacles[1]" in err.value.reason and "robot 0" in err.value.reason


def test_identity_refuses_a_start_in_an_obstacle_on_a_problem_not_built() -> None:
    u = Obstacle.from_points(U_BEND)
    s = np.array([[0.2, 1.5], [5.0, 5.0]])
    p = Problem(s, s, ROBOT, (u,))  # bypasses Problem.build: the planners check too
    for method in ("identity", "auto"):
        result = plan_trajectory(p, method)
        assert result.status is Status.INFEASIBLE
        assert result.reason and "obstacles[0]" in result.reason


def test_identity_request_with_a_start_in_an_obstacle_is_refused() -> None:
    req = rq.request(rq.polygon(4), {"elementary": {"rotate_deg": 0.0}})
    req["obstacles"] = [{"polygon": U_BEND}]
    req["start"] = {"points": [[0.2, 1.5], [5.0, 5.0], [5.0, 6.0]]}
    with pytest.raises(InvalidInputError) as err:
        plan_transformation(request_from_schema(parse_request(req)))
    assert err.value.field == "start"


def test_a_start_in_the_bay_of_a_u_bend_is_fine_and_still_robots_are_ok() -> None:
    u = Obstacle.from_points(U_BEND)
    s = [[1.5, 1.5], [1.5, 1.0]]
    result = plan_trajectory(Problem.build(s, s, ROBOT, (u,)), "auto")
    assert result.status is Status.OK and result.solver.method == "identity"


@pytest.mark.parametrize("method", ["identity", "straight", "lanes", "scp", "auto"])
def test_goal_inside_a_concave_obstacle_is_infeasible(method) -> None:
    u = Obstacle.from_points(U_BEND)
    s = [[5.0, 1.5], [5.0, 1.0]]
    g = [[0.2, 1.5], [5.0, 1.0]]
    if method == "identity":
        g = s
        p = Problem(np.array(s), np.array([[0.2, 1.5], [5.0, 1.0]]), ROBOT, (u,))
    else:
        p = Problem.build(s, g, ROBOT, (u,))
    if method == "identity":
        with pytest.raises(InvalidInputError):  # the identity does not apply: robot 0 moves
            plan_trajectory(p, method)
        return
    result = plan_trajectory(p, method)
    assert result.status is Status.INFEASIBLE
    assert result.reason and "goal of robot 0" in result.reason


# --- planners around concave obstacles --------------------------------------------------------

CASES = {
    # Around an L-shaped wall: the straight lines cross it.
    "L-around": ([[2, 2], [2.5, 1.5]], [[-1, -1], [-1.5, -0.5]], L_WALL),
    # Out of a U-bend's bay and round its back.
    "U-out": ([[2, 1.5], [2.0, 1.0]], [[-1, 1.5], [-1, 1.0]], U_BEND),
    # Within the convex hulls only: a convex relaxation would shut these robots out.
    "U-bay": ([[1.0, 1.5], [1.0, 1.0]], [[2.8, 1.0], [2.8, 1.5]], U_BEND),
    "L-corner": ([[0.7, 2.5], [2.5, 0.7]], [[2.5, 0.7], [0.7, 2.5]], L_WALL),
}
METHODS = {
    "L-around": ["lanes", "auto", "auto+refine"],
    "U-out": ["lanes", "auto", "auto+refine"],
    "U-bay": ["lanes", "scp", "nlp", "auto", "auto+refine"],
    "L-corner": ["scp", "nlp", "auto", "auto+refine"],  # a swap: lanes cannot order it
}


@pytest.mark.parametrize(
    ("case", "method"), [(c, m) for c, ms in METHODS.items() for m in ms], ids=str
)
def test_planners_pass_concave_obstacles(case, method) -> None:
    s, g, poly = CASES[case]
    obstacles = (Obstacle.from_points(poly),)
    p = Problem.build(s, g, ROBOT, obstacles)
    name, _, refine = method.partition("+")
    result = plan_trajectory(p, name, PlanOptions(time_limit_s=20.0, refine=bool(refine)))
    assert result.status is Status.OK, result.reason
    assert result.certificate.ok
    r = ROBOT.radius
    assert result.certificate.min_clearance >= r * (1 - 1e-6)
    dense = dense_clearance(result.plan, obstacles)
    assert dense >= r * (1 - 1e-6)
    assert result.certificate.min_clearance <= dense + 1e-9  # exact, so never above a sample


# --- property: no ok plan comes closer than R to a random simple polygon ----------------------


def test_no_ok_plan_comes_closer_than_r_to_a_random_simple_polygon() -> None:
    counts: Counter[str] = Counter()
    r = 0.1
    robot = RobotLimits(r, 1.0, 2.0)
    coord = st.floats(-3.5, 3.5, allow_nan=False)
    point = st.tuples(coord, coord)

    @settings(
        max_examples=200,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
    )
    @given(
        n=st.integers(4, 12),
        data=st.data(),
        turn=st.floats(0, 2 * math.pi),
        ends=st.lists(point, min_size=4, max_size=4),
        method=st.sampled_from(["straight", "timing", "lanes", "scp", "auto"]),
    )
    def check(n, data, turn, ends, method) -> None:
        weights = data.draw(st.lists(st.floats(1, 2), min_size=n, max_size=n))
        radii = data.draw(st.lists(st.floats(0.2, 2.0), min_size=n, max_size=n))
        obstacle = Obstacle.from_points(star_polygon(weights, radii, turn))
        pts = np.array(ends, dtype=float)
        assume(points_polygon_distance(pts, obstacle.vertices).min() >= 1.01 * r)
        s, g = pts[:2], pts[2:]
        assume(np.linalg.norm(s[0] - s[1]) >= 2.02 * r and np.linalg.norm(g[0] - g[1]) >= 2.02 * r)
        counts["polygons"] += 1
        counts["concave"] += int(len(obstacle.convex_parts) > 1)
        p = Problem.build(s, g, robot, (obstacle,))
        result = plan_trajectory(p, method, PlanOptions(time_limit_s=5.0))
        if result.plan is None:
            counts["no plan"] += 1
            return
        counts["plans"] += 1
        dense = dense_clearance(result.plan, p.obstacles)
        # The certificate is exact: never more clearance than a sample shows.
        assert result.certificate.min_clearance <= dense + 1e-9
        if result.status is Status.OK:
            counts["ok"] += 1
            assert dense >= r * (1 - 1e-6), (method, obstacle.vertices.tolist(), ends)
        elif dense < r * (1 - 1e-6):
            counts["refused, too close"] += 1

    check()
    print(f"\nrandom simple polygons: {dict(counts)}")
    assert counts["ok"] >= 10 and counts["concave"] >= 10
