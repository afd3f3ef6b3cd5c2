"""Subcommands of the ``formation`` CLI for the simulator: ``simulate``, ``study`` and ``validate``.

The parent CLI (``api/cli.py``) calls :func:`register` with its argparse subparsers object. Each
subcommand's ``func(args)`` returns the exit code: 0 ok, 1 a plan that fails validation,
2 bad input (one line on stderr naming the field).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

EXIT_OK = 0
EXIT_NOT_OK = 1
EXIT_BAD_INPUT = 2

SCENES = ("tunnel", "funnel", "macroscopic", "mobius")


def register(subparsers: Any) -> None:
    """Add ``simulate``, ``study`` and ``validate`` to the parent CLI's ``subparsers``."""
    p = subparsers.add_parser("simulate", help="run one of the paper's simulation scenes")
    p.add_argument("scene", choices=SCENES)
    p.add_argument("--n", type=int, default=None, help="number of robots (scene default if unset)")
    p.add_argument("--out", default="sim_out", help="output directory")
    p.add_argument("--max-steps", type=int, default=None, help="step cap (scene default if unset)")
    p.add_argument("--no-gif", action="store_true", help="skip the animated GIF")
    p.set_defaults(func=cmd_simulate)

    p = subparsers.add_parser("study", help="run a study from the paper (fig5)")
    p.add_argument("study", choices=("fig5",))
    p.add_argument("--out", default="fig5_out", help="output directory")
    p.add_argument("--n-min", type=int, default=3)
    p.add_argument("--n-max", type=int, default=25)
    p.add_argument("--robot-radius", type=float, default=0.05, help="robot radius R (m)")
    p.add_argument("--radius", type=float, default=1.0, help="formation radius r (m)")
    p.add_argument("--slot-speed", type=float, default=0.25, help="slot speed (m/s)")
    p.set_defaults(func=cmd_study)

    p = subparsers.add_parser(
        "validate", help="simulate a plan (PLAN.json) for a request (REQUEST.json)"
    )
    p.add_argument("request", help="request JSON (CONTRACT.md)")
    p.add_argument("plan", help="plan response JSON with 'times', 'waypoints' and 'goals'")
    p.set_defaults(func=cmd_validate)


def _default_n(scene: str) -> int:
    return {"tunnel": 5, "funnel": 5, "macroscopic": 6, "mobius": 17}[scene]


def cmd_simulate(args: argparse.Namespace) -> int:
    from sim.plotting import animate_scene, plot_scene
    from sim.scenes import run_scene

    n = args.n if args.n is not None else _default_n(args.scene)
    if n < 2 or n > 200:
        print(f"error: --n: must be between 2 and 200, got {n}", file=sys.stderr)
        return EXIT_BAD_INPUT
    result = run_scene(args.scene, n, max_steps=args.max_steps)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "run.json").write_text(json.dumps(result.to_dict(), indent=1))
    plot_scene(result, out / "paths.png")
    written = [out / "run.json", out / "paths.png"]
    if not args.no_gif:
        animate_scene(result, out / "run.gif")
        written.append(out / "run.gif")
    print(
        f"{args.scene} n={n}: time {result.time_taken:.2f} s "
        f"({'reached' if result.completed else 'step cap'}), min separation "
        f"{result.min_separation:.3f} m (2R = {2 * result.radius:.3f}), wall clearance "
        f"{result.min_wall_clearance:.3f} m, passed through a wall: {result.passed_through_wall}"
    )
    for path in written:
        print(f"wrote {path}")
    return EXIT_OK


def cmd_study(args: argparse.Namespace) -> int:
    import math

    from sim.fig5 import run_fig5, write_fig5
    from sim.scenes import SwarmParams

    if not 3 <= args.n_min <= args.n_max <= 60:
        print("error: --n-min/--n-max: need 3 <= n-min <= n-max <= 60", file=sys.stderr)
        return EXIT_BAD_INPUT
    for name in ("robot_radius", "radius", "slot_speed"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            print(f"error: --{name.replace('_', '-')}: must be > 0", file=sys.stderr)
            return EXIT_BAD_INPUT
    # The polygon itself must keep 2R(1 + margin) between neighbours at the largest n.
    params = SwarmParams(
        radius=args.robot_radius, formation_radius=args.radius, slot_speed=args.slot_speed
    )
    chord = 2.0 * args.radius * math.sin(math.pi / args.n_max)
    if chord < params.need:
        print(
            f"error: --robot-radius: neighbours at n = {args.n_max} are {chord:.3g} m apart, "
            f"less than 2R(1 + margin) = {params.need:.3g} m",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    result = run_fig5(range(args.n_min, args.n_max + 1), params)
    json_path, png_path = write_fig5(result, args.out)
    print(result.table())
    print(f"wrote {json_path}")
    print(f"wrote {png_path}")
    return EXIT_OK


def validate_files(request_path: str, plan_path: str) -> tuple[int, dict[str, Any] | str]:
    """(exit code, report dict or error line) for the ``validate`` subcommand: the same check as
    ``POST /validate`` (the integrator's report plus the exact certificate); exit 0 only when
    both accept the plan."""
    from api.cli.main import load_json
    from api.pipeline.run import run_validate
    from planner.errors import InfeasibleError, InvalidInputError

    try:
        request = load_json(request_path, "request")
        plan_doc = load_json(plan_path, "plan")
        if not isinstance(plan_doc, dict):
            raise InvalidInputError("plan", "must be a JSON object (a plan response)")
        for key in ("times", "waypoints"):
            if plan_doc.get(key) is None:
                raise InvalidInputError(f"plan.{key}", "missing (a plan response carries it)")
        report = run_validate({"request": request, "plan": plan_doc})
    except (InvalidInputError, InfeasibleError) as exc:
        return EXIT_BAD_INPUT, f"error: {exc.field}: {exc.reason}"
    accepted = bool(report.get("ok")) and bool(report["certificate"].get("ok"))
    return (EXIT_OK if accepted else EXIT_NOT_OK), report


def cmd_validate(args: argparse.Namespace) -> int:
    code, payload = validate_files(args.request, args.plan)
    if isinstance(payload, str):
        print(payload, file=sys.stderr)
    else:
        print(json.dumps(payload, indent=2))
    return code


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (``python -m api.cli.sim``) for when the parent CLI is not wired yet."""
    parser = argparse.ArgumentParser(prog="formation-sim")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
