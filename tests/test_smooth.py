"""Smooth plans (planner.smooth): known answers for the time law and the blends, continuity at
every joint, limits and separations checked by dense sampling independently of the certificate,
broken trajectories the certificate must catch, and the real planners' plans smoothed."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from functools import cache

import numpy as np
import pytest

from planner.certificate import certify
from planner.errors import InvalidInputError, TimeLimitError
from planner.formation import Formation
from planner.geometry import points_polygon_distance
from planner.problem import Plan, PlanResult, Problem, Status
from planner.smooth import (
    QUINTIC,
    SEPTIC,
    Trajectory,
    blend_plan,
    certify_trajectory,
    rest_to_rest_plan,
    smooth_plan,
)
from planner.smooth.bezier import split_half
from planner.smooth.certify import hull_polygon_distance, min_squared_distance
from planner.targets import MacroscopicTarget, MobiusTarget
from planner.trajectory import plan_trajectory
from planner.transformation import (
    TransformationRequest,
    plan_transformation,
)
from tests import problems

ROBOT = problems.ROBOT
R = ROBOT.radius
#: Dense samples per second for the independent checks.
DENSE_STEP = 2e-3


# --- independent checks ----------------------------------------------------------------------


def dense_times(traj: Trajectory, step: float = DENSE_STEP) -> np.ndarray:
    return traj.sample_times(step)


def dense_min_separation(traj: Trajectory) -> float:
    p = traj.evaluate(dense_times(traj))
    n = p.shape[1]
    i, j = np.triu_indices(n, 1)
    return float(np.linalg.norm(p[:, i] - p[:, j], axis=2).min())


def check_limits_densely(problem: Problem, traj: Trajectory) -> None:
    t = dense_times(traj)
    speed = np.linalg.norm(traj.velocity(t), axis=2).max()
    accel = np.linalg.norm(traj.acceleration(t), axis=2).max()
    assert speed <= problem.robot.max_speed * (1 + 1e-6), speed
    assert accel <= problem.robot.max_accel * (1 + 1e-6), accel


def check_obstacles_densely(problem: Problem, traj: Trajectory) -> float:
    p = traj.evaluate(dense_times(traj)).reshape(-1, 2)
    best = np.inf
    for o in problem.obstacles:
        best = min(best, float(points_polygon_distance(p, o.vertices).min()))
    return best


def joint_gaps(traj: Trajectory, order: int) -> float:
    """Largest jump of the ``order``-th derivative at the joints (from both sides)."""
    if traj.pieces < 2:
        return 0.0
    c = traj.derivative_coefficients(order)
    t = traj.durations[:-1, None, None]
    end = np.zeros(c.shape[1:3])[None].repeat(traj.pieces - 1, axis=0)
    for k in range(c.shape[3] - 1, -1, -1):
        end = end * t + c[:-1, ..., k]
    return float(np.abs(end - c[1:, ..., 0]).max())


def check_all(problem: Problem, traj: Trajectory, c2: bool) -> None:
    cert = certify_trajectory(problem, traj)
    assert cert.ok, cert.violations
    assert joint_gaps(traj, 0) <= 1e-9
    assert joint_gaps(traj, 1) <= 1e-9
    if c2:
        assert joint_gaps(traj, 2) <= 1e-9
    check_limits_densely(problem, traj)
    dense = dense_min_separation(traj)
    # The certificate's minimum is exact: dense samples can only find the same or more.
    assert dense >= 2 * R * (1 - 1e-6)
    assert cert.min_separation <= dense + 1e-9
    assert dense - cert.min_separation < 1e-3
    if problem.obstacles:
        clearance = check_obstacles_densely(problem, traj)
        assert clearance >= R * (1 - 1e-6)
        assert cert.min_clearance <= clearance + 1e-9  # a lower bound
    assert cert.max_speed >= np.linalg.norm(traj.velocity(dense_times(traj)), axis=2).max() - 1e-9
    # Waypoints sampled from the curve (breakpoints included) certify as a linear plan.
    sampled = traj.sample(traj.sample_times(0.01))
    linear = certify(problem, sampled)
    assert linear.ok, linear.violations


# --- Bézier form -----------------------------------------------------------------------------


def random_trajectory(seed: int, degree: int = 7, pieces: int = 3, n: int = 2) -> Trajectory:
    rng = np.random.default_rng(seed)
    return Trajectory(rng.uniform(0.5, 2.0, pieces), rng.normal(size=(pieces, n, 2, degree + 1)))


def test_control_points_round_trip_and_bound_the_curve() -> None:
    traj = random_trajectory(0)
    cp = traj.control_points()
    assert cp.shape == (3, 2, 8, 2)
    back = Trajectory.from_control_points(traj.durations, cp)
    np.testing.assert_allclose(back.coefficients, traj.coefficients, rtol=1e-9, atol=1e-9)
    # Ends interpolate; every point lies in the control points' box.
    np.testing.assert_allclose(cp[:, :, 0], traj.coefficients[..., 0], atol=1e-12)
    t = dense_times(traj, 0.01)
    p = traj.evaluate(t)
    idx = np.clip(np.searchsorted(traj.times, t, side="right") - 1, 0, traj.pieces - 1)
    assert (p >= cp.min(axis=2)[idx] - 1e-9).all() and (p <= cp.max(axis=2)[idx] + 1e-9).all()


def test_de_casteljau_halves_are_the_same_curve() -> None:
    traj = random_trajectory(1, pieces=1)
    cp = traj.control_points()[0]  # (N, d+1, 2)
    left, right = split_half(cp)
    t = traj.durations[0]
    half = Trajectory(np.array([t / 2, t / 2]), np.zeros((2, 2, 2, 8)))
    half = Trajectory.from_control_points(half.durations, np.stack([left, right]))
    u = np.linspace(0.0, t, 41)
    np.testing.assert_allclose(half.evaluate(u), traj.evaluate(u), atol=1e-9)


def test_padded_coefficients_are_crazyswarms_rows() -> None:
    traj = rest_to_rest_plan(straight_problem(2.0), straight_plan(2.0, 4))
    rows = traj.padded_coefficients()
    assert traj.degree == 5 and rows.shape == (1, 2, 2, 8)
    assert (rows[..., 6:] == 0).all()
    # x(tau) = sum_k x_k tau^k on the piece's own clock.
    tau = 1.3
    x = sum(rows[0, 0, 0, k] * tau**k for k in range(8))
    assert x == pytest.approx(traj.evaluate(np.array([tau]))[0, 0, 0])
    with pytest.raises(InvalidInputError):
        traj.padded_coefficients(4)


def test_trajectory_rejects_bad_input() -> None:
    with pytest.raises(InvalidInputError):
        Trajectory(np.array([1.0]), np.zeros((1, 2, 2, 9)))  # degree 8
    with pytest.raises(InvalidInputError):
        Trajectory(np.array([0.0]), np.zeros((1, 2, 2, 3)))
    with pytest.raises(InvalidInputError):
        Trajectory(np.array([1.0, 1.0]), np.zeros((1, 2, 2, 3)))


# --- known answers ---------------------------------------------------------------------------


def straight_problem(length: float) -> Problem:
    s = np.array([[0.0, 0.0], [0.0, 1.0]])
    return Problem.build(s, s + [length, 0.0], ROBOT)


def straight_plan(length: float, steps: int) -> Plan:
    """Both robots along x, sampled at uneven fractions (all segments one direction in R^4)."""
    f = np.concatenate([[0.0], np.sort(np.random.default_rng(3).uniform(size=steps - 1)), [1.0]])
    s = np.array([[0.0, 0.0], [0.0, 1.0]])
    pos = s[None] + f[:, None, None] * np.array([length, 0.0])
    return Plan(np.linspace(0.0, 5.0, steps + 1), pos)


@pytest.mark.parametrize(
    ("law", "length", "duration"),
    [
        # Speed-limited: T = max s' L / v = 15/8 * 2 = 3.75 s (accel needs sqrt(10/sqrt3) s).
        (QUINTIC, 2.0, 3.75),
        # Accel-limited: T = sqrt(max|s''| L / a) = sqrt(10/sqrt(3) * 0.2 / 2).
        (QUINTIC, 0.2, math.sqrt(10 / math.sqrt(3) * 0.2 / 2)),
        # Septic: 35/16 * 2 = 4.375 s.
        (SEPTIC, 2.0, 4.375),
    ],
)
def test_a_straight_move_is_one_rest_to_rest_piece(law, length, duration) -> None:
    problem = straight_problem(length)
    traj = rest_to_rest_plan(problem, straight_plan(length, 7), law)
    assert traj.pieces == 1 and traj.degree == law.degree
    assert traj.makespan == pytest.approx(duration, rel=1e-12)
    t = dense_times(traj, 1e-4)
    speed = np.linalg.norm(traj.velocity(t), axis=2).max()
    accel = np.linalg.norm(traj.acceleration(t), axis=2).max()
    if length == 2.0:
        assert speed == pytest.approx(1.0, rel=1e-6)  # binding
    else:
        assert accel == pytest.approx(2.0, rel=1e-6)
    check_all(problem, traj, c2=True)


def test_waits_disappear_and_corners_stop() -> None:
    """An L-shaped move with a wait in the middle: two pieces, at rest at the corner."""
    s = np.array([[0.0, 0.0], [3.0, 3.0]])
    pos = np.array([s, s + [1.0, 0.0], s + [1.0, 0.0], s + [1.0, 1.0]])
    problem = Problem.build(s, pos[-1], ROBOT)
    traj = rest_to_rest_plan(problem, Plan(np.array([0.0, 1.0, 2.0, 3.0]), pos))
    assert traj.pieces == 2
    assert traj.makespan == pytest.approx(2 * QUINTIC.duration(1.0, 1.0, 2.0))
    np.testing.assert_allclose(traj.velocity(traj.times), 0.0, atol=1e-12)
    np.testing.assert_allclose(traj.evaluate(traj.times[1:2])[0], pos[1], atol=1e-12)


def test_blend_known_answer() -> None:
    """(0,0) -> (1,0) -> (1,1), one second each: blends of 1/4, 1/2, 1/4 s half-width, so
    5 pieces and 2.5 s; the corner is cut to (1,0) + (-1,1) * h/4 = (0.875, 0.125)."""
    s = np.array([[0.0, 0.0], [5.0, 5.0]])
    pos = np.array([s, s + [1.0, 0.0], s + [1.0, 1.0]])
    problem = Problem.build(s, pos[-1], ROBOT)
    traj = blend_plan(problem, Plan(np.array([0.0, 1.0, 2.0]), pos))
    assert traj.pieces == 5 and traj.degree == 2
    np.testing.assert_allclose(traj.durations, [0.5, 0.25, 1.0, 0.25, 0.5])
    mid = traj.times[2] + 0.5
    np.testing.assert_allclose(traj.evaluate(np.array([mid]))[0, 0], [0.875, 0.125], atol=1e-12)
    a = np.linalg.norm(traj.acceleration(np.array([0.1, mid])), axis=2)[:, 0]
    np.testing.assert_allclose(a, [2.0, math.sqrt(2.0)])
    check_all(problem, traj, c2=False)


def test_smooth_plan_rejects_a_plan_for_other_robots() -> None:
    with pytest.raises(InvalidInputError):
        smooth_plan(problems.cross4(), straight_plan(1.0, 3))


# --- the certificate catches what is wrong ---------------------------------------------------


def crossing(offset: float) -> tuple[Problem, Trajectory]:
    """A along y = 0 from x = -1 to 1, B along x = offset from y = -1 to 1, same time law: with
    w = 2s - 1 the difference is (w - offset, -w), closest |offset| / sqrt(2) at w = offset/2."""
    s = np.array([[-1.0, 0.0], [offset, -1.0]])
    g = np.array([[1.0, 0.0], [offset, 1.0]])
    problem = Problem.build(s, g, ROBOT)
    return problem, rest_to_rest_plan(problem, Plan(np.array([0.0, 1.0]), np.stack([s, g])))


@pytest.mark.parametrize("offset", [0.0, 0.2, 0.5])
def test_crossing_robots_are_caught_with_the_exact_distance(offset: float) -> None:
    problem, traj = crossing(offset)
    cert = certify_trajectory(problem, traj)
    assert cert.min_separation == pytest.approx(offset / math.sqrt(2), abs=1e-9)
    assert cert.ok is (offset / math.sqrt(2) >= 2 * R)
    if not cert.ok:
        assert any("robots 0 and 1" in v for v in cert.violations)
    # Sampling can only miss the closest moment (by at most relative speed * step / 2).
    dense = dense_min_separation(traj)
    assert cert.min_separation <= dense + 1e-12
    assert dense - cert.min_separation < 4.0 * DENSE_STEP


def test_too_fast_and_discontinuous_trajectories_are_caught() -> None:
    problem = straight_problem(2.0)
    traj = rest_to_rest_plan(problem, straight_plan(2.0, 3))
    fast = Trajectory(traj.durations * 0.9, traj.coefficients / 0.9 ** np.arange(6))
    cert = certify_trajectory(problem, fast)
    assert not cert.ok and any("speed" in v for v in cert.violations)
    assert cert.max_speed >= 1.0 / 0.9 * (1 - 1e-6)
    # Two linear pieces joined without matching velocity: C0 but not C1, and not at rest.
    c = np.zeros((2, 2, 2, 2))
    c[0, :, :, 0] = problem.starts
    c[0, :, 0, 1] = 1.0
    c[1, :, :, 0] = problem.starts + [1.0, 0.0]
    c[1, :, 0, 1] = 0.5
    cert = certify_trajectory(problem, Trajectory(np.array([1.0, 2.0]), c))
    assert not cert.ok
    assert any("not C1" in v for v in cert.violations)
    assert any("rest" in v for v in cert.violations)


def test_a_curve_through_a_concave_obstacle_is_caught() -> None:
    """An L-shaped (concave) wall; a blend cuts its inner corner."""
    wall = problems.Obstacle.from_points(
        [[0.3, -1.0], [2.0, -1.0], [2.0, 0.7], [1.7, 0.7], [1.7, -0.7], [0.3, -0.7]]
    )
    s = np.array([[0.0, 0.0], [-3.0, 3.0]])
    pos = np.array([s, s + [1.0, 0.0], s + [1.0, 1.5]])
    problem = Problem.build(s, pos[-1], ROBOT, (wall,))
    plan = Plan(np.array([0.0, 1.0, 2.5]), pos)
    assert certify(problem, plan).ok  # the polyline stays 0.3 m from the wall
    curve = blend_plan(problem, plan)
    cert = certify_trajectory(problem, curve)
    assert cert.ok and cert.min_clearance <= check_obstacles_densely(problem, curve) + 1e-9
    # Now a wall whose inner corner the blend enters.
    tight = problems.Obstacle.from_points(
        [[0.0, 0.15], [0.8, 0.15], [0.8, 1.6], [0.7, 1.6], [0.7, 0.25], [0.0, 0.25]]
    )
    problem = Problem.build(s, pos[-1], ROBOT, (tight,))
    assert check_obstacles_densely(problem, blend_plan(problem, plan)) < R
    cert = certify_trajectory(problem, blend_plan(problem, plan))
    assert not cert.ok and any("obstacle" in v for v in cert.violations)


def test_hull_distance_is_a_lower_bound_on_random_curves() -> None:
    """Soundness of the obstacle bound: never above the true (densely sampled) distance."""
    rng = np.random.default_rng(5)
    poly = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [1.0, 0.5], [0.0, 2.0]])  # concave
    cp = rng.uniform(-1.0, 3.0, size=(300, 6, 2))
    bound = hull_polygon_distance(cp, poly)
    traj = Trajectory.from_control_points(np.ones(300), cp[:, None])
    u = np.linspace(0.0, 1.0, 201)
    for m in range(0, 300, 30):
        pts = Trajectory(traj.durations[m : m + 1], traj.coefficients[m : m + 1]).evaluate(u)
        true = points_polygon_distance(pts.reshape(-1, 2), poly).min()
        assert bound[m] <= true + 1e-12


def test_min_squared_distance_handles_degenerate_polynomials() -> None:
    d = np.zeros((3, 2, 6))
    d[0, :, 0] = [0.3, 0.4]  # constant
    d[1, 0, :2] = [-1.0, 2.0]  # linear, through 0 at u = 1/2
    d[2, 0, :] = [1.0, 0.0, 0.0, 0.0, 0.0, 1e-17]  # leading coefficient at round-off
    value, at = min_squared_distance(d)
    np.testing.assert_allclose(value, [0.25, 0.0, 1.0], atol=1e-15)
    assert at[1] == pytest.approx(0.5)


def test_an_expired_deadline_raises() -> None:
    problem, traj = crossing(0.5)
    with pytest.raises(TimeLimitError):
        certify_trajectory(problem, traj, deadline=time.monotonic() - 1.0)


# --- the real planners' plans ----------------------------------------------------------------


def exchange30() -> tuple[Problem, PlanResult]:
    """A random exchange: 30 robots in a 5 m box go to each other's places (keep)."""
    rng = np.random.default_rng(5)
    pts: list[np.ndarray] = []
    while len(pts) < 30:
        p = rng.uniform(0.0, 5.0, 2)
        if all(np.linalg.norm(p - q) >= 3 * R for q in pts):
            pts.append(p)
    s = np.array(pts)
    problem = Problem.build(s, s[rng.permutation(30)], ROBOT)
    return problem, plan_trajectory(problem, "auto")


def antipodal20() -> tuple[Problem, PlanResult]:
    problem = problems.antipodal(20)
    return problem, plan_trajectory(problem, "auto")


def corridor6() -> tuple[Problem, PlanResult]:
    """A hexagon (radius 0.6 m) through a 1 m corridor between two walls."""
    walls = (
        problems.rectangle(-0.5, 0.5, 0.5, 2.5),
        problems.rectangle(-0.5, -2.5, 0.5, -0.5),
    )
    s = Formation(6, 0.6, centroid=(-2.5, 0.0)).positions()
    g = Formation(6, 0.6, centroid=(2.5, 0.0)).positions()
    problem = Problem.build(s, g, ROBOT, walls)
    return problem, plan_trajectory(problem, "auto")


def mobius17() -> tuple[Problem, PlanResult]:
    req = TransformationRequest(
        start=Formation(17, 1.0).positions(), target=MobiusTarget(), robot=ROBOT
    )
    res = plan_transformation(req)
    return res.problem, res.result


def macro6() -> tuple[Problem, PlanResult]:
    f = Formation(6, 1.0)
    req = TransformationRequest(
        start=f.positions(),
        start_formation=f,
        target=MacroscopicTarget(("auto", 0.0)),
        robot=ROBOT,
    )
    res = plan_transformation(req)
    return res.problem, res.result


CASES: dict[str, Callable[[], tuple[Problem, PlanResult]]] = {
    "exchange30": exchange30,
    "antipodal20": antipodal20,
    "corridor6": corridor6,
    "mobius17": mobius17,
    "macro6": macro6,
}


@cache
def planned(name: str) -> tuple[Problem, PlanResult]:
    problem, result = CASES[name]()
    assert result.status is Status.OK, result.reason
    return problem, result


@pytest.mark.parametrize("name", list(CASES))
def test_real_plans_smooth_and_certify(name: str) -> None:
    problem, result = planned(name)
    assert result.plan is not None
    traj = smooth_plan(problem, result.plan)
    started = time.perf_counter()
    cert = certify_trajectory(problem, traj)
    elapsed = time.perf_counter() - started
    assert cert.ok, cert.violations
    check_all(problem, traj, c2=traj.degree >= 5)
    assert traj.degree <= 7
    print(
        f"\n{name}: linear {result.plan.makespan:.3f} s ({result.solver.method}), smooth "
        f"{traj.makespan:.3f} s, {traj.pieces} pieces of degree {traj.degree}, "
        f"certify {elapsed * 1e3:.1f} ms"
    )


@pytest.mark.parametrize("name", list(CASES))
def test_smooth_certified_is_smooth_plan_with_its_own_certificate(name: str) -> None:
    """The pipeline's one-pass entry point returns what smooth_plan does, and the certificate
    it carries is the one certify_trajectory gives that trajectory."""
    from planner.smooth import smooth_certified

    problem, result = planned(name)
    assert result.plan is not None
    traj, cert = smooth_certified(problem, result.plan)
    again = smooth_plan(problem, result.plan)
    assert traj.makespan == again.makespan and traj.pieces == again.pieces
    assert cert == certify_trajectory(problem, traj)


@pytest.mark.parametrize("name", list(CASES))
def test_pruned_pair_minima_equal_every_candidate_solved(name: str) -> None:
    """Skipping pairs whose Bernstein lower bound is above their piece's smallest end value
    leaves every piece's minimum exactly what solving every candidate pair gives."""
    from planner.smooth import certify as sc

    problem, result = planned(name)
    assert result.plan is not None
    for traj in (smooth_plan(problem, result.plan), smooth_plan(problem, result.plan, "stop")):
        reach = 4.0 * problem.robot.radius
        cp = traj.control_points()
        triples = sc._piece_candidates(cp.min(axis=2), cp.max(axis=2), reach)
        p, i, j = triples.T
        scale = traj.durations[:, None] ** np.arange(traj.degree + 1)
        diff = (traj.coefficients[p, i] - traj.coefficients[p, j]) * scale[p, None]
        d2, _ = sc.min_squared_distance(diff)
        brute = np.full(traj.pieces, np.inf)
        np.minimum.at(brute, p, d2)
        got = sc.piece_separations(traj, reach)
        assert np.allclose(got, np.sqrt(brute), rtol=1e-12, atol=0.0)


@pytest.mark.parametrize("name", list(CASES))
def test_stopping_keeps_the_linear_plans_separation_exactly(name: str) -> None:
    """The baseline visits only configurations of the linear plan: same minimum separation."""
    problem, result = planned(name)
    assert result.plan is not None
    traj = smooth_plan(problem, result.plan, "stop")
    cert = certify_trajectory(problem, traj)
    assert cert.min_separation == pytest.approx(result.certificate.min_separation, abs=1e-9)
    if problem.obstacles:
        assert cert.min_clearance == pytest.approx(result.certificate.min_clearance, abs=1e-9)
    check_all(problem, traj, c2=True)


def test_the_kd_tree_pruning_finds_the_same_closest_pair(monkeypatch) -> None:
    import planner.smooth.certify as smooth_certify

    problem, result = planned("antipodal20")
    assert result.plan is not None
    traj = smooth_plan(problem, result.plan)
    every_pair = certify_trajectory(problem, traj)
    monkeypatch.setattr(smooth_certify, "ALL_PAIRS_MAX", 0)
    pruned = certify_trajectory(problem, traj)
    assert pruned.ok and pruned.min_separation == every_pair.min_separation


def test_a_still_plan_stays_still() -> None:
    s = np.array([[0.0, 0.0], [1.0, 0.0]])
    problem = Problem.build(s, s, ROBOT)
    traj = smooth_plan(problem, Plan(np.array([0.0, 1.0]), np.stack([s, s])))
    assert traj.pieces == 1 and traj.makespan == 1.0
    cert = certify_trajectory(problem, traj)
    assert cert.ok and cert.max_speed == 0.0 and cert.min_separation == pytest.approx(1.0)


def test_smooth_plan_honours_the_deadline() -> None:
    problem, result = planned("antipodal20")
    assert result.plan is not None
    with pytest.raises(TimeLimitError):
        smooth_plan(problem, result.plan, deadline=time.monotonic() - 1.0)
    with pytest.raises(InvalidInputError):
        smooth_plan(problem, result.plan, "splines")  # type: ignore[arg-type]
