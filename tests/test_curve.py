"""The curve optimiser (planner/smooth/optimise.py) and the lossless merge of pieces."""

from __future__ import annotations

import time
from functools import cache

import numpy as np
import pytest

from planner.bounds import makespan_lower_bound
from planner.problem import Plan, Problem, Status
from planner.smooth import certify_trajectory, smooth_plan
from planner.smooth.optimise import (
    CurveResult,
    CurveSettings,
    control_map,
    hull_min_norm,
    optimise_curve,
)
from planner.smooth.trajectory import Trajectory, merge_pieces
from planner.trajectory import plan_trajectory
from sim.integrator import simulate_trajectory
from tests import problems

#: Pieces a Crazyflie holds.
MAX_PIECES = 31


@cache
def linear(name: str) -> tuple[Problem, Plan]:
    problem = {"head_on_swap": problems.head_on_swap, "crossing_pair": problems.crossing_pair}[
        name
    ]()
    result = plan_trajectory(problem, "scp")
    assert result.status is Status.OK and result.plan is not None, result.reason
    return problem, result.plan


def cornered(name: str) -> tuple[Problem, Plan]:
    """SCP's plan from the vortex guess alone: turns at its waypoints, where the constructions
    slow down (``scp`` also searches the straight lines, whose plan has hardly any corners)."""
    from planner.trajectory.guesses import vortex_guess
    from planner.trajectory.options import PlanOptions
    from planner.trajectory.scp import ScpSettings, run_scp

    problem = {"head_on_swap": problems.head_on_swap, "crossing_pair": problems.crossing_pair}[
        name
    ]()
    settings = ScpSettings()
    x0 = vortex_guess(problem, settings.steps)
    result = run_scp(problem, PlanOptions().with_deadline(), settings, x0, "scp")
    assert result.status is Status.OK and result.plan is not None, result.reason
    return problem, result.plan


@cache
def optimised(name: str) -> CurveResult:
    problem, plan = linear(name)
    found = optimise_curve(problem, plan, time.monotonic() + 30.0)
    assert found is not None
    return found


def joint_jumps(traj: Trajectory, order: int) -> float:
    """Largest jump of the ``order``-th derivative at any joint, over robots: each piece's own
    polynomial at its end against the next piece's at its start."""
    if traj.pieces < 2:
        return 0.0
    c = traj.derivative_coefficients(order)  # (P, N, 2, d+1)
    t = traj.durations[:-1, None, None, None] ** np.arange(c.shape[3])
    end = (c[:-1] * t).sum(axis=3)
    return float(np.abs(end - c[1:, :, :, 0]).max())


@pytest.mark.parametrize("name", ["head_on_swap", "crossing_pair"])
def test_optimised_curve_is_certified_validated_c2_and_few_pieces(name: str) -> None:
    problem, plan = linear(name)
    found = optimised(name)
    traj = found.trajectory
    cert = certify_trajectory(problem, traj)
    assert cert.ok, cert.violations
    assert found.certificate == cert
    report = simulate_trajectory(problem, traj, curve_separation=(cert.min_separation, None))
    assert report.ok, report.violations
    assert traj.degree >= 5
    assert 1 <= traj.pieces <= MAX_PIECES
    # C2: position, velocity and acceleration continuous at every joint (to round-off), at
    # rest at both ends.
    assert joint_jumps(traj, 0) < 1e-12
    assert joint_jumps(traj, 1) < 1e-10
    assert joint_jumps(traj, 2) < 1e-8
    ends = np.array([traj.times[0], traj.times[-1]])
    assert np.abs(traj.velocity(ends)).max() < 1e-9
    assert np.abs(traj.acceleration(ends)).max() < 1e-9
    # Jerk bounded: the third derivative's control points bound it on every piece.
    cp = traj.control_points()
    d, h = traj.degree, traj.durations[:, None, None, None]
    jerk = d * (d - 1) * (d - 2) * np.diff(cp, n=3, axis=2) / h**3
    assert np.isfinite(jerk).all()
    lim = problem.robot
    lower = float(makespan_lower_bound(problem.starts, problem.goals, lim.max_speed, lim.max_accel))
    assert lower <= traj.makespan


def test_crossing_pair_curve_is_shorter_than_the_constructions(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Where the constructions slow down at the linear plan's corners, the optimised curve is
    shorter, and ``auto`` returns it when its gate is open (here SCP's plan and its blends are
    over 1.3 times the makespan lower bound); with the gate closed, or no deadline, the
    blends stay."""
    import planner.smooth.smoothing as smoothing

    problem, plan = cornered("crossing_pair")
    stop = smooth_plan(problem, plan, "stop")
    blend = smooth_plan(problem, plan, "blend")
    assert smoothing._worth_optimising(problem, plan, blend)
    found = optimise_curve(problem, plan, time.monotonic() + 30.0)
    assert found is not None
    assert found.trajectory.makespan < min(stop.makespan, blend.makespan)
    chosen = smooth_plan(problem, plan, deadline=time.monotonic() + 60.0)
    assert chosen.degree >= 5
    assert chosen.makespan < min(stop.makespan, blend.makespan)
    assert smooth_plan(problem, plan).degree == 2  # no deadline: the constructions only
    monkeypatch.setattr(smoothing, "OPTIMISE_BOUND_GAIN", 10.0)
    assert not smoothing._worth_optimising(problem, plan, blend)
    assert smooth_plan(problem, plan, deadline=time.monotonic() + 60.0).degree == 2


def test_the_gate_opens_for_a_construction_of_too_many_pieces() -> None:
    """A construction as long as the linear plan and near the bound still goes to the optimiser
    when it has more pieces than a Crazyflie holds."""
    import planner.smooth.smoothing as smoothing
    from api.export.crazyswarm import CRAZYFLIE_MAX_PIECES

    assert smoothing.OPTIMISE_PIECES == CRAZYFLIE_MAX_PIECES
    problem = problems.head_on_swap()
    lim = problem.robot
    lower = float(makespan_lower_bound(problem.starts, problem.goals, lim.max_speed, lim.max_accel))
    plan = Plan(np.array([0.0, lower]), np.stack([problem.starts, problem.goals]))

    def still(pieces: int) -> Trajectory:
        coeffs = np.zeros((pieces, problem.n, 2, 6))
        coeffs[..., 0] = problem.starts[None]
        return Trajectory(np.full(pieces, lower / pieces), coeffs)

    assert not smoothing._worth_optimising(problem, plan, still(CRAZYFLIE_MAX_PIECES))
    assert smoothing._worth_optimising(problem, plan, still(CRAZYFLIE_MAX_PIECES + 1))


def test_optimiser_respects_its_deadline() -> None:
    """A deadline already past: no curve (the caller falls back), and no QP is run past it."""
    problem, plan = linear("crossing_pair")
    assert optimise_curve(problem, plan, time.monotonic() - 1.0) is None


def test_control_map_is_c2_for_any_free_points() -> None:
    """Every curve the map produces is C2 with rest at the ends, whatever the free points."""
    rng = np.random.default_rng(3)
    starts, goals = rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
    pieces, d = 5, 5
    e, c0 = control_map(pieces, 3, d, starts, goals)
    z = rng.normal(size=(pieces, 3, d - 2, 2))
    z[-1] = goals[:, None, :]
    cp = (e @ z.reshape(-1) + c0).reshape(pieces, 3, d + 1, 2)
    traj = Trajectory.from_control_points(np.full(pieces, 0.7), cp)
    assert joint_jumps(traj, 0) < 1e-10
    assert joint_jumps(traj, 1) < 1e-8
    assert joint_jumps(traj, 2) < 1e-6
    ends = traj.evaluate(np.array([traj.times[0], traj.times[-1]]))
    assert np.allclose(ends[0], starts) and np.allclose(ends[1], goals)


def test_hull_min_norm_matches_a_dense_search() -> None:
    rng = np.random.default_rng(5)
    pts = rng.normal(size=(200, 6, 2)) + rng.normal(scale=3.0, size=(200, 1, 2))
    best, outside = hull_min_norm(pts)
    w = rng.dirichlet(np.ones(6), size=20000)  # points of each hull
    for m in range(0, 200, 20):
        dense = np.linalg.norm(w @ pts[m], axis=1).min()
        if outside[m]:
            assert np.linalg.norm(best[m]) <= dense + 1e-12
        else:
            assert dense < 0.05  # the origin is (close to) inside: dense points reach it


def test_settings_cap_the_pieces() -> None:
    from planner.smooth.optimise import piece_count

    s = CurveSettings()
    assert piece_count(60.0, 50, s) <= MAX_PIECES
    assert piece_count(60.0, 1, s) <= MAX_PIECES
    assert piece_count(0.1, 50, s) == s.min_pieces
    # A small QP gets short pieces: two robots over 2 s, as many as the variables allow.
    assert piece_count(2.0, 2, s) == s.max_pieces
    # A QP of a hundred robots would exceed max_variables even with min_pieces.
    assert piece_count(10.0, 100, s) < s.min_pieces


def test_the_optimiser_declines_a_qp_too_large_to_set_up_in_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A hundred robots: even ten pieces make a QP over ``max_variables`` free variables (one
    of 26 pieces took 21 s to set up on the loaded machine), so no curve and no QP."""
    from planner.smooth import optimise

    solved: list[bool] = []
    monkeypatch.setattr(optimise.WarmSolver, "solve", lambda *a, **k: solved.append(True))
    g = np.arange(10) * 0.5
    starts = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    problem = Problem.build(starts, starts + [0.0, 0.3], problems.ROBOT)
    plan = Plan(np.array([0.0, 1.0]), np.stack([problem.starts, problem.goals]))
    assert optimise_curve(problem, plan, time.monotonic() + 60.0) is None
    assert not solved


# --- merge -----------------------------------------------------------------------------------


def test_merge_is_lossless_on_a_blended_plan() -> None:
    """Blends between straight stretches: consecutive line pieces of the same polynomial merge;
    the curve does not move (to round-off) and still certifies."""
    problem, plan = linear("crossing_pair")
    traj = smooth_plan(problem, plan, "blend")
    merged = merge_pieces(traj)
    assert merged.pieces <= traj.pieces
    t = np.linspace(traj.times[0], traj.times[-1], 4001)
    assert np.abs(merged.evaluate(t) - traj.evaluate(t)).max() < 1e-11
    assert np.abs(merged.velocity(t) - traj.velocity(t)).max() < 1e-9


def test_merge_joins_a_split_polynomial_and_keeps_a_real_joint() -> None:
    rng = np.random.default_rng(7)
    c = rng.normal(size=(1, 2, 2, 6))
    whole = Trajectory(np.array([2.0]), c)
    # The same polynomial cut at t = 0.5 and 1.2: three pieces, one curve.
    from planner.smooth.trajectory import _shifted

    cuts = [0.0, 0.5, 1.2]
    pieces = np.stack([_shifted(c[0], np.asarray(a)) for a in cuts])
    split = Trajectory(np.array([0.5, 0.7, 0.8]), pieces)
    merged = merge_pieces(split)
    assert merged.pieces == 1
    t = np.linspace(0.0, 2.0, 501)
    assert np.abs(merged.evaluate(t) - whole.evaluate(t)).max() < 1e-12
    # A different polynomial after the first piece is a real joint.
    other = Trajectory(np.array([0.5, 0.7]), np.stack([pieces[0], pieces[1] + 1e-6]))
    assert merge_pieces(other).pieces == 2


def test_method_1_path_keeps_its_shape(monkeypatch: pytest.MonkeyPatch) -> None:
    """A problem with method 1's own path (``Problem.pattern``): ``auto`` never hands its plan
    to the optimiser, even with the gate wide open, so the flown curve follows the pattern's
    path (the stretches of the linear plan)."""
    import planner.smooth.smoothing as smoothing
    from planner.formation import Formation
    from planner.targets import MacroscopicTarget
    from planner.transformation import TransformationRequest, plan_transformation

    f = Formation(6, 1.0)
    req = TransformationRequest(
        start=f.positions(),
        start_formation=f,
        target=MacroscopicTarget(("auto", 0.0)),
        robot=problems.ROBOT,
    )
    res = plan_transformation(req)
    assert res.problem.pattern is not None and res.result.plan is not None
    monkeypatch.setattr(smoothing, "OPTIMISE_GAIN", 0.0)
    called: list[bool] = []
    monkeypatch.setattr(smoothing, "optimise_curve", lambda *a, **k: called.append(True))
    traj = smooth_plan(res.problem, res.result.plan, deadline=time.monotonic() + 30.0)
    assert not called
    assert certify_trajectory(res.problem, traj).ok
    # The same gate on a problem without a pattern does hand the plan over.
    problem, plan = linear("crossing_pair")
    smooth_plan(problem, plan, deadline=time.monotonic() + 30.0)
    assert called


@pytest.mark.parametrize("limit", [0.01, 0.3])
def test_a_tiny_time_limit_gets_a_status(limit: float) -> None:
    """A smooth request whose curve search cannot finish: an answer with a status (the time
    limit, or a plan that made it), never an exception."""
    from api.contract.schemas import TransformRequest
    from api.pipeline.run import plan

    problem = problems.crossing_pair()
    request = TransformRequest.model_validate(
        {
            "start": {"points": problem.starts.tolist()},
            "target": {"points": problem.goals.tolist()},
            "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
            "planner": {"assignment": "keep", "time_limit_s": limit},
        }
    )
    out = plan(request)
    assert str(out.status) in {"ok", "time_limit"}, out.reason
    if str(out.status) == "ok":
        assert out.trajectory is not None
    else:
        assert out.reason and "time limit" in out.reason
