"""What a user should know about an ``ok`` plan although it is valid: the warnings the pipeline
adds once the plan is chosen (the goals' own come from the planner): a long plan, a "c2" curve
much longer than its linear plan, a 3-D plan that flies below its starts and goals with nothing
bounding z. One function per warning; :func:`plan_warnings` lists them."""

from __future__ import annotations

import numpy as np

from planner.problem import Plan, Problem
from planner.smooth import Trajectory
from planner.transformation import long_plan_warning

#: A "c2" curve longer than this times its linear plan is warned of (rest to rest at every
#: waypoint, where the optimiser found nothing shorter in time).
C2_SLOW = 1.5
#: How far (m) below its lowest start or goal a 3-D plan without a workspace may fly unwarned.
FLOOR_SLACK = 1e-3


def slow_c2_warning(makespan: float, linear: Plan) -> str | None:
    if not makespan > C2_SLOW * linear.makespan:
        return None
    return (
        f"the C2 curve takes {makespan:.4g} s, {makespan / linear.makespan:.2f} times the "
        f"linear plan's {linear.makespan:.4g} s: the curve optimiser found nothing shorter than "
        "stopping at every waypoint in the time it had; a higher planner.time_limit_s gives it "
        "more"
    )


def floor_warning(problem: Problem, linear: Plan, curve: Trajectory | None) -> str | None:
    """A 3-D plan with no workspace that flies below its lowest start or goal: nothing bounds z
    then (no floor at z = 0 is assumed), and a vehicle may meet the ground."""
    if problem.dim != 3 or problem.workspace is not None:
        return None
    lowest = _lowest_z(linear, curve)
    ends = float(min(problem.starts[:, 2].min(), problem.goals[:, 2].min()))
    if not lowest < ends - FLOOR_SLACK:
        return None
    return (
        f"the plan flies as low as z = {lowest:.3g} m, {ends - lowest:.3g} m below its "
        f"lowest start or goal (z = {ends:.3g} m), and nothing bounds z without a workspace (no "
        "floor is assumed): give workspace.min[2] (the floor) to keep every robot above it"
    )


def _lowest_z(linear: Plan, curve: Trajectory | None) -> float:
    """The lowest centre height (m) of the plan answered: the curve's, on a fine sampling of
    it, or the linear plan's waypoints (linear in between, so its lowest is at one)."""
    if curve is None:
        return float(linear.positions[..., 2].min())
    t = np.linspace(curve.times[0], curve.times[-1], 50 * curve.pieces + 1)
    return float(curve.evaluate(t)[..., 2].min())


def plan_warnings(
    problem: Problem,
    smoothness: str,
    linear: Plan,
    curve: Trajectory | None,
    lower_bound: float | None,
) -> list[str | None]:
    """Every warning of an ``ok`` plan made from ``linear`` (and flown as ``curve`` when it is
    smooth); None where a warning does not apply."""
    makespan = linear.makespan if curve is None else curve.makespan
    return [
        long_plan_warning(makespan, lower_bound),
        slow_c2_warning(makespan, linear) if smoothness == "c2" else None,
        floor_warning(problem, linear, curve),
    ]


__all__ = ["C2_SLOW", "floor_warning", "plan_warnings", "slow_c2_warning"]
