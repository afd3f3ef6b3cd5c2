"""``formation simulate`` and ``formation study``: the paper's scenes and the Figure 5 study.

:func:`register` adds them to the parent parser (api.cli.main); each ``func(args)`` returns the
exit code: 0 ok, 1 the product found no certified plan for a scene, 2 bad input (one line on
stderr naming the argument). Both show a progress bar on stderr when it is a terminal.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from typing import Any

from api.cli.io import message_stream
from api.outfile import is_stdio, output_directory

EXIT_OK = 0
EXIT_NOT_OK = 1
EXIT_BAD_INPUT = 2

#: The scene names (sim.scenes.SCENES, repeated here so that building the parser imports no
#: simulator; tests check the two agree).
SCENES = ("tunnel", "funnel", "macroscopic", "mobius")


def register(subparsers: Any) -> None:
    """Add ``simulate`` and ``study`` to the parent CLI's ``subparsers``."""
    p = subparsers.add_parser("simulate", help="run one of the paper's simulation scenes")
    p.add_argument("scene", choices=SCENES)
    p.add_argument("--n", type=int, default=None, help="number of robots (scene default if unset)")
    p.add_argument(
        "--out", default="sim_out", help="output directory (- for stdout: a tar archive)"
    )
    p.add_argument("--max-steps", type=int, default=None, help="step cap (scene default if unset)")
    p.add_argument("--no-gif", action="store_true", help="skip the animated GIF")
    p.set_defaults(func=cmd_simulate)

    p = subparsers.add_parser("study", help="run a study from the paper (fig5)")
    p.add_argument("study", choices=("fig5",))
    p.add_argument(
        "--out", default="fig5_out", help="output directory (- for stdout: a tar archive)"
    )
    p.add_argument("--n-min", type=int, default=3)
    p.add_argument("--n-max", type=int, default=25)
    p.add_argument("--robot-radius", type=float, default=0.05, help="robot radius R (m)")
    p.add_argument("--radius", type=float, default=1.0, help="formation radius r (m)")
    p.add_argument("--slot-speed", type=float, default=0.25, help="slot speed limit (m/s)")
    p.add_argument("--slot-accel", type=float, default=0.5, help="slot acceleration limit (m/s^2)")
    p.set_defaults(func=cmd_study)


def _progress_bar(total: int | None, unit: str, desc: str) -> Any:
    """A tqdm bar on stderr (``total`` None: a counter), shown only when stderr is a terminal."""
    from tqdm import tqdm

    screen = shutil.get_terminal_size()
    return tqdm(
        total=total,
        unit=unit,
        desc=desc,
        file=sys.stderr,
        disable=not sys.stderr.isatty(),
        # tqdm hides its bar on a terminal that reports a 0x0 size (a bare pty); shutil falls back
        ncols=screen.columns,
        nrows=screen.lines,
        leave=False,
    )


def cmd_simulate(args: argparse.Namespace) -> int:
    from sim.plotting import animate_scene, plot_scene
    from sim.scenes import DEFAULT_N, UncertifiedPlanError, run_scene

    n = args.n if args.n is not None else DEFAULT_N[args.scene]
    if n < 2 or n > 200:
        print(f"error: --n: must be between 2 and 200, got {n}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.max_steps is not None and args.max_steps < 1:
        print(f"error: --max-steps: must be at least 1, got {args.max_steps}", file=sys.stderr)
        return EXIT_BAD_INPUT
    # The scripted scenes' length is known only once the product has planned them; the bar's
    # total is the cap when one is given, else it grows as it goes.
    with _progress_bar(args.max_steps, "step", args.scene) as bar:
        try:
            result = run_scene(args.scene, n, max_steps=args.max_steps, progress=bar.update)
        except UncertifiedPlanError as exc:
            print(f"error: {args.scene}: {exc}", file=sys.stderr)
            return EXIT_NOT_OK
    names = ["run.json", "paths.png"] + ([] if args.no_gif else ["run.gif"])
    with output_directory(args.out) as out:
        (out / "run.json").write_text(json.dumps(result.to_dict(), indent=1))
        plot_scene(result, out / "paths.png")
        if not args.no_gif:
            animate_scene(result, out / "run.gif")
    messages = message_stream(args.out)
    print(
        f"{args.scene} n={n}: time {result.time_taken:.2f} s "
        f"({'reached' if result.completed else 'step cap'}), min separation "
        f"{result.min_separation:.3f} m (2R = {2 * result.radius:.3f}), wall clearance "
        f"{result.min_wall_clearance:.3f} m, passed through a wall: {result.passed_through_wall}",
        file=messages,
    )
    where = "stdout (a tar archive)" if is_stdio(args.out) else args.out
    print(f"wrote {', '.join(names)} to {where}", file=messages)
    return EXIT_OK


def cmd_study(args: argparse.Namespace) -> int:
    from sim.fig5 import run_fig5, write_fig5
    from sim.scenes import SwarmParams, UncertifiedPlanError

    if not 3 <= args.n_min <= args.n_max <= 60:
        print("error: --n-min/--n-max: need 3 <= n-min <= n-max <= 60", file=sys.stderr)
        return EXIT_BAD_INPUT
    for name in ("robot_radius", "radius", "slot_speed", "slot_accel"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            print(f"error: --{name.replace('_', '-')}: must be > 0", file=sys.stderr)
            return EXIT_BAD_INPUT
    # The polygon itself must keep 2R(1 + margin) between neighbours at the largest n.
    params = SwarmParams(
        radius=args.robot_radius,
        formation_radius=args.radius,
        slot_speed=args.slot_speed,
        slot_accel=args.slot_accel,
    )
    chord = 2.0 * args.radius * math.sin(math.pi / args.n_max)
    if chord < params.need:
        print(
            f"error: --robot-radius: neighbours at n = {args.n_max} are {chord:.3g} m apart, "
            f"less than 2R(1 + margin) = {params.need:.3g} m",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    ns = range(args.n_min, args.n_max + 1)
    with _progress_bar(2 * len(ns), "run", "fig5") as bar:

        def advance(label: str) -> None:
            bar.set_postfix_str(label)
            bar.update()

        try:
            result = run_fig5(ns, params, progress=advance)
        except UncertifiedPlanError as exc:
            print(f"error: fig5: {exc}", file=sys.stderr)
            return EXIT_NOT_OK
    with output_directory(args.out) as out:
        json_path, png_path = write_fig5(result, out)
    messages = message_stream(args.out)
    print(result.table(), file=messages)
    where = "stdout (a tar archive)" if is_stdio(args.out) else args.out
    print(f"wrote {json_path.name}, {png_path.name} to {where}", file=messages)
    return EXIT_OK
