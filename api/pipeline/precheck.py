"""The checks of a request that need no planning: done where the request arrives, before it
waits for a planning process, so invalid input is a 422 at once whatever the load.

They are the same checks the planner runs again (it trusts nothing it is given): the request
converts to planner types (formations, obstacles as simple polygons, limits) and its starts keep
2R apart and R from every obstacle. A request with many obstacle vertices has only its starts
checked here (``obstacles=False``): validating its polygons (a few milliseconds per 1,000
vertices) is left to the planning process, which does it anyway, under the request's deadline,
so it is done once.
"""

from __future__ import annotations

from api.contract import schemas as s
from api.contract.convert import request_from_schema
from planner.problem import check_starts_clear
from planner.validation import check_separation

#: Robots and obstacle vertices up to which :func:`precheck` takes well under a millisecond.
SMALL_ROBOTS = 200
SMALL_VERTICES = 200


def is_small(request: s.TransformRequest) -> bool:
    """Whether :func:`precheck` of ``request`` is cheap enough to run on an event loop."""
    counted = s.robot_count(request.start)
    robots = counted[1] if counted else 0
    vertices = sum(len(o.polygon) for o in request.obstacles)
    return robots <= SMALL_ROBOTS and vertices <= SMALL_VERTICES


def precheck(request: s.TransformRequest, *, obstacles: bool = True) -> None:
    """Raise InvalidInputError naming the field if ``request`` cannot be planned as given
    (without ``obstacles``, leaving the obstacles to the planning process)."""
    req = request_from_schema(request, obstacles=obstacles)
    start = req.starts()
    check_separation(req.robot.metric(start), req.robot.radius, "start", req.robot.margin)
    check_starts_clear(start, req.robot, req.obstacles)
