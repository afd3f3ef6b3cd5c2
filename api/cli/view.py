"""``formation view`` and ``formation plot``: a plan (``formation plan --out``) to something to
look at.

``view`` writes one self-contained HTML file (the ``GET /viewer`` page with its JS and CSS
inlined and the plan embedded) that opens offline in any browser. ``plot`` writes a PNG (paths,
starts and goals) or, with ``--gif``, an animation; robots are always discs of their true radius
R, in metres, so R comes from the request (``--request``, which also gives the obstacles) or from
``--radius``. Bad input exits 2 with one line naming the field, as every command does.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from api.cli.io import load_json, message_stream, write_text
from api.contract import schemas as s
from api.contract.convert import parse_request
from api.outfile import is_stdio, output_file
from planner.errors import InvalidInputError


def load_plan(path: str) -> dict[str, Any]:
    """A plan response from ``path`` (``-`` for stdin): a JSON object."""
    plan = load_json(path, "plan")
    if not isinstance(plan, dict):
        raise InvalidInputError("plan", "must be a JSON object (a plan response)")
    return plan


def load_request(path: str | None) -> tuple[dict[str, Any] | None, s.TransformRequest | None]:
    """The request JSON at ``path`` as read and as parsed (both None without a path)."""
    if path is None:
        return None, None
    raw = load_json(path, "request")
    return raw, parse_request(raw)


def cmd_view(args: argparse.Namespace) -> int:
    from api.service.routes.viewer import standalone_html

    if args.plan == "-" and args.request == "-":
        raise InvalidInputError("plan", "only one of PLAN and --request can be - (stdin)")
    plan = load_plan(args.plan)
    raw_request, _ = load_request(args.request)
    write_text(args.out, standalone_html(plan, raw_request))
    if not getattr(args, "quiet", False):
        print(
            f"wrote {args.out} (open it in a browser; it works offline)",
            file=message_stream(args.out),
        )
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    import numpy as np

    from planner.problem import Obstacle, Plan

    if args.plan == "-" and args.request == "-":
        raise InvalidInputError("plan", "only one of PLAN and --request can be - (stdin)")
    plan_doc = load_plan(args.plan)
    _, request = load_request(args.request)
    if args.radius is not None:
        if not args.radius > 0:
            raise InvalidInputError("radius", f"must be > 0 m, got {args.radius:g}")
        radius = float(args.radius)
    elif request is not None:
        radius = request.robot.radius
    else:
        raise InvalidInputError(
            "radius", "robots are drawn at their true size: give --request REQ.json or --radius R"
        )
    for key in ("times", "waypoints"):
        if plan_doc.get(key) is None:
            status = plan_doc.get("status", "unknown")
            raise InvalidInputError(
                f"plan.{key}", f"missing: the plan (status {status}) has no motion"
            )
    try:
        plan = Plan(
            np.asarray(plan_doc["times"], dtype=float),
            np.asarray(plan_doc["waypoints"], dtype=float),
        )
    except (TypeError, ValueError):
        raise InvalidInputError("plan.waypoints", "must be (K+1, N, 2) numbers") from None
    walls = tuple(
        Obstacle.from_points(o.polygon, f"obstacles[{k}].polygon")
        for k, o in enumerate(request.obstacles if request else [])
    )
    title = args.title or (
        f"{plan_doc.get('status', 'plan')}, n = {plan.positions.shape[1]}, "
        f"makespan = {plan.makespan:.2f} s, R = {radius:g} m"
    )
    from sim.plotting import animate_plan, plot_plan_paths

    if not 2 <= args.frames <= 200:
        raise InvalidInputError("frames", f"must be between 2 and 200, got {args.frames}")
    suffix = ".gif" if args.gif else (Path(args.out).suffix or ".png")
    with output_file(args.out, suffix if is_stdio(args.out) else "") as path:
        if args.gif:
            animate_plan(plan, radius, path, walls=walls, title=title, frames=args.frames)
        else:
            plot_plan_paths(plan, radius, path, walls=walls, title=title)
    if not getattr(args, "quiet", False):
        print(f"wrote {args.out}", file=message_stream(args.out))
    return 0


def register(subparsers: Any) -> None:
    """Add ``view`` and ``plot`` to the parent CLI's ``subparsers``."""
    p = subparsers.add_parser(
        "view", help="one self-contained HTML file that animates a plan (opens offline)"
    )
    p.add_argument("plan", help="plan response JSON (formation plan --out), - for stdin")
    p.add_argument("--request", help="its request JSON: the robots' radius and the obstacles")
    p.add_argument("--out", required=True, help="the HTML file to write (- for stdout)")
    p.set_defaults(func=cmd_view)

    p = subparsers.add_parser(
        "plot", help="a PNG (or with --gif an animation) of a plan, robots at true size"
    )
    p.add_argument("plan", help="plan response JSON (formation plan --out), - for stdin")
    p.add_argument("--request", help="its request JSON: the robots' radius and the obstacles")
    p.add_argument("--radius", type=float, help="robot radius R (m); overrides the request's")
    p.add_argument("--out", required=True, help="the PNG (or GIF) file to write (- for stdout)")
    p.add_argument("--gif", action="store_true", help="an animated GIF instead of a still")
    p.add_argument("--frames", type=int, default=60, help="GIF frames (2 to 200)")
    p.add_argument("--title", help="the figure's title")
    p.set_defaults(func=cmd_plot)
