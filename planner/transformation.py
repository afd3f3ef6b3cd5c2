"""From a transformation request to goals, an assignment, a case and a certified plan.

This is the one place that knows every kind of target (docs/model.md sections 2 to 5); the service,
the CLI, the client and the batch jobs all call :func:`resolve_goals` and
:func:`plan_transformation`. Everything here is plain dataclasses and numpy arrays.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray
from planner.assignment import assign_goals
from planner.bounds import makespan_lower_bound, path_length_lower_bound
from planner.cases import Case, classify
from planner.errors import InvalidInputError
from planner.formation import Formation
from planner.macroscopic import Angle, macroscopic_transform
from planner.mobius import MapName, MobiusMap, MobiusResult, mobius_goals
from planner.pattern_path import MacroscopicPath
from planner.problem import Obstacle, PlanResult, Problem, RobotLimits
from planner.trajectory import PlanOptions, plan_trajectory
from planner.trajectory.options import AcceptFn
from planner.transforms import rotate, rotate_about_robot, translate
from planner.validation import as_points, check_separation


@dataclass(frozen=True)
class PointsTarget:
    """Explicit goals (M, 2); the assignment decides who takes which."""

    points: FloatArray


@dataclass(frozen=True)
class ElementaryTarget:
    """Rotate by ``rotate`` (rad) about the centroid or robot ``about``, then translate (m)."""

    rotate: float = 0.0
    about: int | Literal["centroid"] = "centroid"
    translate: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class MacroscopicTarget:
    """Method 1: shaping radii (m; s_x may be ``"auto"``); ``rotation`` and
    ``corrective_rotation`` in rad, ``"auto"``, or None (none)."""

    shaping_radii: tuple[float | Literal["auto"], float]
    rotation: Angle = "auto"
    corrective_rotation: Angle | None = "auto"


@dataclass(frozen=True)
class MobiusTarget:
    """Method 2 (docs/model.md section 4)."""

    map: MapName = "circle_to_line"
    variant: Literal["exact", "paper"] = "exact"
    magnification: float | Literal["auto"] = "auto"
    coefficients: MobiusMap | None = None
    line_offset: float = 1.0
    margin: float = 0.25
    line_angle: float | None = None  # rad; circle_to_line's line direction (None: horizontal)


Target = PointsTarget | ElementaryTarget | MacroscopicTarget | MobiusTarget


@dataclass(frozen=True)
class TransformationRequest:
    """Start points (N, 2), with the primitives when given as a polygon; target; limits; options."""

    start: FloatArray
    target: Target
    robot: RobotLimits
    start_formation: Formation | None = None
    obstacles: tuple[Obstacle, ...] = ()
    assignment: str | None = None  # default: min_sum for explicit goals, keep for method targets
    method: str = "auto"
    time_limit_s: float = 10.0
    refine: bool = False  # spend the time left shortening the first certified plan
    case_tol: float = 1e-6


@dataclass(frozen=True)
class Goals:
    """Where robot i ends (``goals[i]``), which target point it took, and the case of P -> Q."""

    goals: FloatArray
    assignment: NDArray[np.intp]
    case: Case
    assignment_method: str
    details: dict[str, Any] = field(default_factory=dict)
    pattern_path: MacroscopicPath | None = None
    #: Method 2's map, frame and magnification: what undoes the goals exactly (``invert``).
    mobius: MobiusResult | None = None
    #: What the user should know about these goals although they are valid (in words).
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class _TargetPoints:
    points: FloatArray  # (N, 2) m, in the method's own order
    details: dict[str, Any] = field(default_factory=dict)
    path: MacroscopicPath | None = None
    mobius: MobiusResult | None = None
    warnings: tuple[str, ...] = ()


#: A line of goals longer than this many times the evenly spaced line with its smallest gap is
#: worth a warning (the exact circle-to-line map spreads the line as n squared).
SPREAD_WARNING_RATIO = 4.0


def _spread_warnings(goals: FloatArray) -> tuple[str, ...]:
    """A warning when collinear ``goals`` (N, 2) span much more than the same number of robots
    evenly spaced at their smallest gap would."""
    n = goals.shape[0]
    if n < 3:
        return ()
    centre = goals.mean(axis=0)
    _, _, vt = np.linalg.svd(goals - centre)
    along = (goals - centre) @ vt[0]
    order = np.sort(along)
    gaps = np.diff(order)
    span = float(order[-1] - order[0])
    even = float(gaps.min()) * (n - 1)
    if even <= 0 or span <= SPREAD_WARNING_RATIO * even:
        return ()
    return (
        f"the Möbius line is {span:.4g} m long, {span / even:.3g} times an evenly spaced line "
        f"of {n} robots with the same smallest gap ({even:.4g} m), so the plan takes long; "
        "a macroscopic target, explicit points or a smaller magnification give a shorter line",
    )


#: A plan longer than this (s) is worth a warning, whatever the method: ten minutes is long for
#: a swarm to change formation, and usually means a target far larger than the start.
LONG_PLAN_S = 600.0


def long_plan_warning(makespan: float, lower_bound: float | None = None) -> str | None:
    """A warning when a plan's ``makespan`` (s) is beyond :data:`LONG_PLAN_S`, with the least
    time any plan could take (``lower_bound``, s) when known; else None."""
    if not makespan > LONG_PLAN_S:
        return None
    least = ""
    if lower_bound is not None and math.isfinite(lower_bound):
        least = f"; no plan of these goals at these limits takes less than {lower_bound:.0f} s"
    return (
        f"the plan takes {makespan:.0f} s ({makespan / 60:.0f} min), more than "
        f"{LONG_PLAN_S:.0f} s{least}: goals closer to the start (a smaller target) or a higher "
        "robot.max_speed make it shorter"
    )


def with_warnings(result: TransformationResult, *warnings: str | None) -> TransformationResult:
    """``result`` whose goals also carry ``warnings`` (None entries skipped)."""
    extra = tuple(w for w in warnings if w)
    if not extra:
        return result
    goals = replace(result.goals, warnings=result.goals.warnings + extra)
    return replace(result, goals=goals)


def _target_points(req: TransformationRequest, deadline: float | None) -> _TargetPoints:
    """Target points in the method's own order, details, and what the method made them from."""
    p = req.start
    t = req.target
    if isinstance(t, PointsTarget):
        return _TargetPoints(as_points(t.points, "target.points"))
    if isinstance(t, ElementaryTarget):
        if t.about == "centroid":
            q = rotate(p, t.rotate)
        else:
            q = rotate_about_robot(p, t.rotate, int(t.about))
        if t.about != "centroid" and any(t.translate):
            raise InvalidInputError(
                "target.elementary.translate", "a pivot robot stays fixed, so it cannot translate"
            )
        return _TargetPoints(translate(q, np.asarray(t.translate)))
    if isinstance(t, MacroscopicTarget):
        if req.start_formation is None:
            raise InvalidInputError(
                "start", "the macroscopic method needs a polygon start (its primitives n, r, e)"
            )
        res = macroscopic_transform(
            req.start_formation,
            t.shaping_radii,
            robot_radius=req.robot.radius,
            rotation=t.rotation,
            corrective_rotation=t.corrective_rotation,
            deadline=deadline,
        )
        details = {
            "rotation_deg": math.degrees(res.rotation),
            "corrective_rotation_deg": math.degrees(res.corrective_rotation),
            "deflation_min_separation": res.min_separation,
        }
        return _TargetPoints(res.goals, details, path=res.path, warnings=res.warnings)
    if isinstance(t, MobiusTarget):
        m = mobius_goals(
            p,
            t.map,
            robot_radius=req.robot.radius,
            variant=t.variant,
            magnification=t.magnification,
            margin=t.margin,
            custom=t.coefficients,
            line_offset=t.line_offset,
            line_angle=t.line_angle,
        )
        details = {
            "magnification": m.magnification,
            "pole_rotation_deg": math.degrees(m.pre_rotation),
            "local_scale": m.frame.scale,
        }
        return _TargetPoints(m.goals, details, mobius=m, warnings=_spread_warnings(m.goals))
    raise InvalidInputError("target", f"unknown target kind {type(t).__name__}")


def resolve_goals(req: TransformationRequest, deadline: float | None = None) -> Goals:
    """Goals, assignment and case for ``req``; raises InvalidInputError / InfeasibleError, and
    TimeLimitError past ``deadline`` (``time.monotonic()``) where making goals can take long."""
    check_separation(req.start, req.robot.radius, "start")
    target = _target_points(req, deadline)
    points, path = target.points, target.path
    if points.shape != req.start.shape:
        raise InvalidInputError(
            "target", f"{points.shape[0]} goals for {req.start.shape[0]} robots"
        )
    check_separation(points, req.robot.radius, "target")
    explicit = isinstance(req.target, PointsTarget)
    method = req.assignment or ("min_sum" if explicit else "keep")
    assignment = assign_goals(req.start, points, method)
    goals = points[assignment]
    if path is not None and method != "keep":
        path = None  # the pattern's own path takes robot i to its own slot only
    case = classify(req.start, goals, req.case_tol)
    return Goals(
        goals, assignment, case, method, target.details, path, target.mobius, target.warnings
    )


@dataclass(frozen=True)
class TransformationResult:
    goals: Goals
    result: PlanResult
    metrics: dict[str, float]
    problem: Problem  # the validated starts, assigned goals, limits and obstacles that were planned


def _metrics(problem: Problem, result: PlanResult) -> dict[str, float]:
    lim = problem.robot
    m = {
        "makespan_lower_bound": makespan_lower_bound(
            problem.starts, problem.goals, lim.max_speed, lim.max_accel
        ),
        "path_length_lower_bound": path_length_lower_bound(problem.starts, problem.goals),
    }
    if result.plan is not None:
        m["makespan"] = result.plan.makespan
        m["path_length_sum"] = float(result.plan.path_lengths.sum())
    if result.certificate is not None:
        m["min_separation"] = result.certificate.min_separation
    return m


def plan_transformation(
    req: TransformationRequest, accept: AcceptFn | None = None
) -> TransformationResult:
    """Goals and a certified plan (accepted by ``accept``, if given: ``PlanOptions.accept``).
    Bad input raises; an infeasible plan is a status.

    Method 1's path travels with the problem (``Problem.pattern``), so the registry's
    ``formation`` planner can follow it and ``auto`` falls back to the others if it fails."""
    started = time.monotonic()
    goals = resolve_goals(req, started + req.time_limit_s)
    problem = Problem.build(req.start, goals.goals, req.robot, req.obstacles, goals.pattern_path)
    options = PlanOptions(
        time_limit_s=req.time_limit_s,
        deadline=started + req.time_limit_s,
        refine=req.refine,
        accept=accept,
    )
    result = plan_trajectory(problem, req.method, options)
    return TransformationResult(goals, result, _metrics(problem, result), problem)
