"""Where every command's output goes: the one rule for writing a file the user named.

``-`` is stdout, for every output of every command. A regular file, or a path that does not exist
yet, is written atomically: a temporary file beside it, flushed and fsynced, then renamed over it,
so a reader never sees half a file. Anything else (a symlink, a character device such as
``/dev/null``, a FIFO, ``/dev/stdout``) is opened and written through, never replaced: renaming over
a symlink would turn ``/dev/stdout`` into a regular file, and a FIFO has a reader waiting on that
very inode.

A command whose output is a file the program writes itself (a plot, an animation) writes it through
:func:`output_file`; a command whose output is a directory of files (``export``, ``simulate``,
``study``) writes them through :func:`output_directory`, for which ``-`` means a tar archive of
them on stdout (``formation export PLAN --out - | tar -x``), or, when there is exactly one file,
that file itself (``export --format csv --out -`` is the CSV).

Used by the CLI and by :mod:`api.jobs.batch`; it imports nothing of the CLI, so the jobs can use it
too.
"""

from __future__ import annotations

import io
import os
import stat
import sys
import tarfile
import tempfile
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


def _stdout_bytes(data: bytes) -> None:
    sys.stdout.flush()
    sys.stdout.buffer.write(data)
    sys.stdout.buffer.flush()


@contextmanager
def output_file(path: str | os.PathLike[str], suffix: str, field: str = "--out") -> Iterator[Path]:
    """A path for a writer that wants a file name (matplotlib, Pillow): ``path`` itself, or for
    ``-`` a temporary file ending in ``suffix`` (which picks the format) whose bytes go to stdout
    once the ``with`` block finishes without an exception."""
    if not is_stdio(path):
        yield Path(path)
        return
    with tempfile.TemporaryDirectory(prefix="formation-") as tmp:
        target = Path(tmp) / f"out{suffix}"
        yield target
        _stdout_bytes(target.read_bytes())


@contextmanager
def output_directory(path: str | os.PathLike[str], field: str = "--out") -> Iterator[Path]:
    """A directory to write a command's files into: ``path`` (created), or for ``-`` a temporary
    one whose files go to stdout when the ``with`` block finishes without an exception: the file
    itself if there is exactly one, else an uncompressed tar archive of them (names sorted,
    relative). Raises InvalidInputError naming ``field`` when the directory cannot be made."""
    if not is_stdio(path):
        directory = Path(path)
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InvalidInputError(field, f"cannot create {directory}: {exc.strerror}") from None
        yield directory
        return
    with tempfile.TemporaryDirectory(prefix="formation-") as tmp:
        directory = Path(tmp)
        yield directory
        files = sorted(p for p in directory.rglob("*") if p.is_file())
        if len(files) == 1:
            _stdout_bytes(files[0].read_bytes())
            return
        buffer = io.BytesIO()
        with tarfile.open(fileobj=buffer, mode="w", format=tarfile.PAX_FORMAT) as tar:
            for f in files:
                tar.add(f, arcname=str(f.relative_to(directory)), recursive=False)
        _stdout_bytes(buffer.getvalue())


__all__ = [
    "STDIO",
    "is_replaceable",
    "is_stdio",
    "open_output",
    "output_directory",
    "output_file",
    "writes_to_stdout",
    "write_text",
]
