"""Target kinds behind one registry (planner.targets, api.contract.targets): every kind of the
contract converts to a registered planner kind, resolve_goals dispatches on the registry alone
(a kind registered here plans without any other change), and an unknown kind is bad input."""

from __future__ import annotations

import typing
from dataclasses import dataclass

import numpy as np
import pytest

from api.contract import schemas as s
from api.contract.convert import parse_request, request_from_schema
from api.contract.targets import CONVERTERS
from planner import targets
from planner.errors import InvalidInputError
from planner.problem import RobotLimits
from planner.targets import TARGET_KINDS, TargetInput, TargetPoints, target_kind
from planner.transformation import TransformationRequest, plan_transformation, resolve_goals
from tests import requests as rq


def _members(union: object) -> list[type]:
    annotated_union = typing.get_args(union)[0]  # Annotated[X | Y, Discriminator] -> X | Y
    return [typing.get_args(member)[0] for member in typing.get_args(annotated_union)]


def test_every_planner_kind_is_registered_once_under_its_own_name() -> None:
    kinds = typing.get_args(targets.Target)
    assert {kind.cls for kind in TARGET_KINDS.values()} >= set(kinds)
    names = [TARGET_KINDS[k].name for k in kinds]
    assert sorted(names) == ["elementary", "macroscopic", "mobius", "points"]
    assert TARGET_KINDS[targets.PointsTarget].assignment == "min_sum"
    assert {TARGET_KINDS[k].assignment for k in kinds if k is not targets.PointsTarget} == {"keep"}


@pytest.mark.parametrize(
    "request_data",
    [rq.EXPLICIT, rq.POLYGON_TARGET, rq.ROTATE_CENTROID, rq.MACRO_DEFLATE, rq.POLYGON_TO_LINE],
    ids=["points", "polygon", "elementary", "macroscopic", "mobius"],
)
def test_every_kind_of_the_contract_converts_to_a_registered_kind(request_data: dict) -> None:
    request = parse_request(request_data)
    assert type(request.target) in CONVERTERS
    planner_request = request_from_schema(request)
    assert type(planner_request.target) in TARGET_KINDS
    goals = resolve_goals(planner_request)
    assert goals.goals.shape == planner_request.start.shape


def test_the_contract_has_a_conversion_for_every_target_schema_and_nothing_else() -> None:
    assert set(_members(s.Target)) == set(CONVERTERS)


@dataclass(frozen=True)
class MirrorTarget:
    """A kind made up here: the start mirrored across the line y = ``y`` (m)."""

    y: float


def test_a_kind_registered_in_its_own_module_plans_with_no_other_change(monkeypatch) -> None:
    monkeypatch.setattr(targets.registry, "TARGET_KINDS", dict(TARGET_KINDS))

    @target_kind(MirrorTarget, "mirror")
    def mirror(target: MirrorTarget, given: TargetInput) -> TargetPoints:
        points = given.start * [1.0, -1.0] + [0.0, 2.0 * target.y]
        return TargetPoints(points, {"mirror_y": target.y})

    assert MirrorTarget in targets.registry.TARGET_KINDS  # in the copy only
    start = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.5]])
    request = TransformationRequest(start, MirrorTarget(3.0), RobotLimits(0.1, 1.0, 2.0))  # type: ignore[arg-type]
    result = plan_transformation(request)
    assert result.goals.assignment_method == "keep"
    np.testing.assert_allclose(result.goals.goals, [[0.0, 6.0], [1.0, 6.0], [2.0, 5.5]])
    assert result.goals.details == {"mirror_y": 3.0}
    assert result.result.status.value == "ok"


def test_a_target_of_no_registered_kind_is_bad_input_naming_the_target() -> None:
    start = np.array([[0.0, 0.0], [1.0, 0.0]])
    request = TransformationRequest(start, object(), RobotLimits(0.1, 1.0, 2.0))  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError) as err:
        resolve_goals(request)
    assert err.value.field == "target"
