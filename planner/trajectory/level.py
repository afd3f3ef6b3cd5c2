"""A level 3D problem planned in its plane: every start and goal at one height z, so a planar
planner's plan at that height is a 3D plan (``lanes`` in 3D).

At one height every pair's vertical offset is 0, so the ellipsoid metric is the planar distance
and 2R apart horizontally is apart; a prism whose band (``z_min - H < z < z_max + H``,
:mod:`planner.prism`) holds z is a wall there, any other is never reached at that height and is
left out; the workspace is its horizontal box (z is inside it, since the starts are). So the
planar problem ``(x, y)`` of the starts and goals, with those walls and that box, has exactly the
planar plans that are 3D plans at height z, and the planar plan with z appended is certified like
any other plan, in 3D.
"""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np

from planner.problem import Obstacle, Plan, PlanResult, Problem, RobotLimits
from planner.trajectory.options import PlanOptions
from planner.trajectory.registry import PlannerFn, WhyNotFn
from planner.workspace import Workspace


def level_height(problem: Problem) -> float | None:
    """The one height of every start and goal of a 3D problem, or None."""
    if problem.dim != 3:
        return None
    z = np.concatenate([problem.starts[:, 2], problem.goals[:, 2]])
    return float(z[0]) if np.all(z == z[0]) else None


def level_problem(problem: Problem, z: float) -> Problem:
    """The planar problem of a level 3D ``problem`` at height ``z`` (module docstring)."""
    h = problem.robot.vertical
    walls = tuple(
        Obstacle(vertices=o.vertices, pieces=o.pieces)
        for o in problem.obstacles
        if o.z_min - h < z < o.z_max + h
    )
    lim = problem.robot
    robot = RobotLimits(lim.radius, lim.max_speed, lim.max_accel, lim.margin)
    box = problem.workspace
    room = None if box is None else Workspace(box.lo[:2].copy(), box.hi[:2].copy())
    return Problem.build(
        problem.starts[:, :2], problem.goals[:, :2], robot, walls, separated=True, workspace=room
    )


def level_only(method: str) -> WhyNotFn:
    """A ``why_not`` for a planar planner that plans level 3D problems in their plane."""

    def why_not(problem: Problem) -> str | None:
        if problem.dim == 2 or level_height(problem) is not None:
            return None
        return (
            f"{method} plans 3D points only when every start and goal is at one height; "
            "auto (or altitude, timing, scp, nlp) plans these"
        )

    return why_not


def on_level(fn: PlannerFn) -> PlannerFn:
    """``fn`` for planar problems, and for a level 3D problem: ``fn`` on its plane, the plan
    lifted to its height."""

    @functools.wraps(fn)
    def planner(problem: Problem, options: PlanOptions) -> PlanResult:
        z = level_height(problem)
        if z is None:
            return fn(problem, options)
        result = fn(level_problem(problem, z), options)
        if result.plan is None:
            return result
        flat = result.plan.positions
        lifted = np.concatenate([flat, np.full(flat.shape[:2] + (1,), z)], axis=2)
        return replace(result, plan=Plan(result.plan.times, lifted))

    return planner


__all__ = ["level_height", "level_only", "level_problem", "on_level"]
