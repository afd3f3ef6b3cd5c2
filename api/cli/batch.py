"""``formation batch IN.jsonl --out OUT.jsonl``: plan every line, resumably.

The work is :func:`api.jobs.batch.run_batch`; this module only reads the arguments."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from api.jobs.batch import run_batch
from api.jobs.runners import SCHEDULER_ENV, make_runner
from planner.errors import InvalidInputError


def cmd_batch(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise InvalidInputError("--workers", "must be at least 1")
    runner = make_runner(args.workers, args.scheduler)
    summary = run_batch(
        args.input, args.out, db_path=args.db, runner=runner, progress=sys.stderr.isatty()
    )
    print(summary.line())
    return 0


def register(subparsers: Any) -> None:
    """Add ``formation batch`` to the CLI."""
    p = subparsers.add_parser(
        "batch",
        help="plan every request of a JSONL file (resumable)",
        description=(
            "One request (docs/contract.md) per input line, one plan per output line with the "
            "line's id. Results are kept in SQLite as they finish; run the same command again "
            "after an interruption and it continues where it stopped."
        ),
    )
    p.add_argument("input", help="input JSONL: one request per line, optional string 'id'")
    p.add_argument("--out", required=True, help="output JSONL, rewritten at the end in input order")
    p.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: CPU count)"
    )
    p.add_argument(
        "--scheduler",
        default=None,
        help=f"Dask scheduler address tcp://HOST:PORT (default: ${SCHEDULER_ENV}; local if unset)",
    )
    p.add_argument("--db", default=None, help="SQLite results file (default: OUT path + .sqlite)")
    p.set_defaults(func=cmd_batch)
