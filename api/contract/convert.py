"""Conversion between the contract's schemas (api.contract.schemas) and the planner's types: the one place
that knows both. Also the error formatting shared by the CLI, the service and the batch jobs."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydantic import ValidationError

from api.contract import schemas as s
from planner.errors import InvalidInputError
from planner.formation import Formation
from planner.mobius import MobiusMap
from planner.problem import Obstacle, Problem, RobotLimits
from planner.transformation import (
    ElementaryTarget,
    MacroscopicTarget,
    MobiusTarget,
    PointsTarget,
    Target,
    TransformationRequest,
    TransformationResult,
    resolve_goals,
)

TAGS = {"points", "polygon", "elementary", "macroscopic", "mobius"}


def format_loc(loc: tuple[Any, ...]) -> str:
    """``('start', 'points', 'points', 1, 0)`` -> ``start.points[1][0]`` (union tags dropped)."""
    out = ""
    prev: Any = None
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part == prev and part in TAGS:
            continue
        else:
            out += ("." if out else "") + str(part)
        prev = part
    return out or "body"


def validation_errors(exc: ValidationError) -> list[dict[str, str]]:
    """Each error as ``{"field": ..., "reason": ...}``."""
    return [{"field": format_loc(tuple(e["loc"])), "reason": e["msg"]} for e in exc.errors()]


def parse_request(
    data: Any, model: type[s.TransformRequest] = s.TransformRequest
) -> s.TransformRequest:
    """Validate a request dict; raise InvalidInputError naming the first bad field."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        errors = validation_errors(exc)
        first = errors[0]
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise InvalidInputError(first["field"], first["reason"] + more) from None


def formation_from_schema(p: s.PolygonParams, field: str = "start.polygon") -> Formation:
    try:
        return Formation(
            n=p.n,
            radius=p.radius,
            elongation=p.elongation,
            orientation=math.radians(p.orientation_deg),
            centroid=(p.centroid[0], p.centroid[1]),
            theta=None if p.theta_deg is None else math.radians(p.theta_deg),
        )
    except InvalidInputError as exc:
        raise InvalidInputError(exc.field.replace("start.polygon", field), exc.reason) from None


def _complex(v: list[float]) -> complex:
    return complex(v[0], v[1])


def target_from_schema(t: Any) -> Target:
    if isinstance(t, s.PointsSpec):
        return PointsTarget(np.asarray(t.points, dtype=float))
    if isinstance(t, s.PolygonSpec):
        return PointsTarget(formation_from_schema(t.polygon, "target.polygon").positions())
    if isinstance(t, s.ElementarySpec):
        e = t.elementary
        return ElementaryTarget(
            math.radians(e.rotate_deg), e.about, (e.translate[0], e.translate[1])
        )
    if isinstance(t, s.MacroscopicSpec):
        m = t.macroscopic
        rot = "auto" if m.rotation_deg == "auto" else math.radians(m.rotation_deg)
        if m.corrective_rotation == "auto":
            corr: float | str | None = "auto"
        elif m.corrective_rotation == "none":
            corr = None
        else:
            corr = math.radians(m.corrective_rotation)
        return MacroscopicTarget((m.shaping_radii[0], m.shaping_radii[1]), rot, corr)  # type: ignore[arg-type]
    if isinstance(t, s.MobiusSpec):
        mp = t.mobius
        coeffs = None
        if mp.coefficients is not None:
            c = mp.coefficients
            coeffs = MobiusMap(_complex(c.a), _complex(c.b), _complex(c.c), _complex(c.d))
        elif mp.map == "custom":
            raise InvalidInputError("target.mobius.coefficients", "required when map is 'custom'")
        angle = None if mp.line_angle_deg is None else math.radians(mp.line_angle_deg)
        return MobiusTarget(
            mp.map, mp.variant, mp.magnification, coeffs, mp.line_offset, mp.margin, angle
        )
    raise InvalidInputError("target", "unknown target kind")


def request_from_schema(req: s.TransformRequest) -> TransformationRequest:
    """Planner request from a validated schema; raises InvalidInputError for semantic errors."""
    formation = None
    if isinstance(req.start, s.PolygonSpec):
        formation = formation_from_schema(req.start.polygon)
        start = formation.positions()
    else:
        start = np.asarray(req.start.points, dtype=float)
    robot = RobotLimits(req.robot.radius, req.robot.max_speed, req.robot.max_accel)
    obstacles = tuple(
        Obstacle.from_points(o.polygon, f"obstacles[{k}].polygon")
        for k, o in enumerate(req.obstacles)
    )
    return TransformationRequest(
        start=start,
        target=target_from_schema(req.target),
        robot=robot,
        start_formation=formation,
        obstacles=obstacles,
        assignment=req.planner.assignment,
        method=req.planner.method,
        time_limit_s=req.planner.time_limit_s,
        refine=req.planner.refine,
    )


def problem_from_request(data: dict[str, Any]) -> Problem:
    """The Problem (starts, resolved goals, limits, obstacles) of a request dict."""
    req = request_from_schema(parse_request(data))
    goals = resolve_goals(req)
    return Problem.build(req.start, goals.goals, req.robot, req.obstacles)


def _nan_to_none(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def goals_response(
    result: TransformationResult | Any, *, include_plan: bool = True
) -> dict[str, Any]:
    """The plan response of CONTRACT.md for a TransformationResult (or a Goals with no plan)."""
    if isinstance(result, TransformationResult):
        goals = result.goals
        res = result.result
        metrics = {k: _nan_to_none(v) for k, v in result.metrics.items()}
    else:
        goals, res, metrics = result, None, {}
    out: dict[str, Any] = {
        "status": res.status.value if res is not None else "ok",
        "reason": res.reason if res is not None else None,
        "case": int(goals.case),
        "goals": goals.goals.tolist(),
        "assignment": [int(i) for i in goals.assignment],
        "assignment_method": goals.assignment_method,
        "metrics": metrics,
        "details": goals.details,
    }
    if res is not None:
        if include_plan and res.plan is not None:
            out["times"] = res.plan.times.tolist()
            out["waypoints"] = res.plan.positions.tolist()
        if res.certificate is not None:
            cert = res.certificate.to_dict()
            out["certificate"] = {
                k: (_nan_to_none(v) if isinstance(v, float) else v) for k, v in cert.items()
            }
        out["solver"] = {
            "method": res.solver.method,
            "iterations": res.solver.iterations,
            "solve_time_s": res.solver.solve_time_s,
            "solver_status": res.solver.solver_status,
            "attempts": [list(a) for a in res.solver.attempts],
        }
    return out
