"""``planner.smoothness`` "c2" (issue 18): a flown curve with position, velocity and
acceleration continuous, so a quadrotor's attitude never has to jump. The default ("smooth")
may answer parabolic blends, whose acceleration jumps at every joint."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest

from api.contract.convert import parse_request, trajectory_from_schema
from api.pipeline import run
from bench.quality_bench import exchange
from tests.test_curve import joint_jumps
from tests.test_warnings import line_request


def planned(request: dict[str, Any], smoothness: str) -> Any:
    data = copy.deepcopy(request)
    data.setdefault("planner", {})["smoothness"] = smoothness
    out = run.plan(parse_request(data))
    assert out.status == "ok", out.reason
    assert out.trajectory is not None
    return out


@pytest.fixture(scope="module")
def ten() -> dict[str, Any]:
    return exchange(10)  # ten robots exchanging places in a box (the quality bench's)


def test_c2_has_no_acceleration_jump_where_the_default_blends_have_one(ten) -> None:
    default = trajectory_from_schema(planned(ten, "smooth").trajectory)
    out = planned(ten, "c2")
    c2 = trajectory_from_schema(out.trajectory)
    # The default's blends: C1, acceleration jumping at joints (by up to 2 a_max).
    assert default.degree == 2 and joint_jumps(default, 2) > 1.0
    # C2: every joint continuous up to the acceleration (to round-off of the coefficients).
    for order in (0, 1, 2):
        assert joint_jumps(c2, order) < 1e-6 * (1 + c2.makespan), order
    assert c2.degree >= 5
    # certified on the curve and validated, within its limits (the answer says so)
    assert out.certificate.ok and out.validation.ok
    assert out.details.smoothing.degree == c2.degree
    t = np.linspace(c2.times[0], c2.times[-1], 2001)
    speed = np.linalg.norm(c2.derivative(t, 1), axis=2).max()
    accel = np.linalg.norm(c2.derivative(t, 2), axis=2).max()
    assert speed <= 1.0 * (1 + 1e-6) and accel <= 2.0 * (1 + 1e-6)
    # and as short as what it is made from allows: within 10 % of the default's blends here
    assert c2.makespan <= 1.10 * default.makespan


def test_method_1_in_c2_keeps_its_path_and_is_c2() -> None:
    # Method 1's own path (the pattern moving as a whole) keeps its shape: rest-to-rest, C2.
    out = planned(line_request(6, 1.0), "c2")
    c2 = trajectory_from_schema(out.trajectory)
    assert out.solver.method == "formation"
    for order in (0, 1, 2):
        assert joint_jumps(c2, order) < 1e-6 * (1 + c2.makespan), order
    assert out.certificate.ok and out.validation.ok


def test_c2_is_in_the_contract() -> None:
    from api.contract.schemas import PlannerSpec

    assert "c2" in PlannerSpec.model_json_schema()["properties"]["smoothness"]["enum"]


def test_a_c2_curve_much_longer_than_its_linear_plan_says_why(monkeypatch) -> None:
    # Without time for the optimiser, "c2" is rest to rest at every waypoint: a warning says so
    # and what to change.
    import planner.smooth.smoothing as smoothing
    from bench.quality_bench import antipodal

    monkeypatch.setattr(smoothing, "OPTIMISE_MIN_S", 1e9)  # the optimiser never starts
    out = planned(antipodal(20), "c2")
    assert out.metrics.makespan > 1.5 * out.metrics.linear_makespan
    (warning,) = [w for w in out.warnings if "C2 curve" in w]
    assert "planner.time_limit_s" in warning
