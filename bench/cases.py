"""Benchmark cases: named problems whose method goals come from the product's own methods
(:func:`planner.mobius.mobius_goals`, :func:`planner.macroscopic.macroscopic_transform`); the
other goals (antipodes, random boxes, tunnels, grids) are built here with numpy.

Every case is a :class:`planner.problem.Problem` with robots of radius 0.1 m, speed 1 m/s and
acceleration 2 m/s^2 unless stated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from planner.formation import Formation
from planner.macroscopic import MacroscopicResult, macroscopic_transform
from planner.mobius import mobius_goals
from planner.problem import Obstacle, PlanResult, Problem, RobotLimits
from planner.trajectory import PlanOptions, plan_trajectory

ROBOT = RobotLimits(radius=0.1, max_speed=1.0, max_accel=2.0)
R = ROBOT.radius


@dataclass(frozen=True)
class Case:
    name: str
    n: int
    build: Callable[[], Problem]
    time_limit_s: float = 20.0
    #: Plans the built problem itself instead of ``plan_trajectory(problem, "auto")``.
    plan: Callable[[Problem], PlanResult] | None = None
    #: Spend the time left shortening the first certified plan (PlanOptions.refine).
    refine: bool = False


def polygon(n: int, radius: float, offset: float = 0.0) -> NDArray[np.float64]:
    """Regular n-gon of ``radius`` (m), robot i at angle offset + 2 pi i / n; shape (n, 2)."""
    ang = offset + 2 * np.pi * np.arange(n) / n
    return radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)


def polygon_radius(n: int, gap: float = 2.5 * R) -> float:
    """Smallest radius giving neighbours ``gap`` apart, at least 1 m."""
    return max(1.0, gap / (2 * np.sin(np.pi / n)))


def polygon_to_line(n: int) -> Problem:
    """Method 2's goals, as the product makes them: the exact circle-to-line Möbius map with the
    pole mid-gap and auto magnification (neighbours on the line at least 2.5R apart), keep."""
    starts = Formation(n, polygon_radius(n)).positions()
    goals = mobius_goals(starts, "circle_to_line", robot_radius=R, margin=0.25).goals
    return Problem.build(starts, goals, ROBOT)


def _macro(n: int) -> MacroscopicResult:
    """Method 1 onto a line (s_y = 0) with the automatic inflation of s_x."""
    return macroscopic_transform(Formation(n, polygon_radius(n)), ("auto", 0.0), robot_radius=R)


def polygon_to_line_macro(n: int) -> Problem:
    """Polygon to the line of method 1 (macroscopic transformation, s_x auto, s_y = 0)."""
    return Problem.build(Formation(n, polygon_radius(n)).positions(), _macro(n).goals, ROBOT)


def plan_macro(n: int, problem: Problem, time_limit_s: float = 20.0) -> PlanResult:
    """Method 1's own path (transform included), planned by the registry's ``formation`` planner
    (which follows the pattern's path) and certified like every plan."""
    with_path = Problem.build(problem.starts, problem.goals, problem.robot, (), _macro(n).path)
    return plan_trajectory(with_path, "formation", PlanOptions(time_limit_s=time_limit_s))


def antipodal(n: int) -> Problem:
    """Robot i on a circle goes to the opposite point (keep assignment)."""
    r = max(1.0, 1.3 * 2 * R / (2 * np.sin(np.pi / n)))
    s = polygon(n, r)
    return Problem.build(s, -s, ROBOT)


def _spread(rng: np.random.Generator, n: int, side: float, gap: float) -> NDArray[np.float64]:
    pts: list[NDArray[np.float64]] = []
    while len(pts) < n:
        p = rng.uniform(0, side, 2)
        if all(np.linalg.norm(p - q) >= gap for q in pts):
            pts.append(p)
    return np.array(pts)


def random_box(n: int, seed: int = 0) -> Problem:
    """Random starts and goals (>= 3R apart) in a square box, min_sum assignment."""
    rng = np.random.default_rng(seed)
    side = 0.6 * np.sqrt(n) + 1.0
    s = _spread(rng, n, side, 3 * R)
    g = _spread(rng, n, side, 3 * R)
    cost = ((s[:, None, :] - g[None, :, :]) ** 2).sum(axis=2)
    _, col = linear_sum_assignment(cost)
    return Problem.build(s, g[col], ROBOT)


def rectangle(x0: float, y0: float, x1: float, y1: float) -> Obstacle:
    return Obstacle.from_points([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def tunnel(n: int, width: float = 0.6) -> Problem:
    """Two rectangles (1 m long) leave a corridor of ``width`` (m); robots in a block of rows
    0.3 m apart on the left go to the mirrored block on the right (keep assignment)."""
    half = width / 2
    rows = min(n, 4)
    walls = (
        rectangle(-0.5, half, 0.5, half + 2.0),
        rectangle(-0.5, -half - 2.0, 0.5, -half),
    )
    idx = np.arange(n)
    x = -1.0 - 0.3 * (idx // rows)
    y = 0.3 * (idx % rows - (rows - 1) / 2)
    s = np.stack([x, y], axis=1)
    g = np.stack([-x, y], axis=1)
    return Problem.build(s, g, ROBOT, walls)


def polygon_to_grid(n: int) -> Problem:
    """Polygon (neighbours 3R apart) to a square grid (3R spacing), min_sum assignment."""
    s = polygon(n, polygon_radius(n, 3 * R))
    side = int(np.ceil(np.sqrt(n)))
    ij = np.stack(np.divmod(np.arange(n), side), axis=1).astype(float)
    g = 3 * R * (ij - ij.mean(axis=0))
    cost = ((s[:, None, :] - g[None, :, :]) ** 2).sum(axis=2)
    _, col = linear_sum_assignment(cost)
    return Problem.build(s, g[col], ROBOT)


def all_cases() -> list[Case]:
    # functools.partial binds n now (a lambda in a loop would see the last n) and keeps the types.
    cases = [Case("polygon_to_line", n, partial(polygon_to_line, n)) for n in (6, 17, 25, 100)]
    cases += [
        Case(
            "polygon_to_line_macro",
            n,
            partial(polygon_to_line_macro, n),
            plan=partial(plan_macro, n),
        )
        for n in (6, 17, 25, 100)
    ]
    cases += [Case("antipodal_keep", n, partial(antipodal, n)) for n in (8, 20, 50, 100)]
    cases += [Case("random_box_min_sum", n, partial(random_box, n)) for n in (20, 100)]
    cases += [Case("tunnel", n, partial(tunnel, n)) for n in (5, 6, 10, 20)]
    cases += [Case("tunnel_refined", n, partial(tunnel, n), refine=True) for n in (5, 6, 10, 20)]
    cases += [Case("polygon_to_grid_min_sum", 1000, partial(polygon_to_grid, 1000), 10.0)]
    return cases
