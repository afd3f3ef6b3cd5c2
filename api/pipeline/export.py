"""The export of a smooth plan (``POST /export``, ``formation export``): its trajectory's files
in one registered format (:data:`api.export.FORMATS`), refitted first to a piece limit when
asked, refused when it is not a plan to fly. This module parses, certifies, refits and warns;
the formats are :mod:`api.export`, the CLI and the route write or send.

Refused unless ``force``: a plan whose ``status`` is given and is not ``ok``, and, with a
``request``, a trajectory that does not certify for it. A take-off or a landing needs the
request: all robots climb at once above their starts and descend at once above their goals, so
their horizontal distances are those of the starts and goals throughout, and those are checked
to be at least 2(R + margin) (and R + margin from every obstacle, by the certificate): then
neither can collide. In 3D every robot climbs to its own start z and descends from its own goal
z (:mod:`api.export.vertical`), so the take-off height must be at least H below every start (and
the landing height below every goal), and the whole motion, take-off, plan and landing, is
certified as one trajectory (separation in the ellipsoid metric, prisms, the workspace); the
part that fails is named (``takeoff``, ``land``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from api.contract import schemas as s
from api.contract.convert import certificate_schema, trajectory_from_schema
from api.export import FORMATS, ExportOptions
from api.export.crazyswarm import piece_count_warning
from api.export.vertical import bottom_of_landing, spatial_motion, vertical_time
from api.pipeline.answer_size import check_export_dt
from api.pipeline.submitted import submitted_problem
from planner.certificate import Certificate
from planner.errors import InvalidInputError
from planner.problem import Problem
from planner.smooth import Trajectory, certify_trajectory
from planner.smooth.trajectory import merge_pieces
from planner.validation import check_separation

FORCE_HINT = "pass force (--force) to export it anyway"


def _options(body: s.ExportRequest, dim: int) -> ExportOptions:
    """The options of ``body`` for a trajectory of ``dim`` axes (in 3D the altitude is not
    used: the take-off height is checked against the starts, :func:`check_vertical_heights`)."""
    fmt = FORMATS[body.format]
    asked = {"takeoff": body.takeoff is not None, "land": body.land, "relative": body.relative}
    for name, given in asked.items():
        if given and not fmt.vertical:
            raise InvalidInputError(
                name, f"the {body.format} format has no z; only {_vertical_formats()} do"
            )
    if dim == 2 and body.takeoff is not None and not body.takeoff < body.altitude:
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


def check_vertical_heights(
    problem: Problem, trajectory: Trajectory, options: ExportOptions
) -> None:
    """Raise (field ``takeoff``, or ``land`` without a take-off height) unless the take-off
    height is at least H below every start's z and the landing height at least H below every
    goal's, as asked (3D)."""
    h = problem.robot.vertical
    ends = trajectory.evaluate(trajectory.times[[0, -1]])[:, :, 2]  # (2, N): start, goal z
    asked = [("takeoff", options.takeoff, ends[0], "start")] if options.takeoff is not None else []
    if options.land:
        field = "takeoff" if options.takeoff is not None else "land"
        asked.append((field, bottom_of_landing(options), ends[1], "goal"))
    for field, bottom, z, what in asked:
        i = int(np.argmin(z))
        if not bottom <= float(z[i]) - h:
            raise InvalidInputError(
                field,
                f"the take-off and landing height {bottom:g} m must be at least H = {h:g} m "
                f"below every {what}: robot {i}'s is at z = {float(z[i]):g} m",
            )


def certify_spatial_motion(
    problem: Problem, trajectory: Trajectory, options: ExportOptions
) -> tuple[Certificate, tuple[str, str] | None]:
    """The certificate of the whole 3D motion (take-off, ``trajectory``, landing, as
    ``options`` ask) from the ground below the starts to the ground below the goals, and, when
    it fails, the field of the part that does not certify and why (None if it certifies)."""
    full = spatial_motion(trajectory, options)
    starts, goals = problem.starts.copy(), problem.goals.copy()
    if options.takeoff is not None:
        starts[:, 2] = options.takeoff
    if options.land:
        goals[:, 2] = bottom_of_landing(options)
    whole = certify_trajectory(replace(problem, starts=starts, goals=goals), full)
    if whole.ok:
        return whole, None
    parts = []
    if options.takeoff is not None:
        parts.append(("takeoff", "the take-off", 0, starts, problem.starts))
    if options.land:
        parts.append(("land", "the landing", full.pieces - 1, problem.goals, goals))
    for field, name, piece, below, above in parts:
        alone = Trajectory(full.durations[piece : piece + 1], full.coefficients[piece : piece + 1])
        cert = certify_trajectory(replace(problem, starts=below, goals=above), alone)
        if not cert.ok:
            return whole, (field, f"{name} does not certify: " + "; ".join(cert.violations))
    return whole, ("plan", "the take-off, plan and landing do not certify together: "
                   + "; ".join(whole.violations))  # fmt: skip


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
    trajectory = trajectory_from_schema(spec)
    options = _options(body, trajectory.dim)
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
        if vertical and problem.dim == 3:
            check_vertical_heights(problem, trajectory, options)
        cert = certify_trajectory(problem, trajectory)
        why = "the trajectory does not certify for the request: " + "; ".join(cert.violations)
        flyable, field = cert.ok, "plan"
        if cert.ok and vertical and problem.dim == 3:
            cert, failed = certify_spatial_motion(problem, trajectory, options)
            if failed is not None:
                (field, why), flyable = failed, False
        elif cert.ok and vertical:
            try:
                check_vertical_ends(problem, trajectory)
            except InvalidInputError as exc:
                why, flyable = f"{exc.field}: {exc.reason}", False
        certificate = certificate_schema(cert, problem.robot)
        if not flyable:
            if not body.force:
                raise InvalidInputError(field, f"{why}; {FORCE_HINT}")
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
        duration=trajectory.makespan + vertical_time(trajectory, options),
        refit=refit,
        certificate=certificate,
        warnings=warnings,
    )


__all__ = ["certify_spatial_motion", "check_vertical_ends", "check_vertical_heights", "export"]
