"""Named problems shared by the trajectory and certificate tests."""

from __future__ import annotations

import numpy as np

from planner.problem import Obstacle, Problem, RobotLimits

ROBOT = RobotLimits(radius=0.1, max_speed=1.0, max_accel=2.0)


def rectangle(x0: float, y0: float, x1: float, y1: float) -> Obstacle:
    return Obstacle.from_points([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def head_on_swap() -> Problem:
    """Two robots swap places along the x axis."""
    return Problem.build([[-1.0, 0.0], [1.0, 0.0]], [[1.0, 0.0], [-1.0, 0.0]], ROBOT)


def cross4() -> Problem:
    """Four robots on the axes, each to the opposite point: every line crosses at the origin."""
    s = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    return Problem.build(s, -s, ROBOT)


def antipodal(n: int = 8, radius: float | None = None) -> Problem:
    """n robots on a circle, each to the opposite point (keep assignment)."""
    if radius is None:
        radius = max(1.0, 1.3 * 2 * ROBOT.radius / (2 * np.sin(np.pi / n)))
    ang = 2 * np.pi * np.arange(n) / n
    s = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return Problem.build(s, -s, ROBOT)


def tunnel(n: int = 5, width: float = 0.6) -> Problem:
    """Two rectangles leave a corridor of ``width`` along the x axis; robots cross it."""
    half = width / 2
    walls = (rectangle(-0.5, half, 0.5, half + 1.5), rectangle(-0.5, -half - 1.5, 0.5, -half))
    ys = 0.3 * (np.arange(n) - (n - 1) / 2)
    s = np.stack([np.full(n, -1.5), ys], axis=1)
    g = np.stack([np.full(n, 1.5), ys], axis=1)
    return Problem.build(s, g, ROBOT, walls)


def closed_room() -> Problem:
    """A robot inside a room whose only door (0.15 m) is narrower than 2R = 0.2 m."""
    walls = (
        rectangle(-1.2, -1.2, 1.2, -1.0),  # floor
        rectangle(-1.2, 1.0, 1.2, 1.2),  # ceiling
        rectangle(-1.2, -1.0, -1.0, 1.0),  # left wall
        rectangle(1.0, -1.0, 1.2, -0.075),  # right wall, lower part
        rectangle(1.0, 0.075, 1.2, 1.0),  # right wall, upper part
    )
    return Problem.build([[0.0, 0.0], [0.0, 0.5]], [[2.0, 0.0], [2.0, 0.5]], ROBOT, walls)


def goal_in_obstacle() -> Problem:
    return Problem.build(
        [[0.0, 0.0], [0.0, 1.0]], [[2.0, 0.0], [2.0, 1.0]], ROBOT, (rectangle(1.8, -0.2, 2.2, 0.2),)
    )


def crossing_pair() -> Problem:
    """Two robots whose lines cross at the origin at the same time when synchronised."""
    return Problem.build([[-1.0, 0.0], [0.0, -1.0]], [[1.0, 0.0], [0.0, 1.0]], ROBOT)
