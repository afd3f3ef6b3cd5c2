"""Crazyswarm's ``uav_trajectory`` CSV: one file per robot, one row per piece.

The layout is what ``uav_trajectory.Trajectory.loadcsv`` reads (USC-ACTLab/crazyswarm,
``ros_ws/src/crazyswarm/scripts/uav_trajectory.py``: ``np.loadtxt(filename, delimiter=",",
skiprows=1, ...)``, then per row ``Polynomial4D(row[0], row[1:9], row[9:17], row[17:25],
row[25:33])``): a header row, then per piece its duration and the ascending monomial
coefficients of x, y, z and yaw in the piece's local time, eight each. A planar plan flies at
the constant ``altitude`` (z^0, the rest 0); a 3D plan's z is its own planned z (``altitude`` is
not used). Yaw is 0.

Older copies of ``loadcsv`` call ``np.loadtxt`` without ``ndmin=2``, so a file of one row loads
as a flat array and fails; a one-piece trajectory is therefore written as two pieces (the same
polynomial re-expanded about its midpoint, the same curve).

Coordinates are absolute (the plan's own frame, metres): fly them with
``startTrajectory(..., relative=False)``; Crazyswarm's default ``relative=True`` shifts the
trajectory to start where the vehicle is. With ``relative`` every file is written relative to
its own first point instead (it starts at (0, 0, 0)), for ``relative=True``.

Take-off and landing (``ExportOptions.takeoff``, ``land``): a first row that climbs vertically
above the robot's start from the take-off height to the altitude, and a last row that descends
vertically above its goal back to it (or to :data:`LAND_HEIGHT`), each a rest-to-rest quintic in
z no faster than the vertical limits. All robots climb at once, from their starts, and descend
at once, at their goals: their horizontal distances stay those of the starts and goals, which
the plan keeps at least 2R apart (the pipeline checks), so neither can collide.
In 3D the first row climbs from the take-off height to the robot's own start z and the last
descends from its own goal z, every robot in the same time (:mod:`api.export.vertical`), and the
pipeline certifies the whole motion.

The onboard limit: the Crazyflie firmware keeps uploaded trajectories in
``TRAJECTORY_MEMORY_SIZE 4096`` bytes ("4k allows us to store 31 poly4d pieces",
bitcraze/crazyflie-firmware ``src/modules/src/crtp_commander_high_level.c``), and a piece is a
``struct poly4d { float p[4][PP_SIZE]; float duration; }`` with ``PP_SIZE = 8``
(``src/modules/interface/pptraj.h``): 4 * 8 * 4 + 4 = 132 bytes, so 4096 // 132 = 31 pieces.
"""

from __future__ import annotations

from math import comb

import numpy as np

from api.export.base import ExportOptions, register_format
from api.export.vertical import (
    bottom_of_landing,
    quintic,
    spatial_motion,
    vertical_duration,
)
from planner._types import FloatArray
from planner.errors import InvalidInputError
from planner.smooth import MAX_DEGREE, Trajectory

#: Bytes of trajectory memory on a Crazyflie and of one poly4d piece (see the module docstring).
TRAJECTORY_MEMORY_BYTES = 4096
POLY4D_BYTES = 4 * (MAX_DEGREE + 1) * 4 + 4
#: The most pieces one Crazyflie holds: 31.
CRAZYFLIE_MAX_PIECES = TRAJECTORY_MEMORY_BYTES // POLY4D_BYTES

AXES = ("x", "y", "z", "yaw")
HEADER = ",".join(["Duration"] + [f"{a}^{k}" for a in AXES for k in range(MAX_DEGREE + 1)])


def file_name(robot: int, n: int) -> str:
    """``robot_007.csv``: zero-padded to the swarm's size, so names sort in robot order."""
    return f"robot_{robot:0{max(3, len(str(n - 1)))}d}.csv"


def shifted(coefficients: FloatArray, shift: float) -> FloatArray:
    """Ascending coefficients (..., d+1) of ``q(tau) = p(tau + shift)`` (a Taylor shift)."""
    c = np.asarray(coefficients, dtype=float)
    d = c.shape[-1] - 1
    out = np.zeros_like(c)
    for j in range(d + 1):
        for k in range(j, d + 1):
            out[..., j] += comb(k, j) * c[..., k] * shift ** (k - j)
    return out


def at_least_two_pieces(trajectory: Trajectory) -> Trajectory:
    """``trajectory`` itself, or for one piece the same curve as two halves."""
    if trajectory.pieces > 1:
        return trajectory
    half = float(trajectory.durations[0]) / 2.0
    first = trajectory.coefficients[0]
    return Trajectory(
        np.array([half, half]),
        np.stack([first, shifted(first, half)]),
        trajectory.start_time,
    )


def piece_rows(trajectory: Trajectory, robot: int, altitude: float) -> FloatArray:
    """Rows (P, 33) of robot ``robot``: duration, x^0..x^7, y^0..y^7, z^0..z^7, yaw^0..yaw^7;
    z is the plan's own in 3D, else the constant ``altitude``."""
    if not 0 <= robot < trajectory.n:
        raise InvalidInputError("robot", f"must be in 0..{trajectory.n - 1}, got {robot}")
    c = trajectory.padded_coefficients(MAX_DEGREE)[:, robot]  # (P, D, 8)
    p = trajectory.pieces
    if trajectory.dim == 3:
        z = c[:, 2]
    else:
        z = np.zeros((p, MAX_DEGREE + 1))
        z[:, 0] = altitude
    yaw = np.zeros((p, MAX_DEGREE + 1))
    return np.column_stack([trajectory.durations, c[:, 0], c[:, 1], z, yaw])


def vertical_row(xy: FloatArray, z0: float, z1: float, options: ExportOptions) -> FloatArray:
    """One row (33,): hover above ``xy`` (2,) while z goes from ``z0`` to ``z1`` m."""
    duration = vertical_duration(z1 - z0, options.vertical_speed, options.vertical_accel)
    row = np.zeros(1 + 4 * (MAX_DEGREE + 1))
    k = MAX_DEGREE + 1
    row[0] = duration
    row[1], row[1 + k] = xy
    row[1 + 2 * k : 1 + 2 * k + 6] = quintic(z0, z1 - z0, duration)
    return row


def robot_rows(trajectory: Trajectory, robot: int, options: ExportOptions) -> FloatArray:
    """Rows (P', 33) of one robot: the take-off, the plan's pieces, the landing (as asked),
    absolute, or relative to the first row's starting point. A 3D ``trajectory`` is the whole
    motion already (:func:`api.export.vertical.spatial_motion`)."""
    rows = piece_rows(trajectory, robot, options.altitude)
    if trajectory.dim == 2:
        ends = trajectory.evaluate(trajectory.times[[0, -1]])[:, robot, :2]  # (2, 2)
        if options.takeoff is not None:
            climb = vertical_row(ends[0], options.takeoff, options.altitude, options)
            rows = np.vstack([climb, rows])
        if options.land:
            descent = vertical_row(ends[1], options.altitude, bottom_of_landing(options), options)
            rows = np.vstack([rows, descent])
    if options.relative:
        k = MAX_DEGREE + 1
        first = rows[0, [1, 1 + k, 1 + 2 * k]].copy()  # every row's x^0, y^0, z^0 minus these
        rows[:, [1, 1 + k, 1 + 2 * k]] -= first
    return rows


def crazyswarm_csv(trajectory: Trajectory, robot: int, altitude: float = 1.0) -> str:
    """The ``uav_trajectory`` CSV text of one robot (header, then one row per piece); numbers
    in ``repr`` precision, so the file holds the coefficients exactly."""
    return _csv(piece_rows(trajectory, robot, altitude))


def _csv(rows: FloatArray) -> str:
    lines = [HEADER] + [",".join(repr(float(v)) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def piece_count(trajectory: Trajectory, options: ExportOptions) -> int:
    """Pieces (rows) per robot in the files."""
    extra = int(options.takeoff is not None) + int(options.land)
    return at_least_two_pieces(trajectory).pieces + extra


def crazyswarm_files(
    trajectory: Trajectory, options: ExportOptions | None = None
) -> dict[str, str]:
    """One CSV per robot, ``robot_000.csv`` ... in robot (start) order; at least two rows each
    (see the module docstring)."""
    opts = options or ExportOptions()
    flyable = at_least_two_pieces(trajectory)
    if flyable.dim == 3:
        flyable = spatial_motion(flyable, opts)
    return {file_name(i, flyable.n): _csv(robot_rows(flyable, i, opts)) for i in range(flyable.n)}


register_format(
    "crazyswarm",
    "one uav_trajectory CSV per robot (robot_000.csv, ...)",
    ("robot_*.csv",),
    vertical=True,
    pieces=piece_count,
    piece_limit=CRAZYFLIE_MAX_PIECES,
)(crazyswarm_files)


def piece_count_warning(
    trajectory: Trajectory, limit: int = CRAZYFLIE_MAX_PIECES, options: ExportOptions | None = None
) -> str | None:
    """Why the files will not fit a Crazyflie, or None: every robot has the trajectory's pieces
    (all robots share the breakpoints), plus a take-off and a landing when asked."""
    pieces = piece_count(trajectory, options or ExportOptions())
    if pieces <= limit:
        return None
    return (
        f"every robot's trajectory has {pieces} pieces, more than the {limit} a Crazyflie's "
        f"trajectory memory holds ({TRAJECTORY_MEMORY_BYTES} bytes, {POLY4D_BYTES} per poly4d "
        f"piece); pass max_pieces (--max-pieces {limit}) to refit within the limit"
    )
