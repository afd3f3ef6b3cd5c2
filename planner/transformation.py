"""From a transformation request to goals, an assignment, a case and a certified plan.

Every kind of target (docs/model.md sections 2 to 5) is a module of :mod:`planner.targets`, looked
up by its type here; the service, the CLI, the client and the batch jobs all call
:func:`resolve_goals` and :func:`plan_transformation`. Everything here is plain dataclasses and
numpy arrays.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray
from planner.assignment import assign_goals
from planner.bounds import makespan_lower_bound, path_length_lower_bound
from planner.cases import Case, classify
from planner.errors import InvalidInputError
from planner.formation import Formation
from planner.mobius import MobiusResult
from planner.pattern_path import MacroscopicPath
from planner.placement import Placement
from planner.problem import Obstacle, PlanResult, Problem, RobotLimits
from planner.targets import Target, TargetInput, kind_of
from planner.trajectory import PlanOptions, plan_trajectory
from planner.trajectory.options import AcceptFn
from planner.validation import check_separation
from planner.workspace import Workspace


@dataclass(frozen=True)
class TransformationRequest:
    """Start points (N, D), D = 2 or 3, with the primitives when given as a polygon; target;
    limits; options."""

    start: FloatArray
    target: Target
    robot: RobotLimits
    start_formation: Formation | None = None
    obstacles: tuple[Obstacle, ...] = ()
    assignment: str | None = None  # default: the kind's (min_sum for explicit goals, else keep)
    method: str = "auto"
    time_limit_s: float = 10.0
    refine: bool = False  # spend the time left shortening the first certified plan
    #: The longest plan worth planning (s), or None: goals no plan can reach within it are
    #: refused before planning (:func:`check_plan_length`).
    max_plan_s: float | None = None
    case_tol: float = 1e-6
    workspace: Workspace | None = None  # the box of centres (planner.workspace)
    #: A polygon start placed in space: ``start`` stays the pattern's plane, where the targets
    #: act, and :meth:`starts` are the placed points (planner.placement).
    placement: Placement | None = None

    def starts(self) -> FloatArray:
        """The robots' starts as planned: ``start``, placed in space if there is a placement."""
        return self.start if self.placement is None else self.placement.lift(self.start)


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


def check_plan_length(problem: Problem, max_plan_s: float | None) -> None:
    """Refuse, before any planning, goals that no plan reaches within ``max_plan_s`` seconds:
    InvalidInputError naming ``target``, with the least time any plan takes (the slowest
    robot's rest-to-rest time along its straight line, a true lower bound), that robot's
    distance, and what makes it shorter. Such a request would otherwise spend its whole time
    limit planning a motion nobody flies (a 1,000-robot polygon of radius 40 m to a Möbius line
    asks for 48 h)."""
    if max_plan_s is None:
        return
    lim = problem.robot
    lengths = np.linalg.norm(problem.goals - problem.starts, axis=1)
    least = makespan_lower_bound(problem.starts, problem.goals, lim.max_speed, lim.max_accel)
    if not least > max_plan_s:
        return
    far = int(np.argmax(lengths))
    raise InvalidInputError(
        "target",
        f"no plan of these goals takes less than {least:.0f} s ({least / 3600:.1f} h): robot "
        f"{far} travels {lengths[far]:.4g} m at robot.max_speed {lim.max_speed:g} m/s; plans "
        f"longer than {max_plan_s:.0f} s are refused before planning. A smaller target or "
        "start, fewer robots (method 2's line grows with n), or a higher robot.max_speed make "
        "it shorter",
    )


def with_warnings(result: TransformationResult, *warnings: str | None) -> TransformationResult:
    """``result`` whose goals also carry ``warnings`` (None entries skipped)."""
    extra = tuple(w for w in warnings if w)
    if not extra:
        return result
    goals = replace(result.goals, warnings=result.goals.warnings + extra)
    return replace(result, goals=goals)


def resolve_goals(req: TransformationRequest, deadline: float | None = None) -> Goals:
    """Goals, assignment and case for ``req``; raises InvalidInputError / InfeasibleError, and
    TimeLimitError past ``deadline`` (``time.monotonic()``) where making goals can take long."""
    start = req.starts()
    check_separation(req.robot.metric(start), req.robot.radius, "start", req.robot.margin)
    kind = kind_of(req.target)
    target = kind.points(
        req.target, TargetInput(req.start, req.start_formation, req.robot.radius, deadline)
    )
    points, path = target.points, target.path
    if req.placement is not None:
        # The target acted in the pattern's own plane (or gave points in space): placed alike.
        if points.shape[1] == 2:
            points = req.placement.lift(points)
        if path is not None:  # method 1's path moves the pattern in its plane, placed alike
            path = replace(path, placement=req.placement)
    if points.shape[1] != start.shape[1]:
        raise InvalidInputError(
            f"target.{kind.name}",
            f"points have {points.shape[1]} coordinates, the starts {start.shape[1]}: "
            "start and target need the same dimension",
        )
    if points.shape != start.shape:
        raise InvalidInputError("target", f"{points.shape[0]} goals for {start.shape[0]} robots")
    check_separation(req.robot.metric(points), req.robot.radius, "target", req.robot.margin)
    method = req.assignment or kind.assignment
    assignment = assign_goals(start, points, method)
    goals = points[assignment]
    if path is not None and method != "keep":
        path = None  # the pattern's own path takes robot i to its own slot only
    case = classify(start, goals, req.case_tol)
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
    req: TransformationRequest, accept: AcceptFn | None = None, deadline: float | None = None
) -> TransformationResult:
    """Goals and a certified plan (accepted by ``accept``, if given: ``PlanOptions.accept``).
    Bad input raises; an infeasible plan is a status.

    ``deadline`` (a ``time.monotonic()`` instant) is the request's, when its caller made it
    (before parsing); else it is ``req.time_limit_s`` from now. Making the goals and the plan
    both watch it.

    Method 1's path travels with the problem (``Problem.pattern``), so the registry's
    ``formation`` planner can follow it and ``auto`` falls back to the others if it fails."""
    if deadline is None:
        deadline = time.monotonic() + req.time_limit_s
    goals = resolve_goals(req, deadline)
    # resolve_goals has checked both sets for 2R: the problem need not check them again.
    problem = Problem.build(
        req.starts(),
        goals.goals,
        req.robot,
        req.obstacles,
        goals.pattern_path,
        separated=True,
        workspace=req.workspace,
    )
    check_plan_length(problem, req.max_plan_s)
    options = PlanOptions(
        time_limit_s=req.time_limit_s,
        deadline=deadline,
        refine=req.refine,
        accept=accept,
    )
    result = plan_trajectory(problem, req.method, options)
    return TransformationResult(goals, result, _metrics(problem, result), problem)
