"""The ``formation`` command line: one parser, the commands of each module, and one mapping from
what a command raised to its exit code and message (the error table of :mod:`api.pipeline.errors`).

Bad input exits with status 2 and one line on stderr naming the field; it never prints a traceback.
``-v`` and ``-q`` work before or after the command. Without ``-v`` the solvers' own chatter (OSQP
statuses that qpsolvers reports as warnings, here and in the planning processes) is silenced: a
plan's status and reason already say what happened.

Ctrl-C (SIGINT) is one line, ``interrupted``, and exit code 130, at any moment: this module imports
only the standard library at the top, so the command's own imports (numpy, the planners, seconds
on a cold start) run inside :func:`main`'s handler; once interrupted, further SIGINTs are ignored
while the planning processes are stopped. The planning processes themselves never see it
(:class:`api.pipeline.pool.PlanningPool`).
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import time
import warnings
from importlib.metadata import PackageNotFoundError, version
from types import ModuleType
from typing import NoReturn

#: Exit code of a command stopped by SIGINT (128 + 2, as shells report it).
EXIT_INTERRUPTED = 130
#: How long an interrupted command waits for its planning processes to end (s).
CHILD_EXIT_S = 3.0


def command_modules() -> tuple[ModuleType, ...]:
    """The modules that add the commands, in help order (imported here, not at the top)."""
    from api.cli import batch, export, fly, plan, serve, sim, view

    return (plan, sim, batch, serve, view, export, fly)


#: Modules whose ``warnings.warn`` calls -v lets through: qpsolvers reports every OSQP status
#: but "solved" as a UserWarning, and warns when it converts a matrix to sparse.
SOLVER_WARNING_MODULES = (
    "qpsolvers.solvers.osqp_",
    "qpsolvers.conversions.ensure_sparse_matrices",
    "osqp.interface",
)


def package_version() -> str:
    try:
        return version("formation-planner")
    except PackageNotFoundError:
        return "unknown"


def _add_verbosity(parser: argparse.ArgumentParser, default: object) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        default=default,
        help="log progress and the solvers' own messages to stderr",
    )
    group.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        default=default,
        help="only errors on stderr, no summary lines",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="formation", description="Certified swarm formation planner"
    )
    parser.add_argument("--version", action="version", version=f"formation {package_version()}")
    _add_verbosity(parser, False)
    sub = parser.add_subparsers(dest="command", required=True)
    for module in command_modules():
        module.register(sub)
    for command in sub.choices.values():
        # SUPPRESS: a command's own -v/-q only sets the flag when given, so it never resets
        # one given before the command.
        _add_verbosity(command, argparse.SUPPRESS)
    return parser


def silence_solvers() -> None:
    """Ignore the solvers' warnings here and, through PYTHONWARNINGS, in the planning processes
    this command starts (they are spawned, so they inherit the environment, not the filters).
    IPOPT's banner and iteration log are already off (``print_level`` 0, ``sb``) in
    planner.trajectory.nlp."""
    warnings.filterwarnings("ignore", module=r"(qpsolvers|osqp)(\.|$)")
    filters = [f"ignore::Warning:{module}" for module in SOLVER_WARNING_MODULES]
    inherited = os.environ.get("PYTHONWARNINGS")
    os.environ["PYTHONWARNINGS"] = ",".join([*filters, *([inherited] if inherited else [])])


def main(argv: list[str] | None = None) -> int:
    """Run the command of ``argv`` (default ``sys.argv[1:]``); returns its exit code."""
    try:
        return _main(argv)
    except KeyboardInterrupt:
        code = interrupted()
    except Exception as exc:
        if not caused_by_interrupt(exc):
            raise
        code = interrupted()
    if argv is None:  # the program itself, not a caller in Python
        exit_now(code)
    return code


def caused_by_interrupt(exc: BaseException) -> bool:
    """Whether a Ctrl-C is behind ``exc``: pybind11 extensions (osqp, parts of scipy) turn an
    exception in their module's initialisation into ``ImportError("initialization failed")``
    from it, so a Ctrl-C while one is imported arrives as that ImportError."""
    seen: set[int] = set()
    cause: BaseException | None = exc
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, KeyboardInterrupt):
            return True
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    return False


def exit_now(code: int) -> NoReturn:
    """Exit with ``code`` without the interpreter's finalisation. After a Ctrl-C the command has
    already stopped its planning processes and committed its results; finalisation resets the
    signal handlers and, now and then, dies of the very interrupt already answered (exit -2
    instead of 130).

    The one part of finalisation kept is multiprocessing's own (its finalisers of priority 0 and
    up): it unlinks the planning pool's named semaphores, which the resource tracker, left alone,
    reports on stderr as "leaked" after our one line. Planning processes still alive (a Ctrl-C
    while the pool was starting them) are terminated first: one still starting opens those
    semaphores by name and would print a traceback if they were gone. If one outlives
    :data:`CHILD_EXIT_S`, the semaphores are left to the tracker."""
    if "multiprocessing.util" in sys.modules:
        import multiprocessing
        from multiprocessing import util

        children = multiprocessing.active_children()
        for child in children:
            child.terminate()
        until = time.monotonic() + CHILD_EXIT_S
        for child in children:
            child.join(timeout=max(0.0, until - time.monotonic()))
        if not any(child.is_alive() for child in children):
            util._run_finalizers(0)  # type: ignore[attr-defined]  # noqa: SLF001 - as exit does
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def interrupted() -> int:
    """Report a Ctrl-C in one line and return its exit code; later ones are ignored, so the
    cleanup that follows (stopping planning processes, exiting) is not interrupted again."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    print("interrupted", file=sys.stderr)
    return EXIT_INTERRUPTED


def _main(argv: list[str] | None) -> int:
    from api.pipeline.errors import answer_for, field_of, internal_error, reason_of

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.verbose and args.quiet:
        parser.error("-v and -q cannot be used together")
    level = logging.INFO if args.verbose else logging.ERROR if args.quiet else logging.WARNING
    logging.basicConfig(level=level, stream=sys.stderr)
    if not args.verbose:
        silence_solvers()
    try:
        return int(args.func(args))
    except BrokenPipeError:
        # The reader went away (e.g. `| head`): stop quietly, as Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception as exc:  # noqa: BLE001 - every failure is one line, per the error table
        if caused_by_interrupt(exc):
            raise  # a Ctrl-C: main() answers it
        answer = answer_for(exc)
        if answer.http_status == 500:
            exc = internal_error(exc, f"running `formation {args.command}`")
        print(f"error: {field_of(exc)}: {reason_of(exc)}", file=sys.stderr)
        return answer.exit_code


if __name__ == "__main__":
    sys.exit(main())
