"""``formation fly``: a smooth plan (PLAN.json, as ``formation plan`` writes it) flown on a
quadrotor model through the same pipeline as ``POST /fly``; the JSON report to ``--out`` (stdout
by default), a table on stderr, exit 0 only when the flight is ok."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from api.cli.io import load_json, show, write_text
from api.cli.sim import _progress_bar
from api.contract import schemas as s
from api.contract.convert import parse_model
from api.pipeline.errors import EXIT_NOT_OK
from api.pipeline.fly import fly_plan
from planner.errors import InvalidInputError

PLAN_FIELDS = ("times", "waypoints", "goals", "trajectory")


def table(report: s.FlightResponse) -> str:
    """The report as a few lines of text: one per robot, then the swarm's."""
    lines = [
        f"{'robot':>5} {'max err m':>10} {'final m':>8} {'tilt deg':>8} {'saturated':>9}",
        *(
            f"{r.robot:>5} {r.max_tracking_error:>10.4f} {r.final_tracking_error:>8.4f} "
            f"{r.max_tilt_deg:>8.2f} {r.saturated_fraction:>9.3f}"
            for r in report.per_robot
        ),
    ]
    i, j = report.separation_pair
    metric = " in the ellipsoid metric" if report.height is not None else ""
    clearance = "none" if report.min_clearance is None else f"{report.min_clearance:.4f} m"
    lines += [
        f"{'ok' if report.ok else 'NOT ok'} on {report.vehicle}: max tracking error "
        f"{report.max_tracking_error:.4f} m, min separation{metric} "
        f"{report.min_separation:.4f} m = "
        f"{report.min_separation_over_2R:.3f} x 2R (robots {i}, {j} at t = "
        f"{report.separation_time:.2f} s), obstacle clearance {clearance}",
        f"recommended robot.margin {report.recommended_margin:.3f} m (this plan's margin "
        f"{report.margin:g} m); flew {report.flown_s:.2f} s in {report.compute_time_s:.1f} s "
        f"({report.compute_cpu_s:.1f} CPU s)",
        *report.violations,
    ]
    return "\n".join(lines)


def cmd_fly(args: argparse.Namespace) -> int:
    if args.request == "-" and args.plan == "-":
        raise InvalidInputError("plan", "only one of PLAN and --request can be - (stdin)")
    plan_doc = load_json(args.plan, "plan")
    if not isinstance(plan_doc, dict):
        raise InvalidInputError("plan", "must be a JSON object (a plan response)")
    body: dict[str, Any] = {
        "plan": {k: plan_doc[k] for k in PLAN_FIELDS if plan_doc.get(k) is not None},
        "vehicle": args.vehicle,
    }
    if args.altitude is not None:
        body["altitude"] = args.altitude
    if args.request is not None:
        body["request"] = load_json(args.request, "request")
    else:
        certificate = plan_doc.get("certificate")
        radius = certificate.get("radius") if isinstance(certificate, dict) else None
        if radius is None:
            raise InvalidInputError(
                "request", "required: this plan does not say its robots' radius"
            )
        body["radius"] = radius
    request = parse_model(body, s.FlyRequest)
    workers = args.workers if args.workers is not None else os.cpu_count() or 1
    bar = _progress_bar(None, "vehicle", "flying")
    try:

        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        report = fly_plan(request, workers=workers, progress=progress)
    finally:
        bar.close()
    write_text(args.out, show(report) + "\n")
    if not getattr(args, "quiet", False):
        print(table(report), file=sys.stderr)
    return 0 if report.ok else EXIT_NOT_OK


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "fly", help="fly a smooth plan on a quadrotor model (rotorpy) and report it"
    )
    p.add_argument("plan", help="plan response JSON with a 'trajectory', - for stdin")
    p.add_argument(
        "--request",
        help="the plan's request JSON (radius, margin, obstacles); without it the plan's "
        "certificate gives the radius and there are no obstacles",
    )
    p.add_argument("--vehicle", default="crazyflie", help="vehicle model (default crazyflie)")
    p.add_argument(
        "--altitude",
        type=float,
        default=None,
        help="a planar plan's constant flight height in m (default 1); a 3D plan flies its "
        "own z and refuses it",
    )
    p.add_argument("--out", default="-", help="write the JSON report here (default -: stdout)")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="processes flying vehicles in parallel (default: one per CPU)",
    )
    p.set_defaults(func=cmd_fly)
