"""Where every command's output goes: the one rule for writing a file the user named.

``-`` is stdout. A regular file, or a path that does not exist yet, is written atomically: a
temporary file beside it, flushed and fsynced, then renamed over it, so a reader never sees half a
file. Anything else (a symlink, a character device such as ``/dev/null``, a FIFO, ``/dev/stdout``)
is opened and written through, never replaced: renaming over a symlink would turn
``/dev/stdout`` into a regular file, and a FIFO has a reader waiting on that very inode.

Used by the CLI (``plan --out``, ``batch --out``) and by :mod:`api.jobs.batch`; it imports nothing
of the CLI, so the jobs can use it too.
"""

from __future__ import annotations

import os
import stat
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO

from planner.errors import InvalidInputError

STDIO = "-"


def is_stdio(path: str | os.PathLike[str]) -> bool:
    """``path`` is ``-`` (stdin for an input, stdout for an output)."""
    return os.fspath(path) == STDIO


def is_replaceable(path: str | os.PathLike[str]) -> bool:
    """``path`` is a regular file (not a symlink to one) or does not exist: the atomic
    temp-and-rename write may replace it. False for ``-``, symlinks, devices, FIFOs, sockets."""
    if is_stdio(path):
        return False
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return True
    return stat.S_ISREG(mode)


def writes_to_stdout(path: str | os.PathLike[str]) -> bool:
    """``path`` is ``-`` or the very file stdout already is (``/dev/stdout``, ``/dev/fd/1``, or
    the file stdout was redirected to): a command's own messages must go elsewhere then."""
    if is_stdio(path):
        return True
    try:
        target = os.stat(path)
        out = os.fstat(sys.stdout.fileno())
    except (OSError, ValueError):
        return False
    return (target.st_dev, target.st_ino) == (out.st_dev, out.st_ino)


def _cannot(path: str | os.PathLike[str], field: str, exc: OSError) -> InvalidInputError:
    return InvalidInputError(field, f"cannot write {os.fspath(path)}: {exc.strerror or exc}")


@contextmanager
def open_output(path: str | os.PathLike[str], field: str = "--out") -> Iterator[TextIO]:
    """A text file to write ``path`` through, by the rule of this module. The atomic write
    replaces the target only when the ``with`` block finishes without an exception.

    Raises InvalidInputError naming ``field`` when the path cannot be opened or replaced.
    """
    if is_stdio(path):
        yield sys.stdout
        sys.stdout.flush()
        return
    target = Path(path)
    if not is_replaceable(target):
        try:
            # Follows a symlink; a FIFO blocks here until it has a reader, as `cat > fifo` does.
            fh = open(target, "w", encoding="utf-8")  # noqa: SIM115 - closed just below
        except OSError as exc:
            raise _cannot(path, field, exc) from None
        with fh:
            yield fh
        return
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fh = open(tmp, "w", encoding="utf-8")  # noqa: SIM115 - closed just below
    except OSError as exc:
        raise _cannot(path, field, exc) from None
    try:
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        try:
            os.replace(tmp, target)
        except OSError as exc:
            raise _cannot(path, field, exc) from None
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: str | os.PathLike[str], text: str, field: str = "--out") -> None:
    """Write ``text`` to ``path`` by the rule of this module (see :func:`open_output`)."""
    with open_output(path, field) as fh:
        fh.write(text)


__all__ = [
    "STDIO",
    "is_replaceable",
    "is_stdio",
    "open_output",
    "writes_to_stdout",
    "write_text",
]
