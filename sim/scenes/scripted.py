"""Scenes that follow the product's certified plans: the slots run the plan, the robots follow.

A scripted scene is a sequence of *legs*, each a plan the product made and certified
(:func:`planner.transformation.plan_transformation`, or :func:`planner.trajectory.plan_trajectory`
for a problem the product built). The legs join end to start, so together they are one waypoint
sequence; the slots move along it exactly (linear between waypoints) and the robots follow on
their springs. A run is done when, after the last leg, every robot is within ``settle_tol * R``
of its final slot; ``time_taken`` is that instant, so it is the plans' makespan plus the time the
springs need to catch up. Nothing here chooses a goal or a timing: the product does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner._types import FloatArray
from planner.problem import Plan, PlanResult, Status
from planner.targets import ElementaryTarget
from planner.transformation import (
    TransformationRequest,
    TransformationResult,
    plan_transformation,
)
from sim.integrator import plan_reference
from sim.scenes.swarm import PROGRESS_EVERY, Progress, Recorder, SceneResult, Swarm, SwarmParams
from sim.scenes.walls import Walls

#: Steps allowed after the last leg for the robots to settle, unless a step cap is given.
SETTLE_STEPS = 3000
#: Time limit (s) the product gets for planning one leg.
PLAN_TIME_LIMIT_S = 60.0


class UncertifiedPlanError(RuntimeError):
    """The product returned no certified plan for a leg of a scene (its status and reason)."""


@dataclass(frozen=True)
class Leg:
    """One certified plan of a scene: ``plan`` (times (K+1,) s, positions (K+1, n, 2) m), the
    planner that made it and JSON-ready ``details`` of the method."""

    name: str
    plan: Plan
    planner: str
    details: dict[str, Any]

    @property
    def makespan(self) -> float:
        return self.plan.makespan

    def summary(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "planner": self.planner,
            "makespan": self.makespan,
            **self.details,
        }


def certified_leg(name: str, outcome: PlanResult, details: dict[str, Any] | None = None) -> Leg:
    """The leg for a planner's ``outcome``; raises UncertifiedPlanError unless it is ``ok``."""
    if outcome.status is not Status.OK or outcome.plan is None:
        raise UncertifiedPlanError(
            f"{name}: the product returned no certified plan ({outcome.status.value}: "
            f"{outcome.reason})"
        )
    return Leg(name, outcome.plan, outcome.solver.method, dict(details or {}))


def transformation_leg(
    name: str, request: TransformationRequest
) -> tuple[Leg, TransformationResult]:
    """Plan ``request`` with the product's pipeline; the leg and the whole result."""
    result = plan_transformation(request)
    details: dict[str, Any] = {"case": result.goals.case.value, **result.goals.details}
    return certified_leg(name, result.result, details), result


def translation_leg(
    name: str, start: FloatArray, shift: FloatArray, walls: Walls, p: SwarmParams
) -> Leg:
    """Move the slots at ``start`` (n, 2) rigidly by ``shift`` (2,) m past ``walls``: the
    product's elementary translation, planned around the walls."""
    request = TransformationRequest(
        start=start,
        target=ElementaryTarget(translate=(float(shift[0]), float(shift[1]))),
        robot=p.slot_limits(),
        obstacles=walls,
        time_limit_s=PLAN_TIME_LIMIT_S,
    )
    return transformation_leg(name, request)[0]


def join_legs(legs: list[Leg]) -> tuple[Plan, FloatArray]:
    """The legs as one plan (each starts where the previous one ended) and the start time (s)
    of every leg, shape (len(legs),)."""
    times: list[FloatArray] = []
    positions: list[FloatArray] = []
    starts = np.zeros(len(legs))
    t0 = 0.0
    for k, leg in enumerate(legs):
        plan = leg.plan
        if positions and np.abs(plan.positions[0] - positions[-1][-1]).max() > 1e-9:
            raise ValueError(f"leg {leg.name!r} does not start where the previous leg ended")
        skip = 1 if times else 0
        starts[k] = t0
        times.append(plan.times[skip:] - plan.times[0] + t0)
        positions.append(plan.positions[skip:])
        t0 += plan.makespan
    return Plan(np.concatenate(times), np.concatenate(positions)), starts


def _half_extents(slots: FloatArray) -> tuple[float, float]:
    rel = np.abs(slots - slots.mean(axis=0))
    return float(rel[:, 0].max()), float(rel[:, 1].max())


def run_legs(
    scene: str,
    legs: list[Leg],
    walls: Walls,
    p: SwarmParams,
    *,
    max_steps: int | None = None,
    extra: dict[str, Any] | None = None,
    progress: Progress | None = None,
) -> SceneResult:
    """Run the slots through ``legs`` (see the module docstring) with the robots on springs.

    ``max_steps`` defaults to the legs' duration plus :data:`SETTLE_STEPS` steps."""
    script, leg_starts = join_legs(legs)
    script_end = script.makespan
    script_steps = int(math.ceil(script_end / p.dt))
    cap = script_steps + SETTLE_STEPS if max_steps is None else int(max_steps)
    grid = p.dt * np.arange(min(cap, script_steps + 1) + 1)
    track, _ = plan_reference(script, grid)  # slots (len(grid), n, 2), final slots after the end
    final = script.positions[-1]
    leg_index = np.clip(np.searchsorted(leg_starts, grid, side="right") - 1, 0, len(legs) - 1)
    swarm = Swarm(track[0], walls, p)
    rec = Recorder()
    completed = False
    for step in range(cap):
        t = swarm.sys.time
        k = min(step, len(grid) - 1)
        slots = track[k] if t < script_end else final
        swarm.set_slots(slots, p.dt)
        x = swarm.positions
        s_x, s_y = _half_extents(slots)
        state = legs[int(leg_index[k])].name if t < script_end else "settle"
        rec.add(t, x, slots.mean(axis=0), s_x, s_y, state)
        if t >= script_end and np.linalg.norm(x - final, axis=1).max() <= p.settle_tol * p.radius:
            completed = True
            break
        swarm.sys.step(p.dt)
        if progress is not None and (step + 1) % PROGRESS_EVERY == 0:
            progress(PROGRESS_EVERY)
    info = dict(extra or {})
    info.update(
        {
            "script_time": script_end,
            "legs": [leg.summary() for leg in legs],
            "leg_start_times": {
                leg.name: float(s) for leg, s in zip(legs, leg_starts, strict=True)
            },
        }
    )
    return rec.result(scene, p, walls, completed, info)
