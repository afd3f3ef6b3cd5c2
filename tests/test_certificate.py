"""The certificate on hand-made plans with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.certificate import accelerations, certify, pair_min_distances
from planner.errors import InvalidInputError
from planner.problem import Obstacle, Plan, Problem, RobotLimits
from planner.roundoff import coordinate_scale, roundoff, separation_floor
from planner.smooth import certify_trajectory, rest_to_rest_plan
from tests.problems import ROBOT, crossing_pair, rectangle


def _plan(times: list[float], positions: list[list[list[float]]]) -> Plan:
    return Plan(times=np.array(times, dtype=float), positions=np.array(positions, dtype=float))


def test_crossing_between_samples_is_rejected() -> None:
    # Waypoints 2 m apart at both ends, yet the two robots meet at the origin mid-segment.
    problem = crossing_pair()
    plan = _plan([0.0, 4.0], [problem.starts.tolist(), problem.goals.tolist()])
    cert = certify(problem, plan)
    assert not cert.ok
    assert cert.min_separation < 1e-9
    assert cert.worst_pair is not None and cert.worst_pair[1:] == (0, 1)
    assert any("robots 0 and 1" in v for v in cert.violations)


def test_slow_separated_plan_is_accepted() -> None:
    problem = Problem.build([[0.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]], ROBOT)
    t = np.linspace(0.0, 4.0, 41)
    s = 0.5 * (1 - np.cos(np.pi * t / 4.0))  # smooth rest to rest, peak speed ~0.39 m/s
    pos = problem.starts[None] + s[:, None, None] * (problem.goals - problem.starts)[None]
    cert = certify(problem, Plan(times=t, positions=pos))
    assert cert.ok, cert.violations
    assert abs(cert.min_separation - 1.0) < 1e-12


def test_speed_limit_is_enforced() -> None:
    problem = Problem.build([[0.0, 0.0], [0.0, 1.0]], [[2.0, 0.0], [2.0, 1.0]], ROBOT)
    plan = _plan([0.0, 1.0], [problem.starts.tolist(), problem.goals.tolist()])
    cert = certify(problem, plan)
    assert not cert.ok
    assert abs(cert.max_speed - 2.0) < 1e-12
    assert any("speed" in v for v in cert.violations)


def test_acceleration_uses_mean_segment_duration_and_rest_padding() -> None:
    # One robot, speeds 0.1 then 0.3 m/s over segments of 1 s and 3 s.
    plan = _plan([0.0, 1.0, 4.0], [[[0.0, 0.0]], [[0.1, 0.0]], [[1.0, 0.0]]])
    acc = accelerations(plan)[:, 0]
    np.testing.assert_allclose(acc, [0.1 / 0.5, 0.2 / 2.0, 0.3 / 1.5])


def test_last_waypoint_must_be_the_goal() -> None:
    problem = Problem.build([[0.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]], ROBOT)
    end = problem.goals.copy()
    end[1, 0] = 0.9
    plan = _plan([0.0, 10.0], [problem.starts.tolist(), end.tolist()])
    cert = certify(problem, plan)
    assert not cert.ok
    assert abs(cert.goal_error - 0.1) < 1e-12
    assert any("goals" in v for v in cert.violations)


def test_obstacle_hit_between_samples_is_rejected() -> None:
    # A thin wall at x = 0; both waypoints are 1 m clear of it, the segment crosses it.
    wall = rectangle(-0.01, -0.5, 0.01, 0.5)
    problem = Problem.build([[-1.0, 0.0], [-1.0, 2.0]], [[1.0, 0.0], [1.0, 2.0]], ROBOT, (wall,))
    plan = _plan([0.0, 10.0], [problem.starts.tolist(), problem.goals.tolist()])
    cert = certify(problem, plan)
    assert not cert.ok
    assert cert.min_clearance == 0.0
    assert any("obstacle" in v for v in cert.violations)


def test_min_separation_is_reported_even_when_nobody_comes_near():
    # 100 robots on a 2 m grid, all moving 1 m up: the pruned search finds no pair within 2R,
    # but the report still gives the true smallest separation (2 m), not infinity.
    import numpy as np

    from planner.certificate import certify
    from planner.problem import Plan, Problem, RobotLimits

    s = np.stack(np.meshgrid(np.arange(10.0), np.arange(10.0)), -1).reshape(-1, 2) * 2.0
    g = s + [0.0, 1.0]
    p = Problem.build(s, g, RobotLimits(0.1, 1.0, 2.0))
    t = np.linspace(0.0, 3.0, 4)
    plan = Plan(t, s[None] + (t / 3.0)[:, None, None] * (g - s)[None])
    cert = certify(p, plan)
    assert abs(cert.min_separation - 2.0) < 1e-9


def test_chunked_obstacle_distances_equal_the_whole_computation(monkeypatch):
    import numpy as np

    from planner import certificate, geometry
    from planner.problem import Obstacle, Plan, Problem, RobotLimits

    a = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    circle = Obstacle.from_points(np.column_stack([5 + np.cos(a), np.sin(a)]))
    rng = np.random.default_rng(3)
    pts = rng.uniform(-1, 8, size=(500, 2))
    whole = geometry.points_polygon_distance(pts, circle.vertices)
    inside = geometry.points_in_polygon(pts, circle.vertices)
    monkeypatch.setattr(geometry, "CHUNK_PAIRS", 1000)
    np.testing.assert_allclose(geometry.points_polygon_distance(pts, circle.vertices), whole)
    np.testing.assert_array_equal(geometry.points_in_polygon(pts, circle.vertices), inside)

    s = np.array([[0.0, -2.0], [0.0, 2.0]])
    g = np.array([[9.0, -2.0], [9.0, 2.0]])
    p = Problem.build(s, g, RobotLimits(0.1, 1.0, 2.0), (circle,))
    t = np.linspace(0, 10, 11)
    plan = Plan(t, s[None] + (t / 10)[:, None, None] * (g - s)[None])
    full = certificate.obstacle_clearance(plan, p)
    monkeypatch.setattr(certificate, "CHUNK_PAIRS", 300)
    assert certificate.obstacle_clearance(plan, p) == full
    assert abs(full - 1.0) < 1e-3  # the robots pass 2 m from the centre of a unit circle


@settings(max_examples=60, deadline=None)
@given(
    st.integers(min_value=2, max_value=80),
    st.integers(min_value=0, max_value=10_000),
    st.sampled_from([0.05, 0.2, 1.0, 5.0]),
)
def test_swept_boxes_keep_every_pair_that_comes_within_reach(n, seed, step):
    # Random one-segment motions, short and long: every pair the all-pairs closest approach puts
    # within reach is among the swept-box candidates.
    from planner.geometry import closest_approach, swept_box_pairs

    rng = np.random.default_rng(seed)
    a = rng.uniform(0.0, 0.5 * np.sqrt(n), (n, 2))
    b = a + rng.normal(0.0, step, (n, 2))
    b[: n // 4] = a[: n // 4]  # some robots stand still
    reach = 0.2
    i, j = np.triu_indices(n, 1)
    d = closest_approach(a[i] - a[j], (b[i] - a[i]) - (b[j] - a[j]))
    near = {(int(p), int(q)) for p, q, x in zip(i, j, d, strict=True) if x < reach}
    found = {(int(p), int(q)) for p, q in swept_box_pairs(a, b, reach)}
    assert near <= found
    assert all(p < q for p, q in found) and len(found) == len(swept_box_pairs(a, b, reach))


def test_swept_boxes_touching_pair_and_infinite_reach():
    from planner.geometry import swept_box_pairs

    # Robot 0 sweeps right to x = 1; robot 1 stands at x = 1.2: exactly 0.2 apart at the end.
    a = np.array([[0.0, 0.0], [1.2, 0.0], [9.0, 9.0]])
    b = np.array([[1.0, 0.0], [1.2, 0.0], [9.0, 9.0]])
    assert swept_box_pairs(a, b, 0.2).tolist() == [[0, 1]]
    assert swept_box_pairs(a, b, 0.1).tolist() == []
    assert len(swept_box_pairs(a, b, np.inf)) == 3


@pytest.mark.parametrize("dense", [0, 10**9], ids=["swept-boxes", "dense"])
def test_pair_search_equals_all_pairs_on_random_plans(monkeypatch, dense):
    # Several segments, 150 robots: the smallest separation and the pair and segment where it
    # happens equal the brute-force all-pairs answer, by the swept-box search and by the dense
    # pass of small swarms alike.
    from planner import certificate
    from planner.certificate import pair_min_distances

    monkeypatch.setattr(certificate, "DENSE_PAIR_SEGMENTS", dense)
    from planner.geometry import closest_approach

    rng = np.random.default_rng(7)
    n, k = 150, 6
    steps = rng.normal(0.0, 0.4, (k + 1, n, 2))
    steps[0] = rng.uniform(0.0, 8.0, (n, 2))  # the starts
    pos = np.cumsum(steps, axis=0)
    plan = Plan(times=np.arange(k + 1, dtype=float), positions=pos)
    i, j = np.triu_indices(n, 1)
    brute = []
    for s in range(k):
        a, b = pos[s], pos[s + 1]
        d = closest_approach(a[i] - a[j], (b[i] - a[i]) - (b[j] - a[j]))
        m = int(np.argmin(d))
        brute.append((float(d[m]), (s, int(i[m]), int(j[m]))))
    best = min(brute)
    got = pair_min_distances(plan, best[0] * 1.5)
    assert got[0] == best[0] and got[1] == best[1]


@pytest.mark.parametrize("n", [2, 3, 30, 64])
def test_closest_pair_by_every_pair_equals_the_k_d_tree(monkeypatch, n):
    # Small sets compare every pair; the answer (distance and pair) is the k-d tree's, duplicate
    # points included.
    from planner import validation

    rng = np.random.default_rng(n)
    pts = rng.uniform(0.0, 3.0, (n, 2))
    pts[-1] = pts[0]  # a duplicate: distance 0, pair (0, n - 1)
    dense = validation.closest_pair(pts)
    monkeypatch.setattr(validation, "DENSE_POINTS", 0)
    tree = validation.closest_pair(pts)
    assert dense == (0.0, 0, n - 1) and tree[0] == 0.0 and {tree[1], tree[2]} == {0, n - 1}
    pts[-1] += 1e-3
    monkeypatch.setattr(validation, "DENSE_POINTS", 64)
    dense = validation.closest_pair(pts)
    monkeypatch.setattr(validation, "DENSE_POINTS", 0)
    assert validation.closest_pair(pts) == pytest.approx(dense)


def test_windows_of_short_segments_find_the_all_pairs_minimum(monkeypatch):
    # A densely sampled plan (many short segments, searched several at a time): the smallest
    # separation and where it happens equal the brute-force all-pairs answer.
    from planner import certificate
    from planner.geometry import closest_approach

    monkeypatch.setattr(certificate, "DENSE_PAIR_SEGMENTS", 0)
    rng = np.random.default_rng(11)
    n, k = 120, 200
    starts = rng.uniform(0.0, 12.0, (n, 2))
    velocity = rng.normal(0.0, 0.5, (n, 2))
    t = np.linspace(0.0, 4.0, k + 1)
    pos = starts[None] + t[:, None, None] * velocity[None]
    plan = Plan(times=t, positions=pos)
    assert len(certificate._windows(pos, 0.6)) < k / 4  # several segments per window
    i, j = np.triu_indices(n, 1)
    rel = pos[:, i] - pos[:, j]
    d = closest_approach(rel[:-1].reshape(-1, 2), np.diff(rel, axis=0).reshape(-1, 2))
    m = int(np.argmin(d))
    brute = (float(d[m]), (m // len(i), int(i[m % len(i)]), int(j[m % len(i)])))
    got = certificate.pair_min_distances(plan, brute[0] * 1.5)
    assert got[0] == pytest.approx(brute[0], abs=1e-12) and got[1] == brute[1]


# --- 2R exactly: only round-off of the coordinates involved is forgiven ------------------------

#: The shortfall issue 22 found in an `ok` plan: 5.1e-7 m at R = 0.3 m (relative 8.6e-7).
SHORTFALL = 8.6e-7


def _passing_pair(radius: float, gap: float, x0: float = 0.0) -> tuple[Problem, Plan]:
    """Two robots passing each other on parallel lines ``gap`` m apart, far from the origin by
    ``x0`` m: the closest approach is ``gap``, mid-segment."""
    robot = RobotLimits(radius=radius, max_speed=1e6, max_accel=1e9)
    s = np.array([[x0 - 10 * radius, 0.0], [x0 + 10 * radius, gap]])
    g = np.array([[x0 + 10 * radius, 0.0], [x0 - 10 * radius, gap]])
    problem = Problem.build(s, g, robot)
    return problem, Plan(times=np.array([0.0, 1.0]), positions=np.stack([s, g]))


@pytest.mark.parametrize("radius", [0.3, 1000.0])
def test_a_planners_shortfall_below_2r_is_rejected(radius: float) -> None:
    # At R = 1000 m the old relative slack of 1e-6 let 2 mm of overlap through.
    problem, plan = _passing_pair(radius, 2 * radius * (1 - SHORTFALL))
    cert = certify(problem, plan)
    assert not cert.ok
    assert any("robots 0 and 1" in v for v in cert.violations)
    smooth = certify_trajectory(problem, rest_to_rest_plan(problem, plan))
    assert not smooth.ok
    assert any("robots 0 and 1" in v for v in smooth.violations)


@pytest.mark.parametrize("x0", [0.0, 1.0e4])
def test_exactly_2r_is_accepted_far_from_the_origin(x0: float) -> None:
    # 0.6 m is not a float: the computed gap rounds, by a few ulps of the coordinates.
    problem, plan = _passing_pair(0.3, 0.6, x0)
    assert certify(problem, plan).ok
    assert certify_trajectory(problem, rest_to_rest_plan(problem, plan)).ok
    # And a shortfall just above the round-off bound is not forgiven, even there.
    scale = coordinate_scale(plan.positions, radius=0.3)
    problem, plan = _passing_pair(0.3, 0.6 - 4 * roundoff(scale), x0)
    assert not certify(problem, plan).ok


def test_obstacle_clearance_below_r_is_rejected() -> None:
    r = 1000.0
    robot = RobotLimits(radius=r, max_speed=1e6, max_accel=1e9)
    y = r * (1 - SHORTFALL)  # the wall's lower edge: 0.86 mm closer than R to the first robot
    wall = Obstacle.from_points([[-100.0, y], [100.0, y], [100.0, 3 * r], [-100.0, 3 * r]])
    s = np.array([[-5e3, 0.0], [-5e3, -5 * r]])
    g = np.array([[5e3, 0.0], [5e3, -5 * r]])
    problem = Problem.build(s, g, robot, (wall,))
    cert = certify(problem, Plan(times=np.array([0.0, 1.0]), positions=np.stack([s, g])))
    assert not cert.ok
    assert any("obstacle" in v for v in cert.violations)


def test_starts_closer_than_2r_by_more_than_round_off_are_refused() -> None:
    with pytest.raises(InvalidInputError, match="closer than 2R"):
        Problem.build([[0.0, 0.0], [0.6 * (1 - 1e-10), 0.0]], [[0.0, 2.0], [1.0, 2.0]], _R03)
    # One ulp short of 0.6 (as 1.8 - 1.2 is) is round-off, and accepted.
    Problem.build([[1.2, 0.0], [1.7999999999999998, 0.0]], [[0.0, 2.0], [1.0, 2.0]], _R03)


_R03 = RobotLimits(radius=0.3, max_speed=0.5, max_accel=2.0)

#: Issue 22's request (coordinates as it gives them): NLP answered `ok` 5.1e-7 m inside 2R.
ISSUE_22_REQUEST = {
    "start": {"points": [[0, 0], [0.6, 0], [1.2, 0], [1.7999999999999998, 0], [2.4, 0], [3, 0]]},
    "target": {"mobius": {"map": "line_to_circle", "margin": 0.01}},
    "robot": {"radius": 0.3, "max_speed": 0.5, "max_accel": 2.0},
    "planner": {"assignment": "keep", "method": "nlp", "time_limit_s": 30.0},
    "obstacles": [
        {"polygon": [[-1.2802, -5.3549], [-1.1802, -5.3549], [-1.1802, 0.4194], [-1.2802, 0.4194]]}
    ],
}


def test_issue_22_nlp_plan_keeps_2r_to_round_off() -> None:
    from api.contract.convert import parse_request
    from api.pipeline import run

    answer = run.plan(parse_request(ISSUE_22_REQUEST))
    assert answer.status == "ok", answer.reason
    scale = coordinate_scale(np.asarray(answer.waypoints), radius=0.3)
    problem = Problem.build(
        np.asarray(answer.waypoints[0]),
        np.asarray(answer.goals),
        _R03,
        (Obstacle.from_points(ISSUE_22_REQUEST["obstacles"][0]["polygon"]),),  # type: ignore[index]
    )
    # Independently: the answer's waypoints, linear in between, keep 2R to round-off.
    plan = Plan(times=np.asarray(answer.times), positions=np.asarray(answer.waypoints))
    sep, _ = pair_min_distances(plan, 0.6)
    assert sep >= separation_floor(0.3, scale)
    assert certify(problem, plan).ok
