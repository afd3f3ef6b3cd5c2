"""The export formats' registry: a format is one module in ``api/export/`` with one function
decorated by :func:`register_format`, imported by ``api/export/__init__.py``, and its name in
the contract's ``ExportRequest.format`` (docs/contract.md says what it writes).

Every format is a pure function from a trajectory and :class:`ExportOptions` to files (name ->
text); the pipeline (:mod:`api.pipeline.export`) parses, certifies, refits and warns, the CLI
and the route write or send.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from planner.smooth import Trajectory


@dataclass(frozen=True)
class ExportOptions:
    """``altitude`` m (the plan's constant height, > 0); ``dt`` s (sampled formats' step);
    ``takeoff`` m: start with a vertical climb from this height (> 0, below ``altitude``) to
    ``altitude`` above each start (3D: to each start's own z), None for none; ``land``: end
    with a vertical descent at the goals (3D: from each goal's own z) back to ``takeoff`` (or
    to ``LAND_HEIGHT`` without it); ``relative``: coordinates relative to each robot's first
    point instead of absolute; ``vertical_speed`` m/s and ``vertical_accel`` m/s^2 bound the
    climb and the descent."""

    altitude: float = 1.0
    dt: float = 0.1
    takeoff: float | None = None
    land: bool = False
    relative: bool = False
    vertical_speed: float = 1.0
    vertical_accel: float = 2.0


Writer = Callable[[Trajectory, ExportOptions], dict[str, str]]
PieceCount = Callable[[Trajectory, ExportOptions], int]


@dataclass(frozen=True)
class ExportFormat:
    """A registered format: ``write`` makes its files, ``patterns`` (globs) match every file it
    can write (so an output folder can be cleared of an older export's), ``pieces`` counts the
    pieces per robot in its files (None: the format has no pieces of its own), ``vertical``
    whether it can hold a take-off and a landing (it has z), ``piece_limit`` the most pieces a
    vehicle holds (None: no limit), ``sampled`` whether it samples every ``dt`` (its size is
    then bounded before it is written)."""

    name: str
    description: str
    write: Writer
    patterns: tuple[str, ...]
    vertical: bool = False
    pieces: PieceCount | None = None
    piece_limit: int | None = None
    sampled: bool = False


FORMATS: dict[str, ExportFormat] = {}


def register_format(
    name: str,
    description: str,
    patterns: tuple[str, ...],
    *,
    vertical: bool = False,
    pieces: PieceCount | None = None,
    piece_limit: int | None = None,
    sampled: bool = False,
) -> Callable[[Writer], Writer]:
    """Decorator adding the writer to :data:`FORMATS` under ``name``."""

    def add(write: Writer) -> Writer:
        FORMATS[name] = ExportFormat(
            name, description, write, patterns, vertical, pieces, piece_limit, sampled
        )
        return write

    return add
