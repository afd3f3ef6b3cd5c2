"""``robot.margin``: plans keep 2(R + margin) between robots and R + margin from obstacles,
certified so, and the certificate reports the separation with and without the margin."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from api.contract import schemas as s
from api.contract.convert import (
    parse_model,
    parse_request,
    problem_from_request,
    trajectory_from_schema,
)
from api.pipeline import run
from api.pipeline.validate import validate
from planner.certificate import certify
from planner.errors import InvalidInputError
from planner.geometry import points_polygon_distance
from planner.problem import Plan

R = 0.1
MARGIN = 0.15
#: Two robots swapping across a wall's end: without the margin they pass closer than 2(R + m).
SWAP: dict[str, Any] = {
    "start": {"points": [[0.0, 0.0], [1.2, 0.0], [0.0, 1.0]]},
    "target": {"points": [[1.2, 0.0], [0.0, 0.0], [1.2, 1.0]]},
    "robot": {"radius": R, "max_speed": 1.0, "max_accel": 2.0},
    "obstacles": [{"polygon": [[0.4, 0.5], [0.8, 0.5], [0.8, 0.7], [0.4, 0.7]]}],
    "planner": {"assignment": "keep"},
}


def with_margin(margin: float) -> dict[str, Any]:
    return {**SWAP, "robot": {**SWAP["robot"], "margin": margin}}


def flown_separation(plan: Any) -> tuple[float, float]:
    """Dense, independent: smallest pair distance and obstacle clearance on the curve."""
    trajectory = trajectory_from_schema(plan.trajectory)
    t = np.linspace(trajectory.times[0], trajectory.times[-1], 4001)
    p = trajectory.evaluate(t)
    d = min(
        float(np.linalg.norm(p[:, i] - p[:, j], axis=1).min())
        for i in range(3)
        for j in range(i + 1, 3)
    )
    wall = np.asarray(SWAP["obstacles"][0]["polygon"], dtype=float)
    clear = float(points_polygon_distance(p.reshape(-1, 2), wall).min())
    return d, clear


def test_a_plan_with_a_margin_keeps_it_and_reports_both_separations() -> None:
    plain = run.plan(parse_request(with_margin(0.0)))
    kept = run.plan(parse_request(with_margin(MARGIN)))
    assert plain.status == "ok" and kept.status == "ok", (plain.reason, kept.reason)
    plain_sep, _ = flown_separation(plain)
    sep, clear = flown_separation(kept)
    assert plain_sep < 2 * (R + MARGIN)  # the case needs the margin to change the plan
    assert sep >= 2 * (R + MARGIN) * (1 - 1e-6)
    assert clear >= (R + MARGIN) * (1 - 1e-6)
    cert = kept.certificate
    assert cert is not None and cert.ok
    assert cert.radius == R and cert.margin == MARGIN
    assert cert.min_separation_over_2R_margin >= 1 - 1e-6
    assert cert.min_separation_over_2R == pytest.approx(cert.min_separation / (2 * R))
    assert cert.min_separation_over_2R >= (R + MARGIN) / R * (1 - 1e-6)
    assert cert.min_clearance_over_R_margin >= 1 - 1e-6
    assert cert.linear.margin == MARGIN
    base = plain.certificate
    assert base is not None and base.margin == 0.0
    assert base.min_separation_over_2R == base.min_separation_over_2R_margin


def test_validate_judges_a_plan_against_the_margin_of_its_request() -> None:
    plain = run.plan(parse_request(with_margin(0.0)))
    assert plain.trajectory is not None
    body = {
        "request": with_margin(MARGIN),
        "plan": {
            "times": plain.times,
            "waypoints": plain.waypoints,
            "trajectory": plain.trajectory.model_dump(),
        },
    }
    report = validate(parse_model(body, s.ValidateRequest))
    assert report.certificate is not None and not report.certificate.ok
    assert report.certificate.min_separation_over_2R >= 1.0  # the bodies themselves never touch


def test_margin_is_in_the_problem_and_refused_when_negative_or_too_large_for_the_starts() -> None:
    problem = problem_from_request(parse_request(with_margin(MARGIN)))
    assert problem.robot.radius == pytest.approx(R + MARGIN)
    assert problem.robot.body_radius == pytest.approx(R)
    with pytest.raises(InvalidInputError) as err:
        parse_request(with_margin(-0.01))
    assert err.value.field == "robot.margin"
    # Starts 1.0 m apart cannot keep 2(R + 0.45) = 1.1 m.
    with pytest.raises(InvalidInputError) as err:
        problem_from_request(parse_request(with_margin(0.45)))
    assert err.value.field == "start"
    # ... and says so in terms of the margin, with the largest one that fits (0.5 - R = 0.4).
    assert "closer than 2 (R + robot.margin) = 2 (0.1 + 0.45) = 1.1 m" in str(err.value)
    assert "robot.margin at most 0.4 m fits" in str(err.value)
    with pytest.raises(InvalidInputError) as err:
        run.plan(parse_request(with_margin(0.45)))
    assert err.value.field == "start" and "robot.margin" in str(err.value)


def test_the_certificate_of_a_margin_plan_passes_the_planning_radius() -> None:
    kept = run.plan(parse_request(with_margin(MARGIN)))
    problem = problem_from_request(parse_request(with_margin(MARGIN)))
    assert kept.times is not None and kept.waypoints is not None
    cert = certify(problem, Plan(np.asarray(kept.times), np.asarray(kept.waypoints)))
    assert cert.ok and cert.min_separation >= 2 * (R + MARGIN) * (1 - 1e-6)
