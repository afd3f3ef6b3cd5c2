"""``formation serve``: the HTTP service on uvicorn, with embedded defaults.

Bound to anything but loopback, the service is reachable by whoever reaches the port: it refuses
to start that way without bearer tokens (``FORMATION_API_TOKENS``) unless told ``--insecure``.
"""

from __future__ import annotations

import argparse
import ipaddress
import math
import os
from typing import Any

from api.service.settings import get_settings
from planner.errors import InvalidInputError


def is_loopback(host: str) -> bool:
    """Whether ``host`` only accepts connections from this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a name that may resolve anywhere


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from api.service.supervision import SUPERVISOR_ENV

    settings = get_settings()
    if not is_loopback(args.host) and not settings.tokens() and not args.insecure:
        raise InvalidInputError(
            "--host",
            f"{args.host} is reachable from other machines and FORMATION_API_TOKENS is empty, so "
            "anyone could plan, validate and queue jobs; set tokens, or pass --insecure",
        )
    if args.workers > 1:
        # Each server process exits when this supervisor dies (api.service.supervision).
        os.environ[SUPERVISOR_ENV] = str(os.getpid())
    grace = settings.shutdown_grace_s
    uvicorn.run(
        "api.service.app:create_app",
        factory=True,
        host=args.host,
        port=args.port,
        workers=args.workers,
        # Connection, header and body limits uvicorn lacks (api.service.protocol).
        http="api.service.protocol:GuardedProtocol",
        # uvicorn takes whole seconds: the grace rounded up, never cut short.
        timeout_graceful_shutdown=max(1, math.ceil(grace)),
    )
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("serve", help="run the HTTP service")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default: loopback)")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--workers", type=int, default=1, help="server processes (each with its pool)")
    p.add_argument(
        "--insecure",
        action="store_true",
        help="serve a non-loopback --host without FORMATION_API_TOKENS",
    )
    p.set_defaults(func=cmd_serve)
