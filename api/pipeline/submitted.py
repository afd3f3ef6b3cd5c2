"""A plan someone else made, as ``/validate`` and ``/export`` receive it: the problem it is
judged against and its waypoints, every shape checked, InvalidInputError naming the field
(``request.*`` or ``plan.*``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from api.contract import schemas as s
from api.contract.convert import problem_from_request
from planner._types import FloatArray
from planner.errors import InvalidInputError
from planner.problem import Plan, Problem


def _array(value: Any, field: str, ndim: int) -> FloatArray:
    want = {1: "(K+1,)", 2: "(N, D)", 3: "(K+1, N, D)"}[ndim]
    try:
        out = np.asarray(value, dtype=float)
    except ValueError:  # points of 2 and 3 coordinates mixed
        raise InvalidInputError(field, f"must have shape {want}, D = 2 or 3 for all") from None
    if out.ndim != ndim:
        raise InvalidInputError(field, f"must have shape {want}, got {out.shape}")
    return out


def _ragged(rows: list[list[list[float]]]) -> bool:
    return len({len(row) for row in rows}) > 1


def submitted_problem(request: s.TransformRequest, plan_in: s.PlanInput) -> tuple[Problem, Plan]:
    """The problem a submitted plan is judged against (the request's starts, limits and
    obstacles, the plan's goals) and the plan's waypoints; InvalidInputError names the field
    (``request.*`` or ``plan.*``)."""
    try:
        base = problem_from_request(request)
    except InvalidInputError as exc:
        raise InvalidInputError(f"request.{exc.field}", exc.reason) from None
    if _ragged(plan_in.waypoints):
        raise InvalidInputError("plan.waypoints", "rows of different lengths (the array is ragged)")
    times = _array(plan_in.times, "plan.times", 1)
    waypoints = _array(plan_in.waypoints, "plan.waypoints", 3)
    goals_in = plan_in.goals
    goal_points = waypoints[-1] if goals_in is None else _array(goals_in, "plan.goals", 2)
    if waypoints.shape[1] != base.n:
        raise InvalidInputError(
            "plan.waypoints", f"{waypoints.shape[1]} robots per row, the request has {base.n}"
        )
    if waypoints.shape[2] != base.dim:
        raise InvalidInputError(
            "plan.waypoints",
            f"points of {waypoints.shape[2]} coordinates, the request's have {base.dim}",
        )
    if goal_points.shape[0] != base.n:
        raise InvalidInputError(
            "plan.goals", f"{goal_points.shape[0]} goals, the request has {base.n}"
        )
    try:
        problem = Problem.build(
            base.starts, goal_points, base.robot, base.obstacles, workspace=base.workspace
        )
    except InvalidInputError as exc:
        # The plan's goals stand in for the request's target; any other field is the request's.
        if exc.field.startswith("target"):
            raise InvalidInputError(
                exc.field.replace("target", "plan.goals", 1), exc.reason
            ) from None
        raise InvalidInputError(f"request.{exc.field}", exc.reason) from None
    return problem, Plan(times=times, positions=waypoints)


__all__ = ["submitted_problem"]
