"""Planar planners on level 3D problems (planner/trajectory/level.py): every start and goal at
one height, so ``lanes`` plans the plane at that height and its plan, lifted, is the 3D plan."""

from __future__ import annotations

import numpy as np
import pytest

from planner.errors import InvalidInputError
from planner.problem import Obstacle, Problem, RobotLimits, Status
from planner.trajectory import plan_trajectory
from planner.trajectory.level import level_problem
from tests.test_spatial import CRAZYFLIE, H

SQUARE = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]
Z = 1.5


def line_past_a_pillar(dim: int, **prism: float) -> Problem:
    y = 0.4 * (np.arange(6) - 2.5)
    starts = np.column_stack([np.full(6, -3.0), y])
    goals = starts + [6.0, 0.0]
    if dim == 3:
        starts, goals = (np.column_stack([p, np.full(6, Z)]) for p in (starts, goals))
        robot = CRAZYFLIE
    else:
        robot = RobotLimits(CRAZYFLIE.radius, CRAZYFLIE.max_speed, CRAZYFLIE.max_accel)
    pillar = Obstacle.from_points(SQUARE, "obstacles[0].polygon", **prism)
    return Problem.build(starts, goals, robot, (pillar,))


def test_lanes_on_a_level_problem_is_the_planar_plan_at_that_height() -> None:
    spatial = plan_trajectory(line_past_a_pillar(3, z_max=2.0), "lanes")
    flat = plan_trajectory(line_past_a_pillar(2), "lanes")
    assert spatial.status is Status.OK and flat.status is Status.OK
    assert spatial.plan is not None and flat.plan is not None
    assert np.array_equal(spatial.plan.times, flat.plan.times)
    assert np.array_equal(spatial.plan.positions[..., :2], flat.plan.positions)
    assert np.all(spatial.plan.positions[..., 2] == Z)
    assert spatial.certificate is not None and spatial.certificate.ok  # certified in 3D


def test_a_prism_out_of_reach_at_that_height_is_no_wall() -> None:
    # Its top 1.0 m: at 1.5 m a robot is more than H above it (1.0 + 0.3 < 1.5).
    low = line_past_a_pillar(3, z_max=1.0)
    assert level_problem(low, Z).obstacles == ()
    assert level_problem(line_past_a_pillar(3, z_max=1.0 + H + 0.01), Z).obstacles != ()
    out = plan_trajectory(low, "lanes")
    assert out.status is Status.OK and out.plan is not None
    assert np.allclose(out.plan.positions[..., 1], out.plan.positions[0, :, 1])  # straight on


def test_lanes_refuses_robots_at_different_heights_by_name() -> None:
    problem = line_past_a_pillar(3, z_max=2.0)
    goals = problem.goals.copy()
    goals[0, 2] += 0.5
    uneven = Problem.build(problem.starts, goals, CRAZYFLIE, problem.obstacles)
    with pytest.raises(InvalidInputError) as err:
        plan_trajectory(uneven, "lanes")
    assert err.value.field == "planner.method" and "one height" in err.value.reason
