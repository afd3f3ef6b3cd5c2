"""Requests end to end through the planner core: every target kind gives a certified plan whose
robots end on their goals, checked independently of the certificate by dense sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from api.contract.convert import parse_request, request_from_schema
from planner.cases import Case
from planner.problem import PlanResult, SolverInfo, Status
from planner.transformation import plan_transformation
from tests import requests as rq


def dense_min_separation(times, waypoints, per_segment=50):
    """Independent check: sample the linear interpolation densely, smallest pair distance."""
    w = np.asarray(waypoints)
    best = np.inf
    n = w.shape[1]
    iu = np.triu_indices(n, 1)
    for k in range(len(times) - 1):
        s = np.linspace(0.0, 1.0, per_segment)[:, None, None]
        pts = w[k][None] + s * (w[k + 1] - w[k])[None]
        d = np.linalg.norm(pts[:, :, None] - pts[:, None, :], axis=3)[:, iu[0], iu[1]]
        best = min(best, float(d.min()))
    return best


def plan(req):
    return plan_transformation(request_from_schema(parse_request(req)))


@pytest.mark.parametrize(
    "req",
    [rq.POLYGON_TO_LINE, rq.MACRO_DEFLATE, rq.ROTATE_CENTROID, rq.ROTATE_PIVOT, rq.EXPLICIT],
    ids=["mobius", "macroscopic", "rotate", "pivot", "explicit"],
)
def test_every_target_kind_gets_a_certified_plan(req):
    out = plan(req)
    res = out.result
    assert res.status is Status.OK, res.reason
    assert res.certificate.ok
    p = res.plan
    np.testing.assert_allclose(p.positions[-1], out.goals.goals, atol=1e-9)
    assert dense_min_separation(p.times, p.positions) >= 2 * rq.ROBOT["radius"] * (1 - 1e-6)
    assert out.metrics["makespan"] >= out.metrics["makespan_lower_bound"] - 1e-9


def test_method_one_moves_the_pattern_as_a_whole():
    out = plan(rq.MACRO_DEFLATE)
    assert out.result.solver.method == "formation"
    assert out.result.solver.attempts == (("formation", "ok"),)
    assert out.problem.pattern is not None
    assert out.goals.case is Case.GEOMETRIC_ALL
    # Every waypoint is the model (s_x cos(phi + i theta), s_y sin(phi + i theta)) for some
    # (phi, s_x, s_y): x and y are exact combinations of cos(i theta), sin(i theta) with
    # coefficients (A, B) = s_x (cos phi, -sin phi) and (C, D) = s_y (sin phi, cos phi).
    i = np.arange(6)
    basis = np.column_stack([np.cos(i * 2 * math.pi / 6), np.sin(i * 2 * math.pi / 6)])
    for pts in out.result.plan.positions:
        (a, b), res_x, *_ = np.linalg.lstsq(basis, pts[:, 0], rcond=None)
        (c, d), res_y, *_ = np.linalg.lstsq(basis, pts[:, 1], rcond=None)
        assert np.linalg.norm(basis @ [a, b] - pts[:, 0]) < 1e-9
        assert np.linalg.norm(basis @ [c, d] - pts[:, 1]) < 1e-9
        assert abs(a * c + b * d) < 1e-9


def test_pivot_robot_does_not_move_during_the_plan():
    out = plan(rq.ROTATE_PIVOT)
    w = out.result.plan.positions
    np.testing.assert_allclose(w[:, 2], np.repeat(w[:1, 2], len(w), axis=0), atol=1e-9)


def test_target_inside_an_obstacle_is_a_status_not_an_exception():
    req = {
        **rq.EXPLICIT,
        "obstacles": [{"polygon": [[-1.0, 1.5], [2.0, 1.5], [2.0, 2.5], [-1.0, 2.5]]}],
    }
    out = plan(req)
    assert out.result.status is not Status.OK
    assert out.result.reason


def test_identity_is_case_zero_and_a_trivial_plan():
    out = plan(rq.request(rq.polygon(4), {"elementary": {"rotate_deg": 0.0}}))
    assert out.goals.case is Case.IDENTITY
    assert out.result.status is Status.OK
    assert out.result.solver.method == "identity"
    assert out.result.certificate.ok
    assert out.result.plan.times.shape == (2,)
    np.testing.assert_allclose(out.result.plan.positions[-1], out.goals.goals, atol=1e-9)


def test_formation_named_for_a_points_target_is_bad_input():
    from planner.errors import InvalidInputError

    with pytest.raises(InvalidInputError) as exc:
        plan({**rq.EXPLICIT, "planner": {"method": "formation"}})
    assert exc.value.field == "planner.method"
    assert "macroscopic target" in exc.value.reason


def test_method_one_falls_back_to_the_trajectory_planners(monkeypatch):
    from planner.trajectory import pattern

    def unsafe(path, problem, options=None):
        return PlanResult(Status.NOT_CERTIFIED, None, SolverInfo("formation"), reason="unsafe")

    monkeypatch.setattr(pattern, "time_pattern_path", unsafe)
    out = plan(rq.MACRO_DEFLATE)
    assert out.result.status is Status.OK, out.result.reason
    assert out.result.solver.method != "formation"
    assert out.result.solver.attempts[0] == ("formation", "not_certified")
    assert out.result.solver.attempts[-1] == (out.result.solver.method, "ok")
    with_method = plan({**rq.MACRO_DEFLATE, "planner": {"method": "formation"}})
    assert with_method.result.status is Status.NOT_CERTIFIED


@pytest.mark.parametrize("method", ["auto", "formation", "straight"])
def test_method_one_past_its_deadline_is_time_limit(method):
    from dataclasses import replace

    from planner.errors import TimeLimitError

    req = request_from_schema(parse_request({**rq.MACRO_DEFLATE, "planner": {"method": method}}))
    try:
        out = plan_transformation(replace(req, time_limit_s=1e-9))
    except TimeLimitError as exc:  # making the goals (method 1's rotation search) ran out
        assert "time limit" in str(exc)
        return
    assert out.result.status is Status.TIME_LIMIT
    assert "time limit" in (out.result.reason or "")


def test_the_contract_accepts_every_registered_planner_by_name():
    from typing import get_args

    from api.contract.schemas import PlannerSpec
    from planner.trajectory import available_methods, load_planners

    load_planners()
    allowed = set(get_args(PlannerSpec.model_fields["method"].annotation))
    # Fails until api/contract/schemas.py lists "identity" in PlannerSpec.method.
    assert set(available_methods()) | {"auto"} == allowed


@pytest.mark.parametrize("method", ["straight", "lanes", "timing", "scp"])
def test_a_planner_chosen_by_name_is_the_one_that_runs(method):
    req = rq.request(
        {"points": [[0.0, 0.0], [2.0, 0.0]]}, {"points": [[0.0, 3.0], [2.0, 3.0]]}, method=method
    )
    out = plan(req)
    assert out.result.solver.method == method
    assert out.result.status is Status.OK, out.result.reason


def test_paper_inflation_case_n20_with_automatic_s_x_is_planned_by_method_one():
    req = rq.request(rq.polygon(20, 2.0), {"macroscopic": {"shaping_radii": ["auto", 0.0]}})
    out = plan(req)
    assert out.result.status is Status.OK, out.result.reason
    assert out.result.solver.method == "formation"
    np.testing.assert_allclose(out.goals.goals[:, 1], 0.0, atol=1e-9)
    assert np.ptp(out.goals.goals[:, 0]) > 2 * 2.0  # inflated beyond the original diameter


def test_refine_retimes_method_one_without_moving_a_waypoint():
    base = rq.request(rq.polygon(6), {"macroscopic": {"shaping_radii": [1.5, 0.0]}})
    first = plan(base)
    refined = plan({**base, "planner": {"refine": True}})
    assert refined.result.status is Status.OK and refined.result.certificate.ok
    assert refined.result.solver.method == "formation+retime"
    a, b = first.result, refined.result
    np.testing.assert_array_equal(a.plan.positions, b.plan.positions)
    assert b.plan.makespan < 0.9 * a.plan.makespan
    # same joint waypoints: every pair's closest approach is exactly the same
    assert b.certificate.min_separation == pytest.approx(a.certificate.min_separation)
    assert dense_min_separation(b.plan.times, b.plan.positions) >= 2 * rq.ROBOT["radius"] - 1e-9


def test_goal_making_honours_the_time_limit_with_a_status():
    import time

    from planner.errors import TimeLimitError
    from planner.formation import Formation
    from planner.macroscopic import macroscopic_transform

    with pytest.raises(TimeLimitError) as exc:
        macroscopic_transform(
            Formation(25, 1.0), ("auto", 0.0), robot_radius=0.1, deadline=time.monotonic() - 1
        )
    assert "planner.time_limit_s" in str(exc.value)
    # through the whole pipeline it is an answer, not an error
    from api.pipeline.run import plan

    req = rq.request(rq.polygon(400, 15.0), {"macroscopic": {"shaping_radii": ["auto", 0.0]}})
    req["planner"] = {"time_limit_s": 0.001}
    out = plan(parse_request(req))
    assert out.status == "time_limit" and out.reason is not None
    # the reason names the knob that skips the search it ran out in (the rotation offset or the
    # inflation s_x, whichever the deadline caught)
    assert "planner.time_limit_s" in out.reason
    assert "rotation_deg" in out.reason or "s_x" in out.reason


def test_a_long_mobius_line_is_warned_about_in_words_with_both_lengths() -> None:
    from api.pipeline.run import goals

    def warnings(n: int) -> list[str]:
        target = {"mobius": {"map": "circle_to_line"}}
        return goals(parse_request(rq.request(rq.polygon(n, 1.0), target))).warnings

    assert warnings(6) == []  # the hexagon's line is nearly even
    (message,) = warnings(17)
    assert "Möbius line is 28.87 m long" in message
    assert "evenly spaced line of 17 robots" in message and "(4 m)" in message
    explicit = rq.request(
        {"points": [[0, 0], [1, 0], [2, 0]]}, {"points": [[0, 5], [1, 5], [90, 5]]}
    )
    assert goals(parse_request(explicit)).warnings == []  # only method 2's line is judged
