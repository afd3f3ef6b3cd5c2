"""The ``altitude`` planner (3D): crossing streams pass above and below each other on their
straight lines, and ``auto`` takes it only when no other plan is shorter."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from api.contract.convert import parse_request, trajectory_from_schema
from api.pipeline.run import plan
from planner.errors import InvalidInputError
from planner.problem import Problem, RobotLimits
from planner.trajectory.altitude import altitude_guess, conflict_signs, conflict_windows
from planner.trajectory.overpass import uniform_times
from tests.test_spatial import H, R, brute_min_separation

ALTITUDE = 1.5
K, GAP, AHEAD = 10, 0.5, 2.0


def columns(k: int = K) -> tuple[np.ndarray, np.ndarray]:
    """Column A on y = 0 heading +x, column B on x = 0 heading +y, crossing at the origin; A_i
    and B_i reach it together, at the fraction (AHEAD + i GAP) / travel of their lines."""
    i = np.arange(k)
    travel = 2 * AHEAD + (k - 1) * GAP
    a0 = np.column_stack([-AHEAD - i * GAP, np.zeros(k), np.full(k, ALTITUDE)])
    b0 = np.column_stack([np.zeros(k), -AHEAD - i * GAP, np.full(k, ALTITUDE)])
    return np.vstack([a0, b0]), np.vstack([a0 + [travel, 0, 0], b0 + [0, travel, 0]])


def problem_of(starts: np.ndarray, goals: np.ndarray) -> Problem:
    return Problem.build(starts, goals, RobotLimits(R, 1.0, 2.0, height=H))


def body(starts: np.ndarray, goals: np.ndarray, **planner: Any) -> dict[str, Any]:
    return {
        "start": {"points": starts.tolist()},
        "target": {"points": goals.tolist()},
        "robot": {"radius": R, "height": H, "max_speed": 1.0, "max_accel": 2.0},
        "planner": {"assignment": "keep", **planner},
    }


def test_the_conflicts_of_two_columns_are_the_robots_that_meet_at_the_crossing() -> None:
    starts, goals = columns()
    problem = problem_of(starts, goals)
    pairs, windows = conflict_windows(problem)
    # Only A_i and B_i meet (A_i and B_j pass 0.35 |i - j| m apart; one column's robots keep
    # their 0.5 m), each pair around the fraction where both reach the origin.
    assert sorted(map(tuple, pairs.tolist())) == [(i, K + i) for i in range(K)]
    travel = 2 * AHEAD + (K - 1) * GAP
    meet = (AHEAD + GAP * pairs[:, 0]) / travel
    assert np.all((windows[:, 0] < meet) & (meet < windows[:, 1]))
    assert np.all(windows[:, 1] - windows[:, 0] < 0.1)
    signs = conflict_signs(problem, pairs)
    assert np.all(signs[:K] == -signs[K:]) and np.all(signs != 0)


def test_the_guess_keeps_the_ellipsoids_apart_and_the_timing_keeps_the_limits() -> None:
    starts, goals = columns()
    x = altitude_guess(problem_of(starts, goals), 48)
    # Sampled densely on its straight segments, every pair is apart in the ellipsoid metric.
    s = np.linspace(0, 1, 9)[:, None, None, None]
    dense = (x[:-1][None] + s * (x[1:] - x[:-1])[None]).reshape(-1, *x.shape[1:])
    assert brute_min_separation(dense) >= 2 * R
    assert np.allclose(x[0], starts) and np.allclose(x[-1], goals)
    t = uniform_times(x, 1.0, 2.0)
    dt = t[1] - t[0]
    speed = np.linalg.norm(np.diff(x, axis=0), axis=2) / dt
    accel = np.linalg.norm(x[2:] - 2 * x[1:-1] + x[:-2], axis=2) / dt**2
    assert speed.max() <= 1.0 and accel.max() <= 2.0
    assert speed.max() >= 0.999 or accel.max() >= 0.999 * 2.0  # the shortest step: one is tight


def test_crossing_columns_fly_over_each_other_shorter_than_in_the_plane() -> None:
    starts, goals = columns()
    spatial = plan(parse_request(body(starts, goals)))
    assert str(spatial.status) == "ok" and spatial.solver is not None
    assert spatial.solver.method == "altitude"
    assert spatial.validation is not None and spatial.validation.ok
    assert spatial.certificate is not None and spatial.certificate.min_separation >= 2 * R
    z = np.asarray(spatial.waypoints)[..., 2]
    # At the crossing the two columns are on opposite sides of their altitude, 2H apart or more.
    assert z[:, :K].max() - z[:, K:].min() >= 2 * H or z[:, K:].max() - z[:, :K].min() >= 2 * H
    assert spatial.metrics.makespan <= 1.15 * spatial.metrics.makespan_lower_bound
    assert spatial.trajectory is not None  # few pieces: a Crazyflie holds 31
    assert trajectory_from_schema(spatial.trajectory).pieces <= 31
    flat = plan(parse_request(body(starts[:, :2], goals[:, :2])))
    assert str(flat.status) == "ok"
    assert spatial.metrics.makespan <= 0.85 * flat.metrics.makespan


def test_auto_keeps_a_shorter_plan_than_the_altitude_one() -> None:
    # Two robots head on: passing beside costs 2R = 0.24 m of dodge, above and below 2H = 0.6 m.
    starts = np.array([[0.0, 0.0, ALTITUDE], [2.0, 0.0, ALTITUDE]])
    out = plan(parse_request(body(starts, starts[::-1])))
    assert str(out.status) == "ok" and out.solver is not None
    attempts = dict(out.solver.attempts)
    assert attempts["altitude"] == "longer"
    alone = plan(parse_request(body(starts, starts[::-1], method="altitude")))
    assert str(alone.status) == "ok"
    assert out.metrics.linear_makespan < alone.metrics.linear_makespan


def test_a_planar_request_cannot_ask_for_altitude_and_lines_that_never_meet_say_so() -> None:
    with pytest.raises(InvalidInputError) as err:
        flat = np.array([[0.0, 0.0], [0.0, 1.0]])
        plan(parse_request(body(flat, flat + [1.0, 0.0], method="altitude")))
    assert err.value.field == "planner.method" and "[x, y, z]" in str(err.value)
    starts = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
    out = plan(parse_request(body(starts, starts + [2.0, 0, 0], method="altitude")))
    assert str(out.status) == "not_certified" and "nothing to pass" in (out.reason or "")


def pillar_body(z_max: float | None, ceiling: float, **planner: Any) -> dict[str, Any]:
    """Ten robots abreast, 0.4 m apart at z = 1.5, 6 m past a 1 m square pillar; a room."""
    y = 0.4 * (np.arange(10) - 4.5)
    starts = np.column_stack([np.full(10, -3.0), y, np.full(10, ALTITUDE)])
    out = body(starts, starts + [6.0, 0.0, 0.0], **planner)
    square = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]
    out["obstacles"] = [{"polygon": square, **({} if z_max is None else {"z_max": z_max})}]
    out["workspace"] = {"min": [-9.0, -9.0, 0.0], "max": [9.0, 9.0, ceiling]}
    return out


def test_robots_in_a_pillars_way_fly_over_it_and_the_others_stay_level() -> None:
    out = plan(parse_request(pillar_body(1.6, ALTITUDE + 0.5 + H)))
    assert str(out.status) == "ok" and out.solver is not None
    assert out.solver.method == "altitude"
    assert out.validation is not None and out.validation.ok
    assert out.certificate is not None and out.certificate.min_clearance >= R
    w = np.asarray(out.waypoints)
    over = np.abs(w[0, :, 1]) < 0.5 + R  # the four whose lines cross the pillar
    assert over.sum() == 4
    above = w[:, over][np.abs(w[:, over, 0]) < 0.5 + R]  # where they are above the pillar
    assert above.size and above[:, 2].min() >= 1.6 + H
    assert np.allclose(w[:, ~over, 2], ALTITUDE)
    assert out.metrics.makespan <= 1.15 * out.metrics.makespan_lower_bound
    assert out.trajectory is not None and trajectory_from_schema(out.trajectory).pieces <= 31


def test_a_pillar_without_a_top_or_under_the_ceiling_is_not_flown_over() -> None:
    tall = plan(parse_request(pillar_body(None, 4.0, method="altitude")))
    assert str(tall.status) == "not_certified" and "nothing to pass" in (tall.reason or "")
    # Its top 1.8 m: clearing it by H needs centres at 2.1 m, the room's ceiling allows 2.0 m.
    low_ceiling = plan(parse_request(pillar_body(1.8, ALTITUDE + 0.5 + H, method="altitude")))
    assert str(low_ceiling.status) == "not_certified" and "workspace" in (low_ceiling.reason or "")
