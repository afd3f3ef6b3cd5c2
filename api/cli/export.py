"""``formation export``: a smooth plan (PLAN.json, as ``formation plan`` writes it) to files in
a directory, through the same pipeline as ``POST /export``.

The directory then holds exactly this plan's export: files an older export left there (any
registered format's names, such as a larger swarm's ``robot_*.csv``) are removed; other files
are left alone. A plan whose ``status`` is not ok, or whose certificate is not ok, is refused
(exit 2) unless ``--force``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from api.cli.io import load_json, message_stream, write_text
from api.contract import schemas as s
from api.contract.convert import parse_model
from api.export import FORMATS
from api.outfile import is_stdio, output_directory
from api.pipeline.export import FORCE_HINT, export
from planner.errors import InvalidInputError

PLAN_FIELDS = ("times", "waypoints", "goals", "trajectory")


def refuse_unflyable(plan_doc: dict[str, Any]) -> None:
    """Raise unless the plan says it is ok and certified (a plan response always does)."""
    status = plan_doc.get("status")
    if status is not None and status != "ok":
        raise InvalidInputError("plan.status", f"the plan is {status}, not ok; {FORCE_HINT}")
    certificate = plan_doc.get("certificate")
    if isinstance(certificate, dict) and certificate.get("ok") is False:
        raise InvalidInputError(
            "plan.certificate", f"the plan's certificate is not ok; {FORCE_HINT}"
        )


def stale_files(directory: Path, keep: set[str]) -> list[Path]:
    """Files in ``directory`` an export may have written (any format's patterns) not in ``keep``."""
    found = {p for f in FORMATS.values() for pattern in f.patterns for p in directory.glob(pattern)}
    return sorted(p for p in found if p.is_file() and p.name not in keep)


def cmd_export(args: argparse.Namespace) -> int:
    plan_doc = load_json(args.plan, "plan")
    if not isinstance(plan_doc, dict):
        raise InvalidInputError("plan", "must be a JSON object (a plan response)")
    if not args.force:
        refuse_unflyable(plan_doc)
    body: dict[str, Any] = {
        "plan": {k: plan_doc[k] for k in PLAN_FIELDS if plan_doc.get(k) is not None},
        "format": args.format,
        "altitude": args.altitude,
        "dt": args.dt,
        "land": args.land,
        "relative": args.relative,
        "force": args.force,
    }
    if args.takeoff is not None:
        body["takeoff"] = args.takeoff
    if args.max_pieces is not None:
        body["max_pieces"] = args.max_pieces
    if args.request is not None:
        body["request"] = load_json(args.request, "request")
    out = export(parse_model(body, s.ExportRequest))
    with output_directory(args.out, "out") as directory:
        removed = [] if is_stdio(args.out) else stale_files(directory, set(out.files))
        for path in removed:
            path.unlink()
        for name, text in out.files.items():
            write_text(str(directory / name), text)
    for warning in out.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if not getattr(args, "quiet", False):
        refit = " (refitted)" if out.refit else ""
        gone = f", removed {len(removed)} older file(s)" if removed else ""
        where = "stdout" if is_stdio(args.out) else args.out
        print(
            f"wrote {len(out.files)} {args.format} file(s) to {where}: {out.pieces} pieces"
            f"{refit}, makespan {out.makespan:.6g} s, {out.duration:.6g} s in all{gone}",
            file=message_stream(args.out),
        )
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "export", help="a smooth plan's trajectory as Crazyswarm CSVs, sampled CSV or JSON"
    )
    p.add_argument("plan", help="plan response JSON with a 'trajectory', - for stdin")
    p.add_argument(
        "--format",
        choices=tuple(FORMATS),
        default="crazyswarm",
        help="; ".join(f"{f.name}: {f.description}" for f in FORMATS.values())
        + " (default crazyswarm)",
    )
    p.add_argument(
        "--out",
        required=True,
        help="directory to write the files into (- for stdout: the file itself when there is "
        "one, as for csv and json, else a tar archive of them)",
    )
    p.add_argument(
        "--altitude",
        type=float,
        default=1.0,
        help="crazyswarm: the plan's constant height z in m, > 0 (default 1)",
    )
    p.add_argument(
        "--takeoff",
        type=float,
        default=None,
        metavar="Z",
        help="crazyswarm: begin with a vertical climb from Z m (> 0, below the altitude; where "
        "the firmware's takeoff leaves the vehicle) to the altitude above each start (3D: to "
        "each start's own z, Z at least robot.height below it); needs --request",
    )
    p.add_argument(
        "--land",
        action="store_true",
        help="crazyswarm: end with a vertical descent above each goal (3D: from its own z) to "
        "the take-off height (0.1 m without --takeoff); needs --request",
    )
    p.add_argument(
        "--relative",
        action="store_true",
        help="crazyswarm: coordinates relative to each robot's first point, for "
        "startTrajectory(relative=True) (default: absolute, use relative=False)",
    )
    p.add_argument(
        "--force", action="store_true", help="export even a plan that is not ok or certified"
    )
    p.add_argument("--dt", type=float, default=0.1, help="csv: sampling step in s (default 0.1)")
    p.add_argument(
        "--max-pieces",
        type=int,
        default=None,
        help="refit to at most this many pieces (a Crazyflie holds 31) and certify again; "
        "needs --request",
    )
    p.add_argument(
        "--request",
        help="the plan's request JSON (radius, limits, obstacles): the export is certified for "
        "it; needed by --max-pieces, --takeoff and --land",
    )
    p.set_defaults(func=cmd_export)
