"""``formation batch IN.jsonl --out OUT.jsonl``: plan every line, resumably.

The work is :func:`api.jobs.batch.run_batch`; this module only reads the arguments, and checks
that a Dask scheduler answers before anything starts: a Dask server speaks first, sending its
handshake (one length-prefixed msgpack frame) as soon as it accepts, so the check connects, reads
that frame within :data:`SCHEDULER_HANDSHAKE_S` and decodes it; a closed port, a listener that
never answers, an HTTP server or anything else is one line naming the address and exit 2, not a
hang or a traceback.
"""

from __future__ import annotations

import argparse
import asyncio
import socket
import struct
import sys
import time
from typing import Any
from urllib.parse import urlsplit

from api.cli.io import message_stream
from api.jobs.batch import run_batch
from api.jobs.runners import SCHEDULER_ENV, DaskRunner, make_runner
from planner.errors import InvalidInputError

#: How long the scheduler may take to accept a connection and send its handshake.
SCHEDULER_HANDSHAKE_S = 10.0
#: Largest handshake frame believed (a real one is about 60 bytes).
HANDSHAKE_MAX_BYTES = 1 << 16


def _read_exactly(sock: socket.socket, n: int, deadline: float) -> bytes:
    buf = b""
    while len(buf) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise ConnectionError("closed the connection")
        buf += chunk
    return buf


def _handshake(frame: bytes) -> Any:
    """The message of a Dask handshake frame (raises on anything else)."""
    from distributed.comm.utils import from_frames
    from distributed.protocol.utils import unpack_frames

    frames, more = unpack_frames(frame, partial=True)
    if more:
        raise ValueError("a handshake is one frame")
    return asyncio.run(from_frames(frames))


def check_scheduler(address: str, timeout_s: float = SCHEDULER_HANDSHAKE_S) -> None:
    """Raise InvalidInputError naming ``--scheduler`` unless a Dask server at ``address``
    (``tcp://HOST:PORT`` or ``HOST:PORT``) sends its handshake within ``timeout_s``. Other schemes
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
    deadline = time.monotonic() + timeout_s
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            (size,) = struct.unpack("<Q", _read_exactly(sock, 8, deadline))
            if not 0 < size <= HANDSHAKE_MAX_BYTES:
                raise ValueError(size)
            message = _handshake(_read_exactly(sock, size, deadline))
    except TimeoutError:
        raise InvalidInputError(
            "--scheduler",
            f"no Dask scheduler answers at {address} (no handshake within {timeout_s:g} s)",
        ) from None
    except OSError as exc:
        raise InvalidInputError(
            "--scheduler", f"no Dask scheduler answers at {address} ({exc.strerror or exc})"
        ) from None
    except Exception:  # noqa: BLE001 - whatever it sent, it is not a Dask handshake
        message = None
    if not (isinstance(message, dict) and "pickle-protocol" in message):
        raise InvalidInputError(
            "--scheduler",
            f"{address} is not a Dask scheduler (what it sent is not a Dask handshake)",
        )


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
