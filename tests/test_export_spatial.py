"""The export's take-off and landing in 3D (issue 21): every robot climbs vertically from the
take-off height to its own start z and descends from its own goal z, all in step, and the whole
motion is certified as one trajectory; a climb through a prism, below the workspace floor, into
another robot or from less than H below a start is refused naming its field. Files are read back
as Crazyswarm reads them (tests/test_export.py's evaluator)."""

from __future__ import annotations

import json
from functools import cache
from typing import Any

import numpy as np
import pytest

from api.contract import schemas as s
from api.contract.convert import parse_model, parse_request
from api.contract.encode import encode
from api.export.vertical import LAND_HEIGHT
from api.pipeline.export import export as export_plan
from api.pipeline.run import plan
from planner.errors import InvalidInputError
from tests.test_export import assert_vertical_climb, evaluate, read_robots

#: A Crazyflie's ellipsoid: 0.12 m radius, 0.3 m vertical semi-axis (downwash).
R, H, V_MAX, A_MAX = 0.12, 0.3, 1.0, 2.0
STARTS = [[0.0, 0.0, 0.8], [1.0, 0.0, 1.4]]
GOALS = [[1.0, 1.0, 1.2], [0.0, 1.0, 0.6]]
#: A table under robot 0's start (it starts H above its top) and one under robot 1's goal.
UNDER_START = {"polygon": [[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]], "z_max": 0.3}
UNDER_GOAL = {"polygon": [[-0.3, 0.7], [0.3, 0.7], [0.3, 1.3], [-0.3, 1.3]], "z_max": 0.2}


def request(**over: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "start": {"points": STARTS},
        "target": {"points": GOALS},
        "robot": {"radius": R, "height": H, "max_speed": V_MAX, "max_accel": A_MAX},
        "planner": {"assignment": "keep"},
    }
    body.update(over)
    return body


@cache
def plan_json(body: str) -> str:
    out = plan(parse_request(json.loads(body)))
    assert out.status == "ok", out.status
    return encode(out)


def export(body: dict[str, Any], **options: Any) -> s.ExportResponse:
    doc = json.loads(plan_json(json.dumps(body)))
    return export_plan(parse_model({"plan": doc, "request": body, **options}, s.ExportRequest))


def ellipsoid_distance(d: np.ndarray) -> np.ndarray:
    """2R times the square root of the ellipsoid test's left side (>= 2R when apart)."""
    horizontal = (d[..., 0] ** 2 + d[..., 1] ** 2) / (2 * R) ** 2
    return 2 * R * np.sqrt(horizontal + d[..., 2] ** 2 / (2 * H) ** 2)


def test_robots_at_their_own_heights_take_off_from_the_ground_and_land_on_it() -> None:
    out = export(request(), takeoff=0.1, land=True)
    assert out.certificate is not None and out.certificate.ok
    robots = read_robots(out.files)
    assert out.pieces == robots[0].shape[0]
    for rows in robots[1:]:  # every file in step: the same pieces, the same durations
        np.testing.assert_array_equal(rows[:, 0], robots[0][:, 0])
    assert out.duration == pytest.approx(float(robots[0][:, 0].sum()))
    assert out.duration > out.makespan
    for i, rows in enumerate(robots):
        climb, descent = rows[:1], rows[-1:]
        assert_vertical_climb(climb, STARTS[i][:2], (0.1, STARTS[i][2]), (V_MAX, A_MAX))
        _, p = evaluate(descent)
        np.testing.assert_allclose(p[:, :2], np.broadcast_to(GOALS[i][:2], (len(p), 2)), atol=1e-9)
        assert p[0, 2] == pytest.approx(GOALS[i][2]) and p[-1, 2] == pytest.approx(0.1)
        assert np.all(np.diff(p[:, 2]) <= 0)
    # The whole flight, sampled densely from the files: the ellipsoids never overlap.
    samples = np.stack([evaluate(rows)[1][:, :3] for rows in robots], axis=1)
    assert ellipsoid_distance(samples[:, 0] - samples[:, 1]).min() >= 2 * R
    # A landing alone ends at LAND_HEIGHT below every goal.
    out = export(request(), land=True)
    for i, rows in enumerate(read_robots(out.files)):
        _, p = evaluate(rows[-1:])
        assert p[-1, 2] == pytest.approx(LAND_HEIGHT)
        _, p = evaluate(rows[:1])
        assert p[0, 2] == pytest.approx(STARTS[i][2])  # no take-off: the plan's own start


def test_the_take_off_ignores_the_altitude_and_relative_files_start_at_zero() -> None:
    high = export(request(), takeoff=0.4, altitude=0.2, relative=True)
    for rows in read_robots(high.files):
        _, p = evaluate(rows)
        np.testing.assert_allclose(p[0, :3], 0.0, atol=1e-12)


def test_a_climb_or_descent_through_a_prism_is_refused_naming_it() -> None:
    body = request(obstacles=[UNDER_START])
    with pytest.raises(InvalidInputError) as err:
        export(body, takeoff=0.1)
    assert err.value.field == "takeoff" and "obstacle" in err.value.reason
    forced = export(body, takeoff=0.1, force=True)
    assert forced.certificate is not None and not forced.certificate.ok
    assert any("take-off" in w for w in forced.warnings)
    assert export(body, land=True).certificate.ok  # type: ignore[union-attr]
    body = request(obstacles=[UNDER_GOAL])
    with pytest.raises(InvalidInputError) as err:
        export(body, land=True)
    assert err.value.field == "land" and "obstacle" in err.value.reason


def test_a_take_off_below_the_workspace_floor_is_refused_naming_it() -> None:
    body = request(workspace={"min": [-1.0, -1.0, 0.0], "max": [2.0, 2.0, 2.0]})
    with pytest.raises(InvalidInputError) as err:
        export(body, takeoff=0.1, land=True)
    assert err.value.field == "takeoff" and "workspace" in err.value.reason
    # From the floor's lowest centre (min z + H) it certifies.
    out = export(body, takeoff=H, land=True)
    assert out.certificate is not None and out.certificate.ok


def test_robots_stacked_above_each_other_cannot_take_off_together() -> None:
    body = request(
        start={"points": [[0.0, 0.0, 0.8], [0.0, 0.0, 1.6]]},
        target={"points": [[1.0, 0.0, 0.8], [-1.0, 0.0, 1.6]]},
    )
    with pytest.raises(InvalidInputError) as err:
        export(body, takeoff=0.1)
    assert err.value.field == "takeoff" and "apart" in err.value.reason
    assert export(body, land=True).certificate.ok  # type: ignore[union-attr]


#: Robot 1's goal at 0.35 m: less than H above LAND_HEIGHT.
LOW_GOAL = request(target={"points": [[1.0, 1.0, 1.2], [0.0, 1.0, 0.35]]})


@pytest.mark.parametrize(
    ("body", "options", "field"),
    [
        (request(), {"takeoff": 0.6}, "takeoff"),  # robot 0 starts at 0.8 m
        (request(), {"takeoff": 0.5, "land": True}, "takeoff"),  # robot 1's goal is at 0.6 m
        (LOW_GOAL, {"land": True}, "land"),
        (LOW_GOAL, {"land": True, "force": True}, "land"),  # not a plan to force: a bad height
    ],
)
def test_the_take_off_height_is_at_least_h_below_every_start_and_goal(
    body: dict[str, Any], options: dict[str, Any], field: str
) -> None:
    with pytest.raises(InvalidInputError) as err:
        export(body, **options)
    assert err.value.field == field and "at least H" in err.value.reason
