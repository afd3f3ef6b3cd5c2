"""The export of a smooth plan (``POST /export``, ``formation export``): its trajectory's files
in one format, refitted first to a piece limit when asked. The formats themselves are
:mod:`api.export`; this module parses, refits and warns, the CLI and the route write or send."""

from __future__ import annotations

from api.contract import schemas as s
from api.contract.convert import certificate_schema, trajectory_from_schema, trajectory_schema
from api.contract.encode import encode
from api.pipeline.answer_size import check_export_dt
from api.pipeline.submitted import submitted_problem
from planner.errors import InvalidInputError
from planner.smooth import certify_trajectory


def export(body: s.ExportRequest) -> s.ExportResponse:
    """The files of ``body.plan``'s trajectory in ``body.format`` (``formation export``,
    ``POST /export``), with a warning when it has more pieces than a Crazyflie holds.

    With ``max_pieces`` a trajectory with more pieces is refitted first
    (:func:`planner.smooth.refit.refit_within`: the plan's certified waypoints simplified,
    certified, smoothed rest to rest and certified again), against ``body.request``'s limits
    and obstacles. Raises InvalidInputError (no trajectory, no request) or InfeasibleError
    (field ``max_pieces``: it cannot fit)."""
    from api.export import EXPORTERS, ExportOptions
    from api.export.crazyswarm import CRAZYFLIE_MAX_PIECES, piece_count_warning
    from planner.smooth.refit import refit_within

    spec = body.plan.trajectory
    if spec is None:
        raise InvalidInputError(
            "plan.trajectory", "missing: only a smooth plan (planner.smoothness 'smooth') exports"
        )
    trajectory = trajectory_from_schema(spec)
    refit = False
    certificate: s.CertificateReport | None = None
    if body.max_pieces is not None and trajectory.pieces > body.max_pieces:
        if body.request is None:
            raise InvalidInputError(
                "request", "required with max_pieces (the limits and obstacles to certify)"
            )
        problem, waypoints = submitted_problem(body.request, body.plan)
        trajectory = refit_within(problem, waypoints, body.max_pieces)
        certificate = certificate_schema(certify_trajectory(problem, trajectory), problem.robot)
        refit = True
    if body.format == "json":
        files = {"trajectory.json": encode(trajectory_schema(trajectory), indent=2) + "\n"}
    else:
        if body.format == "csv":
            check_export_dt(trajectory, body.dt)  # the answer's size, before it is sampled
        options = ExportOptions(altitude=body.altitude, dt=body.dt)
        files = EXPORTERS[body.format](trajectory, options)
    warnings = []
    if body.format == "crazyswarm":
        limit = CRAZYFLIE_MAX_PIECES if body.max_pieces is None else body.max_pieces
        warning = piece_count_warning(trajectory, min(limit, CRAZYFLIE_MAX_PIECES))
        if warning is not None:
            warnings.append(warning)
    pieces = trajectory.pieces
    if body.format == "crazyswarm":
        from api.export.crazyswarm import at_least_two_pieces

        pieces = at_least_two_pieces(trajectory).pieces
    return s.ExportResponse(
        format=body.format,
        files=files,
        pieces=pieces,
        makespan=trajectory.makespan,
        refit=refit,
        certificate=certificate,
        warnings=warnings,
    )


__all__ = ["export"]
