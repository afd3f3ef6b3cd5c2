"""``POST /formations``: robot positions and secondary primitives of a polygonal formation."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from api.contract.schemas import FormationResponse, PolygonParams
from api.contract.targets import formation_from_schema
from api.service.decoding import StrictJSONRoute
from api.service.problems import PROBLEM_RESPONSES
from api.service.settings import Settings, SettingsDep, enforce_robot_limit
from planner.errors import InvalidInputError

router = APIRouter(tags=["formations"], route_class=StrictJSONRoute)


def describe_formation(params: PolygonParams, settings: Settings) -> dict[str, Any]:
    """Positions (n, 2) m and secondary primitives of ``params`` (fields named from the body)."""
    enforce_robot_limit(params.n, "n", settings)
    try:
        formation = formation_from_schema(params, "polygon")
    except InvalidInputError as exc:
        raise InvalidInputError(exc.field.removeprefix("polygon."), exc.reason) from None
    return {
        "n": formation.n,
        "positions": formation.positions().tolist(),
        "secondary": formation.secondary(),
    }


@router.post(
    "/formations",
    response_model=FormationResponse,
    responses=PROBLEM_RESPONSES,
    summary="Positions of a polygonal formation",
)
def formations(body: PolygonParams, settings: SettingsDep) -> dict[str, Any]:
    """Robot i at angle ``orientation + i*theta`` on the ellipse (r*e, r/e) around the centroid.
    Cheap (O(n)), so it runs in the thread pool rather than the planning pool."""
    return describe_formation(body, settings)
