"""Crazyswarm's ``uav_trajectory`` CSV: one file per robot, one row per piece.

The layout is what ``uav_trajectory.Trajectory.loadcsv`` reads (USC-ACTLab/crazyswarm,
``ros_ws/src/crazyswarm/scripts/uav_trajectory.py``: ``np.loadtxt(filename, delimiter=",",
skiprows=1, ...)``, then per row ``Polynomial4D(row[0], row[1:9], row[9:17], row[17:25],
row[25:33])``): a header row, then per piece its duration and the ascending monomial
coefficients of x, y, z and yaw in the piece's local time, eight each. The plan is planar, so z
is the constant ``altitude`` (z^0, the rest 0) and yaw is 0.

Older copies of ``loadcsv`` call ``np.loadtxt`` without ``ndmin=2``, so a file of one row loads
as a flat array and fails; a one-piece trajectory is therefore written as two pieces (the same
polynomial re-expanded about its midpoint, the same curve).

The onboard limit: the Crazyflie firmware keeps uploaded trajectories in
``TRAJECTORY_MEMORY_SIZE 4096`` bytes ("4k allows us to store 31 poly4d pieces",
bitcraze/crazyflie-firmware ``src/modules/src/crtp_commander_high_level.c``), and a piece is a
``struct poly4d { float p[4][PP_SIZE]; float duration; }`` with ``PP_SIZE = 8``
(``src/modules/interface/pptraj.h``): 4 * 8 * 4 + 4 = 132 bytes, so 4096 // 132 = 31 pieces.
"""

from __future__ import annotations

from math import comb

import numpy as np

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
    """Rows (P, 33) of robot ``robot``: duration, x^0..x^7, y^0..y^7, z^0..z^7, yaw^0..yaw^7."""
    if not 0 <= robot < trajectory.n:
        raise InvalidInputError("robot", f"must be in 0..{trajectory.n - 1}, got {robot}")
    c = trajectory.padded_coefficients(MAX_DEGREE)[:, robot]  # (P, 2, 8)
    p = trajectory.pieces
    z = np.zeros((p, MAX_DEGREE + 1))
    z[:, 0] = altitude
    yaw = np.zeros((p, MAX_DEGREE + 1))
    return np.column_stack([trajectory.durations, c[:, 0], c[:, 1], z, yaw])


def crazyswarm_csv(trajectory: Trajectory, robot: int, altitude: float = 1.0) -> str:
    """The ``uav_trajectory`` CSV text of one robot (header, then one row per piece); numbers
    in ``repr`` precision, so the file holds the coefficients exactly."""
    rows = piece_rows(trajectory, robot, altitude)
    lines = [HEADER] + [",".join(repr(float(v)) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def crazyswarm_files(trajectory: Trajectory, altitude: float = 1.0) -> dict[str, str]:
    """One CSV per robot, ``robot_000.csv`` ... in robot (start) order; at least two rows each
    (see the module docstring)."""
    flyable = at_least_two_pieces(trajectory)
    return {file_name(i, flyable.n): crazyswarm_csv(flyable, i, altitude) for i in range(flyable.n)}


def piece_count_warning(trajectory: Trajectory, limit: int = CRAZYFLIE_MAX_PIECES) -> str | None:
    """Why the files will not fit a Crazyflie, or None: every robot has the trajectory's pieces
    (all robots share the breakpoints)."""
    pieces = at_least_two_pieces(trajectory).pieces
    if pieces <= limit:
        return None
    return (
        f"every robot's trajectory has {pieces} pieces, more than the {limit} a Crazyflie's "
        f"trajectory memory holds ({TRAJECTORY_MEMORY_BYTES} bytes, {POLY4D_BYTES} per poly4d "
        f"piece); pass max_pieces (--max-pieces {limit}) to refit within the limit"
    )
