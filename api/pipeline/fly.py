"""A smooth plan flown on a quadrotor model (``formation fly``, ``POST /fly``): the plan and its
request parsed into the planner's problem and trajectory, :func:`sim.flight.fly`, and its
report as the contract's :class:`~api.contract.schemas.FlightResponse`."""

from __future__ import annotations

import numpy as np

from api.contract import schemas as s
from api.contract.convert import json_safe, trajectory_from_schema
from api.pipeline.submitted import submitted_problem
from planner.ellipsoid import SPATIAL
from planner.errors import InvalidInputError
from planner.problem import Problem, RobotLimits
from planner.smooth import Trajectory
from sim.flight import fly
from sim.flight.fly import Progress

#: The limits given to a problem built without a request: a flight does not use them.
UNUSED_LIMIT = 1.0


def flight_problem(body: s.FlyRequest) -> tuple[Problem, Trajectory]:
    """The problem (starts, goals, radius and margin, obstacles) and trajectory of ``body``;
    InvalidInputError names the field."""
    if body.plan.trajectory is None:
        raise InvalidInputError(
            "plan.trajectory", "missing: only a smooth plan (planner.smoothness 'smooth') flies"
        )
    if body.request is not None:
        problem, _ = submitted_problem(body.request, body.plan)
        return problem, trajectory_from_schema(body.plan.trajectory, problem.n, dim=problem.dim)
    if body.radius is None:
        raise InvalidInputError(
            "request", "required (the robots' radius and the obstacles), or give radius"
        )
    trajectory = trajectory_from_schema(body.plan.trajectory)
    if trajectory.dim == SPATIAL:
        raise InvalidInputError(
            "request", "required for a 3D plan: the robots' height (robot.height) and obstacles"
        )
    starts = trajectory.evaluate(trajectory.times[:1])[0]
    goals = (
        trajectory.evaluate(trajectory.times[-1:])[0]
        if body.plan.goals is None
        else np.asarray(body.plan.goals, dtype=float)
    )
    robot = RobotLimits(body.radius, UNUSED_LIMIT, UNUSED_LIMIT)
    return Problem.build(starts, goals, robot), trajectory


def fly_plan(
    body: s.FlyRequest, workers: int = 1, progress: Progress | None = None
) -> s.FlightResponse:
    """The flight report of ``body``: every robot flown on ``body.vehicle``, a planar plan at
    ``body.altitude``, a 3D plan on its own z (``workers`` processes, ``progress(done, n)`` as
    vehicles land). Raises InvalidInputError or UnavailableError (rotorpy is not installed)."""
    problem, trajectory = flight_problem(body)
    report = fly(
        problem,
        trajectory,
        body.vehicle,
        altitude=body.altitude,
        workers=workers,
        progress=progress,
    )
    return s.FlightResponse(**json_safe(report.to_dict()))


def fly_one(body: s.FlyRequest) -> s.FlightResponse:
    """:func:`fly_plan` in one process (the service's planning pool)."""
    return fly_plan(body)
