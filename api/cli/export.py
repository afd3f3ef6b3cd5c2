"""``formation export``: a smooth plan (PLAN.json, as ``formation plan`` writes it) to files in
a directory, through the same pipeline as ``POST /export``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from api.cli.io import load_json, write_text
from api.contract import schemas as s
from api.contract.convert import parse_model
from api.pipeline.export import export
from planner.errors import InvalidInputError

PLAN_FIELDS = ("times", "waypoints", "goals", "trajectory")


def cmd_export(args: argparse.Namespace) -> int:
    plan_doc = load_json(args.plan, "plan")
    if not isinstance(plan_doc, dict):
        raise InvalidInputError("plan", "must be a JSON object (a plan response)")
    body: dict[str, Any] = {
        "plan": {k: plan_doc[k] for k in PLAN_FIELDS if plan_doc.get(k) is not None},
        "format": args.format,
        "altitude": args.altitude,
        "dt": args.dt,
    }
    if args.max_pieces is not None:
        body["max_pieces"] = args.max_pieces
    if args.request is not None:
        body["request"] = load_json(args.request, "request")
    out = export(parse_model(body, s.ExportRequest))
    directory = Path(args.out)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidInputError("out", f"cannot create {directory}: {exc.strerror}") from None
    for name, text in out.files.items():
        write_text(str(directory / name), text)
    for warning in out.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if not getattr(args, "quiet", False):
        refit = " (refitted)" if out.refit else ""
        print(
            f"wrote {len(out.files)} {args.format} file(s) to {directory}: {out.pieces} pieces"
            f"{refit}, makespan {out.makespan:.6g} s"
        )
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "export", help="a smooth plan's trajectory as Crazyswarm CSVs, sampled CSV or JSON"
    )
    p.add_argument("plan", help="plan response JSON with a 'trajectory', - for stdin")
    p.add_argument(
        "--format",
        choices=("crazyswarm", "csv", "json"),
        default="crazyswarm",
        help="crazyswarm: one uav_trajectory CSV per robot; csv: samples.csv; json: "
        "trajectory.json (default crazyswarm)",
    )
    p.add_argument("--out", required=True, help="directory to write the files into")
    p.add_argument(
        "--altitude", type=float, default=1.0, help="crazyswarm: the constant z in m (default 1)"
    )
    p.add_argument("--dt", type=float, default=0.1, help="csv: sampling step in s (default 0.1)")
    p.add_argument(
        "--max-pieces",
        type=int,
        default=None,
        help="refit to at most this many pieces (a Crazyflie holds 31) and certify again; "
        "needs --request",
    )
    p.add_argument("--request", help="the plan's request JSON (limits, obstacles) for --max-pieces")
    p.set_defaults(func=cmd_export)
