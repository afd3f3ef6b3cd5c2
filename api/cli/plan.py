"""``formation goals``, ``plan``, ``validate`` and ``table1``: one request (or plan) at a time,
through the same pipeline as the service."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from api.cli.io import dump, load_json, message_stream, show, write_text
from api.contract import schemas as s
from api.contract.convert import parse_model, parse_request
from api.pipeline import run
from api.pipeline.deadline import Deadline
from api.pipeline.errors import EXIT_NOT_OK
from api.pipeline.outcome import exit_code
from api.pipeline.validate import validate
from planner.errors import InvalidInputError


def print_warnings(out: s.PlanResponse, args: argparse.Namespace) -> None:
    """A plan's warnings on stderr, one ``warning: ...`` line each (none with -q)."""
    if getattr(args, "quiet", False):
        return
    for warning in out.warnings:
        print(f"warning: {warning}", file=sys.stderr)


def cmd_goals(args: argparse.Namespace) -> int:
    out = run.goals(parse_request(load_json(args.file)))
    print_warnings(out, args)
    if args.json:
        print(show(out, exclude={"times", "waypoints"}))
    else:
        assert out.goals is not None and out.assignment is not None
        print(f"case {out.case}, assignment {out.assignment_method}")
        for i, (g, a) in enumerate(zip(out.goals, out.assignment, strict=True)):
            print(f"robot {i:4d} -> target {a:4d} at ({g[0]: .6f}, {g[1]: .6f})")
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    # One deadline for the whole request, from reading it to the written answer.
    arrived = time.monotonic()
    request = parse_request(load_json(args.file))
    deadline = Deadline.since(arrived, request.planner.time_limit_s)
    out = run.encoded_within(run.plan(request, deadline), deadline)
    text = show(out)
    if args.out:
        write_text(args.out, text + "\n")
        if not getattr(args, "quiet", False):
            where = "stdout" if args.out == "-" else args.out
            print(
                f"{out.status}: makespan {out.metrics.makespan} s, wrote {where}",
                file=message_stream(args.out),
            )
        if out.reason:
            print(out.reason, file=sys.stderr)
    else:
        print(text)
    print_warnings(out, args)
    return exit_code(out)


def cmd_validate(args: argparse.Namespace) -> int:
    """The same check as ``POST /validate`` (the integrator's report plus the exact
    certificate); exit 0 only when both accept the plan."""
    if args.request == "-" and args.plan == "-":
        raise InvalidInputError("plan", "only one of REQUEST and PLAN can be - (stdin)")
    request = load_json(args.request, "request")
    plan_doc = load_json(args.plan, "plan")
    if not isinstance(plan_doc, dict):
        raise InvalidInputError("plan", "must be a JSON object (a plan response)")
    for key in ("times", "waypoints"):
        if plan_doc.get(key) is None:
            raise InvalidInputError(f"plan.{key}", "missing (a plan response carries it)")
    fields = {k: plan_doc.get(k) for k in ("times", "waypoints", "goals", "trajectory")}
    body = parse_model({"request": request, "plan": fields}, s.ValidateRequest)
    report = validate(body)
    print(show(report))
    return 0 if report.ok and report.certificate.ok else EXIT_NOT_OK


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "goals", help="goals, assignment and case of a request (no trajectory)"
    )
    p.add_argument("file", help="request JSON (docs/contract.md), - for stdin")
    p.add_argument("--json", action="store_true", help="print the JSON response")
    p.set_defaults(func=cmd_goals)

    p = subparsers.add_parser("plan", help="a certified plan for a request")
    p.add_argument("file", help="request JSON (docs/contract.md), - for stdin")
    p.add_argument("--out", help="write the plan JSON here (- for stdout) and print a summary line")
    p.set_defaults(func=cmd_plan)

    p = subparsers.add_parser(
        "validate", help="simulate and certify a plan (PLAN.json) for a request (REQUEST.json)"
    )
    p.add_argument("request", help="request JSON (docs/contract.md), - for stdin")
    p.add_argument(
        "plan", help="plan response JSON with 'times', 'waypoints' and 'goals', - for stdin"
    )
    p.set_defaults(func=cmd_validate)

    p = subparsers.add_parser("table1", help="the paper's Table I reproduced from the code")
    p.add_argument("--robot-radius", type=float, default=0.075, help="robot radius R (m)")
    p.add_argument("--radius", type=float, default=1.0, help="formation radius r (m)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_table1)


def cmd_table1(args: argparse.Namespace) -> int:
    from planner.macroscopic import table_one

    cells = table_one(robot_radius=args.robot_radius, radius=args.radius)
    agree = sum(c.agrees for c in cells)
    if args.json:
        print(
            dump(
                {
                    "robot_radius": args.robot_radius,
                    "formation_radius": args.radius,
                    "assumption": (
                        "a collision is a pair of robots closer than 2R at any time while the "
                        "regular "
                        "n-gon, rotated by the offset from orientation 0, deflates fully along y"
                    ),
                    "agree": agree,
                    "cells": [
                        {
                            "n": c.n,
                            "offset_deg": c.offset_deg,
                            "ours": c.ours,
                            "paper": c.paper,
                            "agrees": c.agrees,
                        }
                        for c in cells
                    ],
                }
            )
        )
    else:
        print(f"Table I, R = {args.robot_radius:g} m, r = {args.radius:g} m: ours/paper")
        offsets = sorted({c.offset_deg for c in cells})
        print("n  " + "".join(f"{o:>10g}°" for o in offsets))
        for n in sorted({c.n for c in cells}):
            row = [c for c in cells if c.n == n]
            print(
                f"{n:<3d}"
                + "".join(f"{c.ours:>6d}/{c.paper}{'' if c.agrees else '!':<2}" for c in row)
            )
        print(f"{agree} of {len(cells)} cells agree")
    return 0
