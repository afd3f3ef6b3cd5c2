"""The ``formation`` command line: one parser, the commands of each module, and one mapping from
what a command raised to its exit code and message (the error table of :mod:`api.pipeline.errors`).

Bad input exits with status 2 and one line on stderr naming the field; it never prints a traceback.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from api.cli import batch, plan, serve, sim
from api.pipeline.errors import answer_for, field_of, internal_error, reason_of

COMMAND_MODULES = (plan, sim, batch, serve)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="formation", description="Certified swarm formation planner"
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in COMMAND_MODULES:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, stream=sys.stderr)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (e.g. `| head`): stop quietly, as Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception as exc:  # noqa: BLE001 - every failure is one line, per the error table
        answer = answer_for(exc)
        if answer.http_status == 500:
            exc = internal_error(exc, f"running `formation {args.command}`")
        print(f"error: {field_of(exc)}: {reason_of(exc)}", file=sys.stderr)
        return answer.exit_code


if __name__ == "__main__":
    sys.exit(main())
