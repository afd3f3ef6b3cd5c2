"""The export of a smooth plan (``POST /export``, ``formation export``): its trajectory's files
in one registered format (:data:`api.export.FORMATS`), refitted first to a piece limit when
asked, refused when it is not a plan to fly. This module parses, certifies, refits and warns;
the formats are :mod:`api.export`, the CLI and the route write or send.

Refused unless ``force``: a plan whose ``status`` is given and is not ``ok``, and, with a
``request``, a trajectory that does not certify for it. A take-off or a landing needs the
request: all robots climb at once above their starts and descend at once above their goals, so
their horizontal distances are those of the starts and goals throughout, and those are checked
to be at least 2(R + margin) (and R + margin from every obstacle, by the certificate): then
neither can collide.
"""

from __future__ import annotations

from api.contract import schemas as s
from api.contract.convert import certificate_schema, trajectory_from_schema
from api.export import FORMATS, ExportOptions
from api.export.crazyswarm import piece_count_warning, vertical_time
from api.pipeline.answer_size import check_export_dt
from api.pipeline.submitted import submitted_problem
from planner.errors import InvalidInputError
from planner.problem import Problem
from planner.smooth import Trajectory, certify_trajectory
from planner.smooth.trajectory import merge_pieces
from planner.validation import check_separation

FORCE_HINT = "pass force (--force) to export it anyway"


def _options(body: s.ExportRequest) -> ExportOptions:
    fmt = FORMATS[body.format]
    asked = {"takeoff": body.takeoff is not None, "land": body.land, "relative": body.relative}
    for name, given in asked.items():
        if given and not fmt.vertical:
            raise InvalidInputError(
                name, f"the {body.format} format has no z; only {_vertical_formats()} do"
            )
    if body.takeoff is not None and not body.takeoff < body.altitude:
        raise InvalidInputError(
            "takeoff", f"must be below the altitude ({body.altitude:g} m), got {body.takeoff:g}"
        )
    limits = body.request.robot if body.request is not None else s.RobotSpec()
    return ExportOptions(
        altitude=body.altitude,
        dt=body.dt,
        takeoff=body.takeoff,
        land=body.land,
        relative=body.relative,
        vertical_speed=limits.max_speed,
        vertical_accel=limits.max_accel,
    )


def _vertical_formats() -> str:
    return ", ".join(name for name, f in FORMATS.items() if f.vertical)


def check_vertical_ends(problem: Problem, trajectory: Trajectory) -> None:
    """Raise unless the trajectory's first and last positions keep 2R (the planning radius)
    pairwise: the climb and the descent keep exactly those horizontal distances."""
    ends = trajectory.evaluate(trajectory.times[[0, -1]])
    check_separation(ends[0], problem.robot.radius, "takeoff", problem.robot.margin)
    check_separation(ends[1], problem.robot.radius, "land", problem.robot.margin)


def export(body: s.ExportRequest) -> s.ExportResponse:
    """The files of ``body.plan``'s trajectory in ``body.format`` (see the module docstring),
    with a warning when it has more pieces than a Crazyflie holds.

    With ``max_pieces`` a trajectory with more pieces first has its pieces that continue each
    other merged (:func:`planner.smooth.trajectory.merge_pieces`, lossless); if that is still
    too many it is refitted (:func:`planner.smooth.refit.refit_within`: the plan's certified
    waypoints simplified, certified, smoothed rest to rest and certified again), against
    ``body.request``'s limits and obstacles. A warning says what either changed. Raises
    InvalidInputError (no trajectory, no request where one is needed, a plan refused) or
    InfeasibleError (field ``max_pieces``: it cannot fit)."""
    from planner.smooth.refit import refit_within

    spec = body.plan.trajectory
    if spec is None:
        raise InvalidInputError(
            "plan.trajectory", "missing: only a smooth plan (planner.smoothness 'smooth') exports"
        )
    warnings = []
    status = body.plan.status
    if status is not None and status != s.PlanStatus.OK:
        if not body.force:
            raise InvalidInputError("plan.status", f"the plan is {status}, not ok; {FORCE_HINT}")
        warnings.append(f"exported with force: the plan is {status}, not ok")
    options = _options(body)
    trajectory = trajectory_from_schema(spec)
    if trajectory.dim == 3 and (body.takeoff is not None or body.land):
        raise InvalidInputError(
            "takeoff" if body.takeoff is not None else "land",
            "not yet in 3D: a 3D plan flies its own z; take off to its start altitudes first",
        )
    refit = False
    certificate: s.CertificateReport | None = None
    vertical = body.takeoff is not None or body.land
    if body.max_pieces is not None and trajectory.pieces > body.max_pieces:
        merged = merge_pieces(trajectory)
        if merged.pieces < trajectory.pieces:
            warnings.append(
                f"merged {trajectory.pieces} pieces into {merged.pieces} that continue each "
                "other exactly (the curve is unchanged)"
            )
            trajectory = merged
    too_many = body.max_pieces is not None and trajectory.pieces > body.max_pieces
    if body.request is None and (vertical or too_many):
        need = "max_pieces" if too_many else "takeoff and land"
        raise InvalidInputError(
            "request", f"required with {need} (the radius, limits and obstacles to certify)"
        )
    if body.request is not None:
        problem, waypoints = submitted_problem(body.request, body.plan)
        trajectory_from_schema(spec, problem.n, dim=problem.dim)  # its shape, for the request
        if body.max_pieces is not None and too_many:
            before = trajectory
            trajectory = refit_within(problem, waypoints, body.max_pieces)
            refit = True
            warnings.append(
                f"refitted from {before.pieces} pieces to {trajectory.pieces}: the path is the "
                f"plan's waypoints simplified to {trajectory.pieces} straight stretches, "
                f"stopping at each corner (makespan {before.makespan:.3f} s -> "
                f"{trajectory.makespan:.3f} s)"
            )
        cert = certify_trajectory(problem, trajectory)
        certificate = certificate_schema(cert, problem.robot)
        why = "the trajectory does not certify for the request: " + "; ".join(cert.violations)
        flyable = cert.ok
        if cert.ok and vertical:
            try:
                check_vertical_ends(problem, trajectory)
            except InvalidInputError as exc:
                why, flyable = f"{exc.field}: {exc.reason}", False
        if not flyable:
            if not body.force:
                raise InvalidInputError("plan", f"{why}; {FORCE_HINT}")
            warnings.append(f"exported with force: {why}")
    fmt = FORMATS[body.format]
    if fmt.sampled:
        check_export_dt(trajectory, body.dt)  # the answer's size, before it is sampled
    files = fmt.write(trajectory, options)
    pieces = fmt.pieces(trajectory, options) if fmt.pieces is not None else trajectory.pieces
    if fmt.piece_limit is not None:
        limit = fmt.piece_limit if body.max_pieces is None else body.max_pieces
        warning = piece_count_warning(trajectory, min(limit, fmt.piece_limit), options)
        if warning is not None:
            warnings.append(warning)
    return s.ExportResponse(
        format=body.format,
        files=files,
        pieces=pieces,
        makespan=trajectory.makespan,
        duration=trajectory.makespan + vertical_time(options),
        refit=refit,
        certificate=certificate,
        warnings=warnings,
    )


__all__ = ["check_vertical_ends", "export"]
