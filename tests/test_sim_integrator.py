"""The plan-tracking integrator catches what a waypoint-only check can miss."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.problem import Obstacle, Plan, Problem, RobotLimits
from planner.trajectory.profile import trapezoid_samples
from sim.integrator import simulate_plan
from tests.stepping_reference import min_pair_distance

ROBOT = RobotLimits(radius=0.1, max_speed=1.0, max_accel=2.0)


def trapezoid_plan(starts: np.ndarray, goals: np.ndarray, count: int = 21) -> Plan:
    """Straight synchronised lines under one rest-to-rest trapezoidal profile."""
    length = float(np.linalg.norm(goals - starts, axis=1).max())
    t, s = trapezoid_samples(length, ROBOT.max_speed, ROBOT.max_accel, count)
    frac = np.clip(s / length, 0.0, 1.0)
    return Plan(times=t, positions=starts[None] + frac[:, None, None] * (goals - starts)[None])


def test_good_parallel_plan_passes():
    starts = np.array([[0.0, 0.0], [0.0, 1.0]])
    goals = starts + [3.0, 0.0]
    report = simulate_plan(Problem.build(starts, goals, ROBOT), trapezoid_plan(starts, goals))
    assert report.ok, report.violations
    assert report.arrived
    assert report.reference_min_separation == pytest.approx(1.0)
    assert report.min_separation > 0.99
    assert report.plan_max_speed <= ROBOT.max_speed * (1 + 1e-9)
    assert math.isinf(report.min_clearance)
    d = report.to_dict()
    assert d["ok"] is True and d["min_clearance"] is None and d["violations"] == []


def test_swap_through_each_other_between_two_waypoints_is_caught():
    # Far apart at both waypoints (t = 0 and t = 1); they pass through each other at t = 0.5.
    starts = np.array([[0.0, 0.0], [1.0, 0.0]])
    goals = starts[::-1].copy()
    plan = Plan(times=np.array([0.0, 1.0]), positions=np.stack([starts, goals]))
    assert np.linalg.norm(plan.positions[0, 0] - plan.positions[0, 1]) >= 2 * ROBOT.radius
    assert np.linalg.norm(plan.positions[1, 0] - plan.positions[1, 1]) >= 2 * ROBOT.radius
    report = simulate_plan(Problem.build(starts, goals, ROBOT), plan)
    assert not report.ok
    assert report.reference_min_separation < 1e-9
    assert any("plan brings robots 0 and 1" in v for v in report.violations)


def test_speed_limit_violation_is_caught():
    starts = np.array([[0.0, 0.0], [0.0, 1.0]])
    goals = starts + [3.0, 0.0]
    plan = Plan(times=np.array([0.0, 1.0]), positions=np.stack([starts, goals]))  # 3 m/s
    report = simulate_plan(Problem.build(starts, goals, ROBOT), plan)
    assert not report.ok
    assert report.plan_max_speed == pytest.approx(3.0)
    assert any("exceeds max_speed" in v for v in report.violations)


def test_last_waypoint_not_goal_is_caught():
    starts = np.array([[0.0, 0.0], [0.0, 1.0]])
    goals = starts + [3.0, 0.0]
    short = starts + [2.5, 0.0]
    plan = trapezoid_plan(starts, short)
    report = simulate_plan(Problem.build(starts, goals, ROBOT), plan)
    assert not report.ok
    assert not report.arrived
    assert report.goal_error == pytest.approx(0.5)
    assert any("last waypoint" in v for v in report.violations)


def test_obstacle_touched_between_waypoints_is_caught():
    starts = np.array([[0.0, 0.0], [0.0, 2.0]])
    goals = starts + [4.0, 0.0]
    wall = Obstacle.from_points([[1.9, -0.05], [2.1, -0.05], [2.1, 0.05], [1.9, 0.05]])
    problem = Problem.build(starts, goals, ROBOT, (wall,))
    report = simulate_plan(problem, trapezoid_plan(starts, goals, count=3))
    assert not report.ok
    assert report.reference_min_clearance == pytest.approx(0.0)


def test_min_pair_distance_matches_closed_form_with_pruning():
    rng = np.random.default_rng(0)
    n = 150  # above the all-pairs threshold, so the k-d tree pruning is exercised
    start = rng.uniform(0, 30, size=(n, 2))
    end = start + rng.normal(scale=0.3, size=(n, 2))
    path = np.stack([start + s * (end - start) for s in np.linspace(0, 1, 5)])
    d, _ = min_pair_distance(path)
    i, j = np.triu_indices(n, 1)
    rel = path[:, i] - path[:, j]
    brute = np.linalg.norm(
        rel[0][None] + np.linspace(0, 1, 401)[:, None, None] * (rel[-1] - rel[0])[None], axis=2
    ).min()
    assert d == pytest.approx(brute, abs=1e-3)
    assert d <= brute + 1e-12


def test_large_swarm_runs():
    xx, yy = np.meshgrid(np.arange(20), np.arange(10))
    starts = np.c_[xx.ravel(), yy.ravel()] * 0.5
    goals = starts + [4.0, 1.0]
    report = simulate_plan(Problem.build(starts, goals, ROBOT), trapezoid_plan(starts, goals, 31))
    assert report.ok, report.violations
    assert report.min_separation == pytest.approx(0.5, abs=1e-6)


def test_headless_sim_modules_do_not_import_matplotlib():
    import subprocess
    import sys

    code = (
        "import sys, sim.integrator, sim.particles, sim.scenes, sim.fig5, api.cli.sim\n"
        "print('matplotlib' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_sim_imports_planner_only():
    # sim/ sits on the core: importing every sim module must bring in no part of the service.
    import subprocess
    import sys

    code = (
        "import importlib, pkgutil, sys, sim\n"
        "names = [m.name for m in pkgutil.walk_packages(sim.__path__, 'sim.')]\n"
        "for name in names:\n"
        "    importlib.import_module(name)\n"
        "print(len(names))\n"
        "print(sorted(m for m in sys.modules if m == 'api' or m.startswith('api.')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    count, api_modules = out.stdout.strip().splitlines()
    assert int(count) >= 10  # every module, the scenes package's included
    assert api_modules == "[]"


def test_smooth_feedforward_tracks_better_than_segment_velocity():
    starts = np.array([[0.0, 0.0], [0.0, 1.0]])
    goals = starts + [3.0, 0.0]
    problem = Problem.build(starts, goals, ROBOT)
    plan = trapezoid_plan(starts, goals)
    smooth = simulate_plan(problem, plan, feedforward="smooth")
    segment = simulate_plan(problem, plan, feedforward="segment")
    assert smooth.ok and segment.ok
    assert smooth.tracking_error < 0.5 * segment.tracking_error
    assert smooth.max_accel <= ROBOT.max_accel * (1 + 1e-9)  # saturated, never above the limit
    with pytest.raises(ValueError):
        simulate_plan(problem, plan, feedforward="bogus")


def test_a_plan_too_long_to_simulate_stably_is_not_ok_for_the_stepping_reference():
    # Two robots 1 m apart take 1e300 s to move 1 m: within every limit, but no stable step
    # exists for 20 000 steps; the stepping reference must say so rather than call it ok. The
    # exact integrator (simulate_plan) validates it: its cost does not depend on the duration.
    from tests.stepping_reference import simulate_stepping

    s = np.array([[0.0, 0.0], [1.0, 0.0]])
    g = s + [0.0, 1.0]
    problem = Problem.build(s, g, RobotLimits(0.1, 1.0, 2.0))
    plan = Plan(np.array([0.0, 1e300]), np.stack([s, g]))
    report = simulate_stepping(problem, plan)
    assert not report.ok
    assert any("too long to simulate" in v for v in report.violations)
    exact = simulate_plan(problem, plan)
    assert exact.ok, exact.violations


def _two_robots_far(v: float, a: float, length: float) -> dict[str, object]:
    """Two robots 2 m apart moving ``length`` m in y under slow limits (issue 10, item 4)."""
    return {
        "start": {"points": [[0, 0], [2, 0]]},
        "target": {"points": [[0, length], [2, length]]},
        "robot": {"radius": 0.1, "max_speed": v, "max_accel": a},
    }


@pytest.mark.parametrize(
    ("v", "a", "length"), [(0.5, 0.1, 30.0), (1.0, 0.1, 10.0), (5.0, 0.1, 50.0)]
)
def test_slow_accelerations_settle_in_a_window_that_scales_with_the_limits(v, a, length):
    from api.contract.convert import parse_request
    from api.pipeline.run import plan

    out = plan(parse_request(_two_robots_far(v, a, length)))
    assert out.status == "ok", out.reason
    assert out.validation is not None and out.validation.ok is True
    # The window is the time to stop from the plan's fastest motion, plus the loop's settling.
    plan_speed = out.validation.plan_max_speed
    assert out.validation.settle_time == pytest.approx(plan_speed / a + 8.0 / math.sqrt(25.0))


def test_the_pipeline_runs_the_integrator_once_for_the_winning_plan(monkeypatch):
    import sim.integrator
    from api.contract.convert import parse_request
    from api.pipeline.run import plan

    calls = []
    real = sim.integrator.simulate_trajectory  # plans are smooth by default

    def counted(*args, **kwargs):
        calls.append(args[1])
        return real(*args, **kwargs)

    monkeypatch.setattr(sim.integrator, "simulate_trajectory", counted)
    out = plan(parse_request(_two_robots_far(1.0, 2.0, 3.0)))
    assert out.status == "ok" and out.validation.ok is True
    assert len(calls) == 1


def test_position_correction_is_the_pd_term_until_it_saturates():
    from sim.integrator import position_correction

    kp, kd, a = 25.0, 10.0, 0.1
    switch = a / (kp / kd) ** 2
    small = np.array([[0.5 * switch, 0.0], [0.0, -switch]])
    np.testing.assert_allclose(position_correction(small, kp, kd, a), kp * small)
    # Continuous at the switch, and beyond it the braking speed sqrt(2 a (e - switch / 2)).
    eps = 1e-9
    at = position_correction(np.array([[switch + eps, 0.0]]), kp, kd, a)[0, 0]
    assert at == pytest.approx(kp * switch, rel=1e-6)
    far = position_correction(np.array([[0.0, 2.0]]), kp, kd, a)[0]
    assert far[0] == 0.0
    assert far[1] == pytest.approx(kd * math.sqrt(2 * a * (2.0 - 0.5 * switch)))


def test_the_settle_window_follows_the_plan_speed_and_the_acceleration_limit():
    starts = np.array([[0.0, 0.0], [0.0, 1.0]])
    goals = starts + [3.0, 0.0]
    plan = trapezoid_plan(starts, goals)
    report = simulate_plan(Problem.build(starts, goals, ROBOT), plan)
    assert report.settle_time == pytest.approx(report.plan_max_speed / ROBOT.max_accel + 1.6)
    assert (
        simulate_plan(Problem.build(starts, goals, ROBOT), plan, settle_time=0.5).settle_time == 0.5
    )
