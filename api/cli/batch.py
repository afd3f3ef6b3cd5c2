"""``formation batch IN.jsonl --out OUT.jsonl``: plan every line, resumably.

The work is :func:`api.jobs.batch.run_batch`; this module only reads the arguments, and checks
that a Dask scheduler answers before anything starts (one line naming the address, not a
traceback half a minute later).
"""

from __future__ import annotations

import argparse
import socket
import sys
from typing import Any
from urllib.parse import urlsplit

from api.cli.io import message_stream
from api.jobs.batch import run_batch
from api.jobs.runners import SCHEDULER_ENV, DaskRunner, make_runner
from planner.errors import InvalidInputError

#: How long the scheduler may take to accept a connection before the batch is refused.
SCHEDULER_CONNECT_S = 5.0


def check_scheduler(address: str, timeout_s: float = SCHEDULER_CONNECT_S) -> None:
    """Raise InvalidInputError naming ``--scheduler`` unless something accepts a TCP connection
    at ``address`` (``tcp://HOST:PORT`` or ``HOST:PORT``) within ``timeout_s``. Other schemes
    (tls://, ws://, ...) are left to Dask."""
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme != "tcp":
        return
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None:
        raise InvalidInputError("--scheduler", f"{address!r} is not tcp://HOST:PORT")
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        why = "timed out" if isinstance(exc, TimeoutError) else exc.strerror or str(exc)
        raise InvalidInputError(
            "--scheduler", f"no Dask scheduler answers at {address} ({why})"
        ) from None


def cmd_batch(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise InvalidInputError("--workers", "must be at least 1")
    runner = make_runner(args.workers, args.scheduler)
    if isinstance(runner, DaskRunner):
        check_scheduler(runner.address)
    summary = run_batch(
        args.input, args.out, db_path=args.db, runner=runner, progress=sys.stderr.isatty()
    )
    if not getattr(args, "quiet", False):
        print(summary.line(), file=message_stream(args.out))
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
    p.add_argument(
        "input", help="input JSONL (- for stdin): one request per line, optional string 'id'"
    )
    p.add_argument(
        "--out",
        required=True,
        help=(
            "output JSONL (- for stdout), rewritten at the end in input order: atomically for a "
            "regular file, written through for a symlink, device or FIFO"
        ),
    )
    p.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: CPU count)"
    )
    p.add_argument(
        "--scheduler",
        default=None,
        help=f"Dask scheduler address tcp://HOST:PORT (default: ${SCHEDULER_ENV}; local if unset)",
    )
    p.add_argument(
        "--db",
        default=None,
        help=(
            "SQLite results file (default: OUT.sqlite; for an OUT that is not a regular file, "
            "IN.sqlite; for stdin to such an OUT, a temporary file)"
        ),
    )
    p.set_defaults(func=cmd_batch)
