"""The ``formation`` command line: goals, plan, table1, serve, plus the sim and batch commands.

Bad input exits with status 2 and one line on stderr naming the field; it never prints a traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from planner.errors import InfeasibleError, InvalidInputError, PlannerError

EXIT_BAD_INPUT = 2


def load_json(path: str, what: str = "request") -> Any:
    """Read a JSON file (``-`` for stdin); raise InvalidInputError naming the file on failure."""
    try:
        text = sys.stdin.read() if path == "-" else Path(path).read_text()
    except OSError as exc:
        raise InvalidInputError(what, f"cannot read {path}: {exc.strerror}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidInputError(
            what, f"{path} is not valid JSON ({exc.msg} at line {exc.lineno})"
        ) from None


def dump(obj: Any) -> str:
    return json.dumps(obj, indent=2, allow_nan=False, default=str)


def cmd_goals(args: argparse.Namespace) -> int:
    from api.pipeline.run import run_goals

    out = run_goals(load_json(args.file))
    if args.json:
        print(dump(out))
    else:
        print(f"case {out['case']}, assignment {out['assignment_method']}")
        for i, (g, a) in enumerate(zip(out["goals"], out["assignment"], strict=True)):
            print(f"robot {i:4d} -> target {a:4d} at ({g[0]: .6f}, {g[1]: .6f})")
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    from api.pipeline.run import run_request

    out = run_request(load_json(args.file))
    text = dump(out)
    if args.out:
        Path(args.out).write_text(text + "\n")
        m = out.get("metrics", {})
        print(f"{out['status']}: makespan {m.get('makespan')} s, wrote {args.out}")
        if out.get("reason"):
            print(out["reason"], file=sys.stderr)
    else:
        print(text)
    return 0 if out["status"] == "ok" else 1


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


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    uvicorn.run(
        "api.service.app:create_app",
        factory=True,
        host=args.host,
        port=args.port,
        workers=args.workers,
    )
    return 0


Registrar = Callable[[Any], None]

#: Modules that add their own subcommands through ``register(subparsers)``.
SUBCOMMAND_MODULES: tuple[str, ...] = ("api.jobs.batch", "api.cli.sim")


def _registrars() -> list[Registrar]:
    import importlib

    return [importlib.import_module(name).register for name in SUBCOMMAND_MODULES]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="formation", description="Certified swarm formation planner"
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("goals", help="goals, assignment and case of a request (no trajectory)")
    p.add_argument("file", help="request JSON (CONTRACT.md), - for stdin")
    p.add_argument("--json", action="store_true", help="print the JSON response")
    p.set_defaults(func=cmd_goals)

    p = sub.add_parser("plan", help="a certified plan for a request")
    p.add_argument("file", help="request JSON (CONTRACT.md), - for stdin")
    p.add_argument("--out", help="write the plan JSON here instead of stdout")
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("table1", help="the paper's Table I reproduced from the code")
    p.add_argument("--robot-radius", type=float, default=0.075, help="robot radius R (m)")
    p.add_argument("--radius", type=float, default=1.0, help="formation radius r (m)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_table1)

    p = sub.add_parser("serve", help="run the HTTP service")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--workers", type=int, default=1)
    p.set_defaults(func=cmd_serve)

    for register in _registrars():
        register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, stream=sys.stderr)
    try:
        return int(args.func(args))
    except (InvalidInputError, InfeasibleError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PlannerError as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (e.g. `| head`): stop quietly, as Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
