"""The one conversion between the contract's schemas (:mod:`api.contract.schemas`) and the
planner's types, both ways: requests to planner types (:func:`request_from_schema`), planner
results to the typed :class:`~api.contract.schemas.PlanResponse` (:func:`plan_response`). Also
what every way in shares before that: decoding JSON text (UTF-8, at most :data:`MAX_JSON_DEPTH`
levels deep) and the formatting of pydantic errors as ``field: reason``."""

from __future__ import annotations

import json
import math
import re
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from pydantic import BaseModel, ValidationError

from api.contract import schemas as s
from api.contract.targets import (
    CONVERTERS,
    formation_from_schema,
    points_array,
    target_from_schema,
)
from api.pipeline.errors import MalformedBodyError
from planner._types import FloatArray
from planner.certificate import Certificate
from planner.errors import InvalidInputError, TimeLimitError
from planner.placement import Placement, fit_placement
from planner.problem import Obstacle, Plan, Problem, RobotLimits
from planner.smooth import Trajectory
from planner.transformation import (
    Goals,
    TransformationRequest,
    TransformationResult,
    resolve_goals,
)
from planner.workspace import Workspace

if TYPE_CHECKING:
    from sim.integrator import ValidationReport

M = TypeVar("M", bound=BaseModel)

#: The kinds' keys (``points``, ``mobius``, ...): a union's tag in a pydantic error location.
TAGS = {name for spec in CONVERTERS for name in spec.model_fields}


#: No request of the contract nests deeper than 7 levels (a job's Möbius coefficients); a body
#: deeper than this is refused before it is validated, and never reaches a recursive parser.
MAX_JSON_DEPTH = 32
NOT_UTF8 = "not UTF-8 text"
TOO_DEEP = f"nested deeper than {MAX_JSON_DEPTH} levels"


def json_depth(value: Any, limit: int = MAX_JSON_DEPTH) -> int:
    """How many arrays and objects deep decoded JSON ``value`` is (0 for a number or string),
    counted without recursion, one level at a time (a comprehension per level, so a body of
    many small arrays costs a fraction of a microsecond per element); stops at ``limit + 1``
    (anything deeper is too deep anyway)."""
    level = [value] if isinstance(value, dict | list) else []
    depth = 0
    while level:
        depth += 1
        if depth > limit:
            return depth
        level = [
            v
            for item in level
            for v in (item.values() if isinstance(item, dict) else item)
            if isinstance(v, dict | list)
        ]
    return depth


def check_depth(value: Any, field: str = "body") -> Any:
    """``value`` itself; raise MalformedBodyError naming ``field`` if it nests deeper than
    :data:`MAX_JSON_DEPTH` levels."""
    if json_depth(value) > MAX_JSON_DEPTH:
        raise MalformedBodyError(field, TOO_DEEP)
    return value


#: Integers longer than this many digits are read as floats: no field of the contract holds one
#: (a float field then says it is out of range or not finite, an integer field not an integer),
#: and Python's own limit (4,300 digits) never escapes the decoder as a ValueError.
MAX_INT_DIGITS = 15
BOM = "starts with a byte order mark; send UTF-8 without one"
NOT_UTF8_NUL = NOT_UTF8 + " (it has NUL bytes: UTF-16 or UTF-32?)"


def _int(text: str) -> int | float:
    return int(text) if len(text) <= MAX_INT_DIGITS + 1 else float(text)


def _float(text: str) -> int | float:
    # JSON Schema's integer admits 6.0: a whole number written with a point is that integer
    # (a float field takes an integer too, so nothing else changes).
    value = float(text)
    return int(value) if value.is_integer() and abs(value) < 2.0**53 else value


def _object(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out = dict(pairs)
    if len(out) != len(pairs):
        seen: set[str] = set()
        for key, _ in pairs:
            if key in seen:
                raise MalformedBodyError("body", f"duplicate key {key[:80]!r} in one object")
            seen.add(key)
    return out


def check_encoding(data: bytes, field: str = "body", where: str = "") -> None:
    """Raise MalformedBodyError naming ``field`` if ``data`` starts with a byte order mark or
    has NUL bytes (UTF-16 or UTF-32: no JSON text has a raw NUL)."""
    if data.startswith((b"\xef\xbb\xbf", b"\xff\xfe", b"\xfe\xff")):
        raise MalformedBodyError(field, where + BOM)
    if b"\x00" in data:
        raise MalformedBodyError(field, where + NOT_UTF8_NUL)


def decode_json(data: str | bytes, field: str = "body", where: str = "") -> Any:
    """Decoded JSON text (bytes must be UTF-8), at most :data:`MAX_JSON_DEPTH` levels deep,
    strictly: no byte order mark, no key twice in one object, integers past
    :data:`MAX_INT_DIGITS` digits read as floats, whole numbers written ``6.0`` read as integers.

    Raises MalformedBodyError naming ``field``, its reason prefixed by ``where`` (e.g.
    ``"line 3 is "``): ``not UTF-8 text``, a byte order mark, ``not valid JSON (...)``, a
    duplicate key or ``nested deeper than N levels``.
    """
    if isinstance(data, bytes):
        check_encoding(data, field, where)
    try:
        text = data.decode("utf-8") if isinstance(data, bytes) else data
    except UnicodeDecodeError:
        raise MalformedBodyError(field, where + NOT_UTF8) from None
    if text.startswith("\ufeff"):
        raise MalformedBodyError(field, where + BOM)
    try:
        value = json.loads(text, parse_int=_int, parse_float=_float, object_pairs_hook=_object)
    except json.JSONDecodeError as exc:
        at = f"line {exc.lineno} column {exc.colno}" if exc.lineno > 1 else f"column {exc.colno}"
        raise MalformedBodyError(field, f"{where}not valid JSON ({exc.msg} at {at})") from None
    except MalformedBodyError as exc:
        raise MalformedBodyError(field, where + exc.reason) from None
    except RecursionError:
        raise MalformedBodyError(field, where + TOO_DEEP) from None
    except ValueError as exc:  # anything else the number parsers refuse
        raise MalformedBodyError(field, f"{where}not valid JSON ({exc})") from None
    if json_depth(value) > MAX_JSON_DEPTH:
        raise MalformedBodyError(field, where + TOO_DEEP)
    return value


#: How pydantic names the member of a union a value failed to be (never a field of the contract).
_UNION_MEMBER = re.compile(
    r"(literal|list|dict|tuple|set|function-(after|before|wrap|plain))\[.*\]|int|float|str|bool|none"
    r"|is-instance\[.*\]|tagged-union\[.*\]|union\[.*\]|constrained-\w+"
)


def format_loc(loc: tuple[Any, ...]) -> str:
    """``('start', 'points', 'points', 1, 0)`` -> ``start.points[1][0]`` (union tags dropped)."""
    out = ""
    prev: Any = None
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part == prev and part in TAGS:
            continue
        elif isinstance(part, str) and _UNION_MEMBER.fullmatch(part):
            continue  # pydantic's name of a union member (``literal['centroid']``), not a field
        else:
            out += ("." if out else "") + str(part)
        prev = part
    return out or "body"


def validation_errors(exc: ValidationError) -> list[dict[str, str]]:
    """Each error as ``{"field": ..., "reason": ...}``."""
    return [{"field": format_loc(tuple(e["loc"])), "reason": e["msg"]} for e in exc.errors()]


def parse_model(data: Any, model: type[M]) -> M:
    """Validate ``data`` as ``model``; raise InvalidInputError naming the first bad field."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        errors = validation_errors(exc)
        first = errors[0]
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise InvalidInputError(first["field"], first["reason"] + more) from None


def parse_request(data: Any) -> s.TransformRequest:
    """A request from decoded JSON; raises InvalidInputError naming the first bad field."""
    return parse_model(data, s.TransformRequest)


def parse_request_json(text: str | bytes) -> s.TransformRequest:
    """A request from JSON text (a stored job line); raises InvalidInputError like
    :func:`parse_request` (MalformedBodyError if it is not JSON)."""
    return parse_request(decode_json(text))


def request_from_schema(
    req: s.TransformRequest, deadline: float | None = None, *, obstacles: bool = True
) -> TransformationRequest:
    """Planner request from a validated schema; raises InvalidInputError for semantic errors,
    and TimeLimitError once ``deadline`` (``time.monotonic()``) has passed between obstacles.
    Without ``obstacles`` the request's obstacles are left out (not even validated)."""
    formation = None
    placement = None
    if isinstance(req.start, s.PolygonSpec):
        formation = formation_from_schema(req.start.polygon)
        start = formation.positions()
        placement = placement_of(req.start.polygon)
    else:
        start = points_array(req.start.points, "start.points")
        if start.shape[1] == 3 and not isinstance(req.target, s.PointsSpec):
            start, placement = pattern_plane(start, req)
    if isinstance(req.target, s.PolygonSpec) and req.target.polygon.placement is not None:
        raise InvalidInputError(
            "target.polygon.placement", "only a start is placed; the target follows it"
        )
    if start.shape[1] == 3 or placement is not None:
        check_spatial(req, placed=placement is not None)
    robot = RobotLimits(
        req.robot.radius + req.robot.margin,
        req.robot.max_speed,
        req.robot.max_accel,
        req.robot.margin,
        None if req.robot.height is None else req.robot.height + req.robot.margin,
    )
    walls = []
    for k, o in enumerate(req.obstacles if obstacles else ()):
        if deadline is not None and time.monotonic() > deadline:
            raise TimeLimitError(
                f"the time limit of {req.planner.time_limit_s:g} s ran out while reading "
                f"obstacles[{k}] of {len(req.obstacles)}; raise planner.time_limit_s"
            )
        if start.shape[1] != 3 and placement is None:
            for name in ("z_min", "z_max"):
                if getattr(o, name) is not None:
                    raise InvalidInputError(f"obstacles[{k}].{name}", "only with [x, y, z] points")
        walls.append(Obstacle.from_points(o.polygon, f"obstacles[{k}].polygon", o.z_min, o.z_max))
    return TransformationRequest(
        start=start,
        target=target_from_schema(req.target),
        robot=robot,
        start_formation=formation,
        obstacles=tuple(walls),
        assignment=req.planner.assignment,
        method=req.planner.method,
        time_limit_s=req.planner.time_limit_s,
        refine=req.planner.refine,
        workspace=None if req.workspace is None else workspace_of(req.workspace, robot),
        placement=placement,
    )


#: What a 3D request (points of [x, y, z]) may not use yet, and why, for a 422 naming it.
NOT_YET_3D = "not yet in 3D"


def placement_of(polygon: s.PolygonParams) -> Placement | None:
    """The placement in space of a polygon start (``polygon.placement``), or None."""
    spec = polygon.placement
    if spec is None:
        return None
    if isinstance(spec, s.AltitudePlacement):
        return Placement(spec.altitude)
    centroid = (float(polygon.centroid[0]), float(polygon.centroid[1]))
    heading = math.radians(spec.vertical.heading_deg)
    return Placement(spec.vertical.centroid_z, True, centroid, heading)


def pattern_plane(start: FloatArray, req: s.TransformRequest) -> tuple[FloatArray, Placement]:
    """[x, y, z] start points as a pattern in its own plane and its placement, for a target that
    acts in that plane (macroscopic, Möbius, elementary, polygon): the points must lie in one
    horizontal or vertical plane (:func:`planner.placement.fit_placement`)."""
    fitted = fit_placement(start)
    if fitted is None:
        target = next(iter(type(req.target).model_fields))
        raise InvalidInputError(
            "start.points",
            f"target.{target} acts in the pattern's own plane: [x, y, z] start points must lie "
            "in one horizontal plane (one z) or one vertical plane (their x, y on one line); "
            "give the target as target.points otherwise",
        )
    placement, pattern = fitted
    return pattern, placement


def check_spatial(req: s.TransformRequest, *, placed: bool = False) -> None:
    """Raise InvalidInputError naming the field of a 3D request (start points of [x, y, z], or
    a ``placed`` polygon start) that asks for what is not yet in 3D: with points that are not
    a placed pattern, a target other than explicit points (a placed pattern's targets act in its
    own plane)."""
    target = next(iter(type(req.target).model_fields))  # the target kind's one key
    if target != "points" and not placed:
        raise InvalidInputError(
            f"target.{target}",
            f"{NOT_YET_3D}: with [x, y, z] start points give the target as target.points",
        )


def workspace_of(spec: s.WorkspaceSpec, robot: RobotLimits) -> Workspace:
    """The box of centres of a request's ``workspace`` (the room shrunk by R, and by H on z)."""
    return Workspace.of_room(spec.min, spec.max, robot.radius, robot.vertical)


def problem_from_request(req: s.TransformRequest) -> Problem:
    """The Problem (starts, resolved goals, limits, obstacles) of a parsed request."""
    planner_req = request_from_schema(req)
    goals = resolve_goals(planner_req)
    return Problem.build(
        planner_req.starts(),
        goals.goals,
        planner_req.robot,
        planner_req.obstacles,
        workspace=planner_req.workspace,
    )


def json_safe(value: Any) -> Any:
    """``value`` with numpy arrays and scalars as lists and numbers, NaN and infinity as None."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return value


def certificate_fields(certificate: Certificate, robot: RobotLimits) -> dict[str, Any]:
    """A certificate as the answer reports it: :meth:`Certificate.to_dict` (distances in m,
    judged against the planning radius R + margin), plus the body's ``radius`` R and ``margin``
    and the smallest separation and clearance relative to both: ``min_separation_over_2R``
    (the bodies: > 1 means they never touch) and ``min_separation_over_2R_margin`` (what the
    plan was certified to keep: >= 1), ``min_clearance_over_R`` and
    ``min_clearance_over_R_margin`` the same for obstacles (None without obstacles)."""
    out = json_safe(certificate.to_dict())
    body, planned = robot.body_radius, float(robot.radius)
    sep, clear = certificate.min_separation, certificate.min_clearance
    out.update(
        radius=body,
        margin=float(robot.margin),
        min_separation_over_2R=json_safe(sep / (2.0 * body)),
        min_separation_over_2R_margin=json_safe(sep / (2.0 * planned)),
        min_clearance_over_R=json_safe(clear / body),
        min_clearance_over_R_margin=json_safe(clear / planned),
    )
    return out


def certificate_schema(
    certificate: Certificate, robot: RobotLimits, linear: Certificate | None = None
) -> s.CertificateReport:
    """The contract's certificate of a plan or trajectory (:func:`certificate_fields`);
    ``linear`` is a smooth plan's waypoints' own certificate (``certificate.linear``)."""
    fields = certificate_fields(certificate, robot)
    if linear is not None:
        fields["linear"] = certificate_schema(linear, robot)
    return s.CertificateReport.model_validate(fields)


def report_schema(report: ValidationReport) -> s.IntegratorReport:
    """The contract's integrator report (``validation``)."""
    return s.IntegratorReport.model_validate(json_safe(report.to_dict()))


def validation_response(
    report: ValidationReport, certificate: s.CertificateReport
) -> s.ValidationResponse:
    """The answer of ``POST /validate``: the integrator's report and the exact certificate."""
    return s.ValidationResponse.model_validate(
        {**json_safe(report.to_dict()), "certificate": certificate}
    )


def smoothing_details(
    robot: RobotLimits,
    *,
    pieces: int | None = None,
    degree: int | None = None,
    sample_dt: float | None = None,
    certificate: Certificate | None = None,
    linear_certificate: Certificate | None = None,
    report: ValidationReport | None = None,
) -> s.SmoothingDetails:
    """``details.smoothing``: how an ok smooth plan was made (``pieces``, ``degree``,
    ``sample_dt``) or what the smooth check found for a candidate it rejected (certificates
    reported for ``robot``)."""
    return s.SmoothingDetails(
        pieces=pieces,
        degree=degree,
        sample_dt=sample_dt,
        certificate=None if certificate is None else certificate_schema(certificate, robot),
        linear_certificate=(
            None if linear_certificate is None else certificate_schema(linear_certificate, robot)
        ),
        validation=None if report is None else report_schema(report),
    )


def details_schema(
    details: Mapping[str, Any], smoothing: s.SmoothingDetails | None = None
) -> s.PlanDetails:
    """``details``: what the target's method chose, and ``smoothing``."""
    return s.PlanDetails.model_validate({**json_safe(dict(details)), "smoothing": smoothing})


def metrics_schema(metrics: Mapping[str, float]) -> s.PlanMetrics:
    """``metrics``: the lower bounds and the plan's numbers (non-finite ones left out)."""
    return s.PlanMetrics.model_validate(json_safe(dict(metrics)))


def _goals_fields(goals: Goals) -> dict[str, Any]:
    return {
        "case": int(goals.case),
        "goals": goals.goals.tolist(),
        "assignment": [int(i) for i in goals.assignment],
        "assignment_method": goals.assignment_method,
        "details": details_schema(goals.details),
        "warnings": list(goals.warnings),
    }


def goals_response(goals: Goals) -> s.PlanResponse:
    """The response of ``formation goals``: a plan without ``times`` and ``waypoints``."""
    return s.PlanResponse(status=s.PlanStatus.OK, **_goals_fields(goals))


def plan_response(
    result: TransformationResult,
    report: ValidationReport | None = None,
    *,
    waypoints: Plan | None = None,
    **fields: Any,
) -> s.PlanResponse:
    """The plan response of a planned request; ``report`` is the integrator's.

    ``waypoints`` replaces the result's own plan (a smooth plan's samples) and ``fields``
    replace whole response fields with the contract's models (``trajectory``,
    ``certificate``, ...), so a response is built, and its arrays converted, once."""
    res = result.result
    plan = res.plan if waypoints is None else waypoints
    out: dict[str, Any] = {
        "status": s.PlanStatus(res.status.value),
        "reason": res.reason,
        **_goals_fields(result.goals),
        "times": None if plan is None else plan.times.tolist(),
        "waypoints": None if plan is None else plan.positions.tolist(),
        "metrics": metrics_schema(result.metrics),
        "validation": None if report is None else report_schema(report),
        "certificate": (
            None
            if res.certificate is None
            else certificate_schema(res.certificate, result.problem.robot)
        ),
        "solver": s.SolverReport(
            method=res.solver.method,
            iterations=res.solver.iterations,
            solve_time_s=res.solver.solve_time_s,
            solver_status=res.solver.solver_status,
            attempts=[list(a) for a in res.solver.attempts],
        ),
    }
    if plan is res.plan and plan is not None and "tracking_margin" in res.extra:
        # The linear plan itself is the answer: the tracking margin it was planned with.
        out["details"] = details_schema(
            {**result.goals.details, "tracking_margin": res.extra["tracking_margin"]}
        )
        why = res.extra.get("tracking_unproven")
        if why is not None:
            out["warnings"] = [*out["warnings"], tracking_warning(str(why))]
    out.update(fields)
    # Built here from typed planner results (arrays through tolist, the small reports as
    # validated models), so the top level is constructed without re-validating thousands of
    # floats (about 1 ms of a small request); the contract tests re-parse real responses
    # against this model, every field of it.
    return s.PlanResponse.model_construct(**out)


def tracking_warning(why: str) -> str:
    """The warning of a linear plan whose tracked pairs the tracking bound does not prove 2R
    apart (docs/model.md section 7.4): why not; the integrator's check still judges it."""
    return (
        f"the tracking bound does not prove this plan's tracked robots 2R apart: {why}; "
        "the closed-loop check (validation) judges the plan"
    )


def trajectory_schema(trajectory: Trajectory) -> s.TrajectorySpec:
    """The contract's trajectory object: monomial basis, ``degree`` d, ``time_origin`` s,
    ``durations`` (P,) s, ``coefficients`` (P, N, 2, d+1) ascending in local time."""
    return s.TrajectorySpec(
        basis="monomial",
        degree=trajectory.degree,
        time_origin=trajectory.start_time,
        durations=trajectory.durations.tolist(),
        coefficients=trajectory.coefficients.tolist(),
    )


def trajectory_from_schema(
    spec: s.TrajectorySpec,
    n: int | None = None,
    field: str = "plan.trajectory",
    dim: int | None = None,
) -> Trajectory:
    """The planner's Trajectory of a parsed trajectory object, for ``n`` robots and ``dim``
    axes when given. Raises InvalidInputError naming ``field`` (and the sub-field) when its
    shape is wrong."""
    p = len(spec.durations)
    if len(spec.coefficients) != p:
        raise InvalidInputError(
            f"{field}.coefficients", f"{len(spec.coefficients)} pieces, durations has {p}"
        )
    robots = {len(piece) for piece in spec.coefficients}
    if len(robots) != 1:
        raise InvalidInputError(f"{field}.coefficients", "pieces with different robot counts")
    (count,) = robots
    if n is not None and count != n:
        raise InvalidInputError(
            f"{field}.coefficients", f"{count} robots per piece, the request has {n}"
        )
    axes = {len(robot) for piece in spec.coefficients for robot in piece}
    if len(axes) != 1 or (dim is not None and axes != {dim}):
        want = "the same number of axes for every robot" if dim is None else f"{dim} axes"
        raise InvalidInputError(
            f"{field}.coefficients",
            f"needs {want} per robot (the request's points), got {sorted(axes)}",
        )
    lengths = {len(axis) for piece in spec.coefficients for robot in piece for axis in robot}
    if lengths != {spec.degree + 1}:
        raise InvalidInputError(
            f"{field}.coefficients",
            f"every axis needs degree + 1 = {spec.degree + 1} coefficients, got {sorted(lengths)}",
        )
    try:
        return Trajectory(
            np.asarray(spec.durations, dtype=float),
            np.asarray(spec.coefficients, dtype=float),
            spec.time_origin,
        )
    except InvalidInputError as exc:
        raise InvalidInputError(exc.field.replace("trajectory", field, 1), exc.reason) from None


def failure_response(status: str, reason: str, field: str | None) -> s.PlanResponse:
    """The plan response of a request that has no plan: its status, why, and the field blamed."""
    return s.PlanResponse(status=s.PlanStatus(status), reason=reason, field=field)
