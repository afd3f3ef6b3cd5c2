"""Method targets from [x, y, z] start points (issue 21): points in one horizontal or vertical
plane are a pattern placed in space, and the macroscopic, Möbius and elementary targets act in
that plane, exactly as for the same pattern in the plane, placed."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from api.contract.convert import parse_request
from api.pipeline.run import plan
from planner.errors import InvalidInputError
from planner.placement import Placement, fit_placement
from tests.test_spatial import H, R

HEXAGON = [[math.cos(a), math.sin(a)] for a in np.linspace(0, 2 * math.pi, 7)[:-1]]


def body(start: list[list[float]], target: dict[str, Any]) -> dict[str, Any]:
    return {
        "start": {"points": start},
        "target": target,
        "robot": {"radius": R, "height": H, "max_speed": 1.0, "max_accel": 2.0},
    }


@pytest.mark.parametrize(
    "placement",
    [Placement(1.3), Placement(2.0, True, (1.0, -1.0), math.radians(90.0)),
     Placement(1.5, True, (0.5, 0.2), math.radians(-30.0)), Placement(1.5, True, (0, 0), 0.0)],
)  # fmt: skip
def test_points_in_a_plane_are_a_placed_pattern_and_come_back(placement: Placement) -> None:
    pattern = 1.5 * np.asarray(HEXAGON) + [0.4, -0.1]
    points = placement.lift(pattern)
    fitted = fit_placement(points)
    assert fitted is not None
    found, local = fitted
    assert np.allclose(found.lift(local), points, atol=1e-12)
    assert found.vertical == placement.vertical
    # Distances in the plane are kept: the pattern is the same up to a rigid motion.
    i, j = np.triu_indices(6, 1)
    gaps = np.linalg.norm(local[i] - local[j], axis=1)
    assert np.allclose(gaps, np.linalg.norm(pattern[i] - pattern[j], axis=1))


def test_points_off_any_horizontal_or_vertical_plane_have_no_placement() -> None:
    tilted = np.column_stack([np.asarray(HEXAGON), 1.5 + 0.3 * np.asarray(HEXAGON)[:, 0]])
    assert fit_placement(tilted) is None
    with pytest.raises(InvalidInputError) as err:
        plan(parse_request(body(tilted.tolist(), {"mobius": {"map": "circle_to_line"}})))
    assert err.value.field == "start.points" and "vertical plane" in err.value.reason


def test_a_target_acts_in_the_plane_of_level_points_as_in_the_plane() -> None:
    mobius = {"mobius": {"map": "circle_to_line"}}
    hexagon = (1.5 * np.asarray(HEXAGON)).tolist()
    flat = plan(parse_request({**body(hexagon, mobius), "robot": {"radius": R}}))
    up = plan(parse_request(body([[x, y, 1.2] for x, y in hexagon], mobius)))
    assert str(up.status) == "ok", up.reason
    goals = np.asarray(up.goals)
    assert goals.shape == (6, 3) and np.allclose(goals[:, 2], 1.2)
    assert np.allclose(goals[:, :2], np.asarray(flat.goals)) and up.case == flat.case
    assert up.validation is not None and up.validation.ok


def test_a_target_acts_in_the_vertical_plane_of_its_points() -> None:
    # A ring of 8 in the plane y = -1 (R = 0.12, H = 0.3: neighbours 1.15 m apart), rotated
    # 22.5 degrees in its plane: every goal stays in it, on the ring, between two starts.
    a = 2 * math.pi * np.arange(8) / 8
    ring = np.column_stack([1.0 + 1.5 * np.cos(a), np.full(8, -1.0), 2.0 + 1.5 * np.sin(a)])
    out = plan(parse_request(body(ring.tolist(), {"elementary": {"rotate_deg": 22.5}})))
    assert str(out.status) == "ok", out.reason
    goals = np.asarray(out.goals)
    assert np.allclose(goals[:, 1], -1.0)
    radii = np.hypot(goals[:, 0] - 1.0, goals[:, 2] - 2.0)
    assert np.allclose(radii, 1.5)
    assert out.case == 1  # a rotation
    angles = np.arctan2(goals[:, 2] - 2.0, goals[:, 0] - 1.0)
    assert np.allclose(np.cos(8 * (angles - math.radians(22.5))), 1.0)


def test_prisms_go_with_a_placed_pattern() -> None:
    # z_min and z_max were refused for a start given as a placed polygon ("only with [x, y, z]
    # points"): a pattern in space has prisms too.
    hexagon = (1.5 * np.asarray(HEXAGON)).tolist()
    req = body([[x, y, 1.2] for x, y in hexagon], {"elementary": {"rotate_deg": 30.0}})
    req["obstacles"] = [{"polygon": [[4, 4], [5, 4], [5, 5], [4, 5]], "z_max": 0.5}]
    assert str(plan(parse_request(req)).status) == "ok"
    placed = {"polygon": {"n": 6, "radius": 1.5, "placement": {"altitude": 1.2}}}
    req = {**req, "start": placed}
    assert str(plan(parse_request(req)).status) == "ok"


@pytest.mark.parametrize(
    "placement",
    [{"altitude": 1.2}, {"vertical": {"centroid_z": 2.5, "heading_deg": 30.0}}],
)
def test_method_1_moves_a_placed_pattern_along_its_own_path_in_its_plane(
    placement: dict[str, Any],
) -> None:
    macroscopic = {"macroscopic": {"rotation_deg": 60.0, "shaping_radii": [1.5, 0.6]}}
    start = {"polygon": {"n": 6, "radius": 1.0}}
    flat = plan(parse_request({"start": start, "target": macroscopic, "robot": {"radius": R}}))
    placed = {"polygon": {**start["polygon"], "placement": placement}}
    up = plan(parse_request({"start": placed, "target": macroscopic,
                             "robot": {"radius": R, "height": H}}))  # fmt: skip
    assert str(up.status) == "ok" and up.solver is not None and up.solver.method == "formation"
    assert flat.solver is not None and flat.solver.method == "formation"
    assert up.validation is not None and up.validation.ok
    # The placement is rigid: the same path, timed alike, in the pattern's plane in space.
    assert up.metrics.linear_makespan == pytest.approx(flat.metrics.linear_makespan, rel=1e-9)
    spec = placement.get("vertical")
    where = (
        Placement(placement["altitude"])
        if spec is None
        else Placement(spec["centroid_z"], True, (0.0, 0.0), math.radians(spec["heading_deg"]))
    )
    assert np.allclose(np.asarray(up.goals), where.lift(np.asarray(flat.goals)), atol=1e-9)
