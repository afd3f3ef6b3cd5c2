"""The exact per-segment integrator against the stepping reference, its cost, and smooth plans."""

from __future__ import annotations

import time

import numpy as np
import pytest

from planner.problem import Obstacle, Plan, Problem, RobotLimits
from planner.smooth import certify_trajectory, smooth_plan
from planner.trajectory import PlanOptions, plan_trajectory
from planner.trajectory.profile import trapezoid_samples
from sim.integrator import simulate_plan_exact as simulate_plan
from sim.integrator import simulate_trajectory
from sim.integrator.propagation import particular, propagator
from tests.stepping_reference import simulate_stepping

ROBOT = RobotLimits(radius=0.1, max_speed=1.0, max_accel=2.0)


def _trapezoid(starts: np.ndarray, goals: np.ndarray, count: int = 21) -> Plan:
    length = float(np.linalg.norm(goals - starts, axis=1).max())
    t, s = trapezoid_samples(length, ROBOT.max_speed, ROBOT.max_accel, count)
    frac = np.clip(s / length, 0.0, 1.0)
    return Plan(times=t, positions=starts[None] + frac[:, None, None] * (goals - starts)[None])


def _polygon(n: int, radius: float) -> np.ndarray:
    ang = 2 * np.pi * np.arange(n) / n
    return radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)


def _plans() -> list[tuple[str, Problem, Plan]]:
    out = []
    s = np.array([[0.0, 0.0], [0.0, 1.0]])
    out.append(("parallel", Problem.build(s, s + [3.0, 0.0], ROBOT), _trapezoid(s, s + [3.0, 0.0])))
    s = _polygon(8, 1.0)
    problem = Problem.build(s, -s, ROBOT)
    result = plan_trajectory(problem, "auto", PlanOptions(time_limit_s=20.0))
    assert result.plan is not None
    out.append(("antipodal8", problem, result.plan))
    s = _polygon(6, 1.0)
    g = s * 1.6 + [0.5, 0.2]
    out.append(("spread", Problem.build(s, g, ROBOT), _trapezoid(s, g, 9)))
    return out


@pytest.mark.parametrize("name", ["parallel", "antipodal8", "spread"])
def test_exact_and_stepping_agree_on_tracking_error_and_separation(name: str) -> None:
    _, problem, plan = next(p for p in _plans() if p[0] == name)
    old = simulate_stepping(problem, plan, dt=1e-3)  # fine steps: Euler's own error is small
    new = simulate_plan(problem, plan)
    assert new.ok == old.ok
    assert new.tracking_error == pytest.approx(old.tracking_error, rel=0.15, abs=1e-4)
    assert new.reference_min_separation == pytest.approx(old.reference_min_separation, abs=1e-9)
    # The tracked separation is a sound lower bound: at most the stepped one, within the errors.
    assert new.min_separation <= old.min_separation + 1e-6
    # (the per-segment error bound |p| + |free response| can be ~10x the sampled error where the
    # two cancel; see the report)
    assert new.min_separation >= old.min_separation - 0.15
    assert new.final_goal_error == pytest.approx(old.final_goal_error, abs=1e-3)


@pytest.mark.parametrize("name", ["parallel", "antipodal8", "spread"])
def test_a_saturating_plan_agrees_with_fine_stepping(name: str) -> None:
    # At 0.6 x max_accel the command saturates on 28-51 % of robot-time: most of the motion
    # goes through the vectorised fallback (stepped at 0.1 / sqrt(kp), exact in between).
    _, problem, plan = next(p for p in _plans() if p[0] == name)
    old = simulate_stepping(problem, plan, dt=1e-3, accel_factor=0.6)
    new = simulate_plan(problem, plan, accel_factor=0.6)
    assert new.saturated_fraction > 0.2
    assert new.ok == old.ok
    assert new.saturated_fraction == pytest.approx(old.saturated_fraction, abs=0.02)
    assert new.tracking_error == pytest.approx(old.tracking_error, rel=0.1)
    # A lower bound, up to the two Euler discretisations' difference (0.02 s against 1e-3 s).
    assert new.min_separation <= old.min_separation + 1e-3
    assert new.min_separation >= old.min_separation - 0.15
    assert new.final_goal_error == pytest.approx(old.final_goal_error, abs=1e-3)


def test_cost_does_not_grow_with_the_duration() -> None:
    s = _polygon(6, 1.0)
    g = s * 1.6
    problem = Problem.build(s, g, ROBOT)
    plan = _trapezoid(s, g, 15)
    counts = []
    for factor in (100.0, 1e4):
        slow = Plan(times=plan.times * factor, positions=plan.positions)
        report = simulate_plan(problem, slow)
        assert report.ok, report.violations
        counts.append(report.steps)
    # One exact interval per half segment plus the settle window: the same for any duration.
    assert counts[0] == counts[1] == 2 * (len(plan.times) - 1) + 1


def test_a_very_long_plan_is_validated() -> None:
    # 1e300 s to move 1 m: within every limit; the stepping integrator had to give up.
    s = np.array([[0.0, 0.0], [1.0, 0.0]])
    problem = Problem.build(s, s + [0.0, 1.0], ROBOT)
    report = simulate_plan(problem, Plan(np.array([0.0, 1e300]), np.stack([s, s + [0.0, 1.0]])))
    assert report.ok, report.violations
    assert report.steps <= 10


def test_the_free_response_and_the_particular_solution_are_exact() -> None:
    kp, kd = 25.0, 10.0
    # exp(A t) against a fine matrix-exponential series.
    from scipy.linalg import expm

    a = np.array([[0.0, 1.0], [-kp, -kd]])
    for t in (0.0, 0.05, 0.7, 3.0):
        np.testing.assert_allclose(propagator(np.array([t]), kp, kd)[0], expm(a * t), atol=1e-12)
    for gains in ((25.0, 12.0), (25.0, 6.0)):  # over- and underdamped
        a = np.array([[0.0, 1.0], [-gains[0], -gains[1]]])
        np.testing.assert_allclose(
            propagator(np.array([0.3]), *gains)[0], expm(a * 0.3), atol=1e-12
        )
    f = np.array([1.0, -2.0, 0.5])
    p = particular(f, kp, kd)
    lhs = np.zeros(3)
    lhs += kp * p
    lhs[:2] += kd * p[1:] * np.arange(1, 3)
    lhs[:1] += p[2:] * 2.0
    np.testing.assert_allclose(lhs, f)


def test_a_concave_obstacle_is_judged_by_the_polygon_not_its_hull() -> None:
    # A U-shaped wall; the robots pass through its notch, inside the hull but clear of the wall.
    u_shape = Obstacle.from_points(
        [
            [-1.0, -1.0],
            [1.0, -1.0],
            [1.0, 1.0],
            [0.5, 1.0],
            [0.5, -0.5],
            [-0.5, -0.5],
            [-0.5, 1.0],
            [-1.0, 1.0],
        ]
    )
    s = np.array([[0.0, 1.5], [3.0, 1.5]])
    g = np.array([[0.0, 0.2], [3.0, 0.2]])
    problem = Problem.build(s, g, ROBOT, (u_shape,))
    plan = _trapezoid(s, g)
    report = simulate_plan(problem, plan)
    assert report.ok, report.violations
    assert report.reference_min_clearance == pytest.approx(0.5, abs=1e-9)
    old = simulate_stepping(problem, plan)
    assert old.ok and old.reference_min_clearance == pytest.approx(0.5, abs=1e-9)


@pytest.mark.parametrize("method", ["stop", "blend"])
def test_the_certificates_separation_gives_the_same_verdict(method: str) -> None:
    """Given the curve's certified minimum, the tracked separation is that minus twice the
    tracking error: the same verdict and, within that error, the same tracked separation as
    measuring every piece; a known minimum too small for the quick bound is measured again."""
    s = _polygon(8, 1.0)
    problem = Problem.build(s, -s, ROBOT)
    result = plan_trajectory(problem, "auto", PlanOptions(time_limit_s=20.0))
    assert result.plan is not None
    trajectory = smooth_plan(problem, result.plan, method)
    cert = certify_trajectory(problem, trajectory)
    if not cert.ok:
        pytest.skip("this construction does not certify here")
    measured = simulate_trajectory(problem, trajectory)
    quick = simulate_trajectory(
        problem, trajectory, curve_separation=(cert.min_separation, cert.worst_pair)
    )
    assert quick.ok == measured.ok
    assert quick.reference_min_separation == cert.min_separation
    assert quick.min_separation == pytest.approx(measured.min_separation, abs=1e-9)
    assert quick.min_separation <= measured.min_separation + 1e-12
    too_small = simulate_trajectory(problem, trajectory, curve_separation=(0.0, None))
    assert too_small.min_separation == measured.min_separation and too_small.ok == measured.ok


@pytest.mark.parametrize("method", ["stop", "blend"])
def test_a_certified_smooth_plan_is_tracked_exactly(method: str) -> None:
    s = _polygon(8, 1.0)
    problem = Problem.build(s, -s, ROBOT)
    result = plan_trajectory(problem, "auto", PlanOptions(time_limit_s=20.0))
    assert result.plan is not None
    trajectory = smooth_plan(problem, result.plan, method)
    if not certify_trajectory(problem, trajectory).ok:
        pytest.skip("this construction does not certify here")
    report = simulate_trajectory(problem, trajectory, deadline=time.monotonic() + 60.0)
    assert report.ok, report.violations
    assert report.tracking_error < 1e-3 * ROBOT.radius
    assert report.min_separation >= 2 * ROBOT.radius * (1 - 1e-3)
    assert report.max_accel <= ROBOT.max_accel * (1 + 1e-6)
    assert report.plan_max_speed <= ROBOT.max_speed * (1 + 1e-6)
    assert report.saturated_fraction == 0.0


def test_a_smooth_plan_over_the_limits_or_past_its_deadline_is_not_ok() -> None:
    s = np.array([[0.0, 0.0], [0.0, 1.0]])
    problem = Problem.build(s, s + [3.0, 0.0], ROBOT)
    trajectory = smooth_plan(problem, _trapezoid(s, s + [3.0, 0.0]), "stop")
    assert simulate_trajectory(problem, trajectory).ok
    fast = type(trajectory)(
        trajectory.durations / 3.0,
        trajectory.coefficients * (3.0 ** np.arange(trajectory.degree + 1)),
        trajectory.start_time,
    )
    report = simulate_trajectory(problem, fast)
    assert not report.ok
    assert any("exceeds max_speed" in v for v in report.violations)
    assert any("exceeds max_accel" in v for v in report.violations)
    late = simulate_trajectory(problem, trajectory, deadline=time.monotonic() - 1.0)
    assert late.timed_out and not late.ok


def _mobius_1000() -> tuple[Problem, Plan]:
    from planner.formation import Formation
    from planner.targets import MobiusTarget
    from planner.transformation import TransformationRequest, plan_transformation

    n = 1000
    radius = 2.5 * ROBOT.radius / (2 * np.sin(np.pi / n))
    start = Formation(n, radius)
    req = TransformationRequest(
        start.positions(), MobiusTarget(), ROBOT, start_formation=start, time_limit_s=600.0
    )
    result = plan_transformation(req)
    assert result.result.plan is not None, result.result.reason
    return result.problem, result.result.plan


@pytest.mark.slow
def test_the_n1000_mobius_plan_is_simulated_in_full() -> None:
    problem, plan = _mobius_1000()
    assert plan.times[-1] > 1e5  # far beyond what 20,000 stepping steps could cover
    report = simulate_plan(problem, plan)
    assert not report.timed_out
    assert not any("too long" in v for v in report.violations)
    assert report.arrived and report.reference_min_separation >= 2 * ROBOT.radius * (1 - 1e-6)


@pytest.mark.slow
def test_the_n1000_mobius_plan_validates() -> None:
    # The smooth feedforward lags up to 0.4 m on its 844 s segments (beyond the position law's
    # switch, so some robots are stepped), but neighbours lag alike: the tracked pair offsets
    # keep 2R (1 - 1e-3).
    problem, plan = _mobius_1000()
    report = simulate_plan(problem, plan, deadline=time.monotonic() + 120.0)
    assert report.ok, report.violations
    assert report.tracking_error > 0.3  # the lag is real; the pair bound is what passes it
    assert report.min_separation >= 2 * ROBOT.radius * (1 - 1e-3)


def test_a_swap_at_exactly_2r_passes_when_pairs_deviate_alike() -> None:
    # The antipodal swap of 50 robots passes pairs at about 2R; the stepping reference passes
    # it, and so must the exact integrator (the old |e_i| + |e_j| bound did not).
    from bench.integrator_bench import _antipodal

    problem, plan = _antipodal(50)
    new = simulate_plan(problem, plan)
    old = simulate_stepping(problem, plan, dt=1e-3)
    assert old.ok and new.ok, new.violations
    assert new.min_separation == pytest.approx(old.min_separation, abs=5e-3)


def test_the_template_bounds_hold_on_a_fine_grid() -> None:
    # The free response's command and the error p + h, bounded from the template: never below
    # their values on a grid 100 times finer, and within a few per cent of them.
    from sim.integrator.bounds import command_rem, command_template, template_sup
    from sim.integrator.propagation import templates

    kp, kd = 25.0, 10.0
    rng = np.random.default_rng(7)
    lengths = np.array([0.05, 0.16, 0.7, 3.0, 844.0] * 8)
    h0, h1 = rng.normal(size=(lengths.size, 2)), 5.0 * rng.normal(size=(lengths.size, 2))
    sig = np.sort(templates(lengths, kp), axis=1)
    big_e = propagator(sig, kp, kd)
    cmd = kp * big_e[..., 0, :] + kd * big_e[..., 1, :]
    quad, chord, rem = command_template(sig, big_e, cmd)
    w0 = kp * h0 + kd * h1
    w1 = kp * h1 - kd * w0
    top_w, bound_w = template_sup(quad, w0, w1, command_rem(rem, w0, w1))
    p = rng.normal(size=(lengths.size, 2, 2)) * [1.0, 0.01]
    p_t = p[:, None, :, 0] + p[:, None, :, 1] * sig[..., None]
    top_e, bound_e = template_sup(quad, h0, h1, chord * bound_w[:, None], p_t)
    for r, length in enumerate(lengths):
        t = np.concatenate([np.linspace(0.0, min(length, 10.0), 20001), [length]])
        e = propagator(t, kp, kd)
        h = e[:, 0, 0, None] * h0[r] + e[:, 0, 1, None] * h1[r]
        hd = e[:, 1, 0, None] * h0[r] + e[:, 1, 1, None] * h1[r]
        w = np.linalg.norm(kp * h + kd * hd, axis=1).max()
        err = np.linalg.norm(h + p[r, :, 0] + p[r, :, 1] * t[:, None], axis=1).max()
        assert top_w[r] <= w * (1 + 1e-12) <= bound_w[r] * (1 + 1e-12)
        assert bound_w[r] <= 1.03 * w
        assert top_e[r] <= err * (1 + 1e-12) <= bound_e[r] * (1 + 1e-12)


def test_the_small_mobius_linear_plan_steps_only_where_it_saturates() -> None:
    # Polygon of 10 to the Möbius line, linear: the command really saturates only for two
    # robots at the start and the end; the bounds must not flag the others, and the verdict
    # and values agree with fine stepping.
    from bench.integrator_bench import _captured, _small

    problem, plan = _captured(_small("linear"))["plan"]
    new = simulate_plan(problem, plan)
    old = simulate_stepping(problem, plan, dt=1e-3)
    assert new.ok and old.ok
    assert new.steps - (2 * (len(plan.times) - 1) + 1) <= 3 * 20  # three stepped windows
    assert new.saturated_fraction == pytest.approx(old.saturated_fraction, abs=2e-3)
    assert new.tracking_error == pytest.approx(old.tracking_error, rel=0.1)
    assert new.max_accel == pytest.approx(old.max_accel, rel=1e-6)
    assert old.min_separation - 1e-3 <= new.min_separation <= old.min_separation + 1e-6
