"""An export's take-off and landing: vertical rest-to-rest quintics in z.

A climb or a descent of ``h`` m in ``T`` s is ``z(tau) = z0 + h (10 s^3 - 15 s^4 + 6 s^5)``,
``s = tau / T``: at rest at both ends, peak speed 15/8 h/T and peak acceleration
10/sqrt(3) h/T^2, so :func:`vertical_duration` is the shortest ``T`` within both limits.

A planar plan flies at one altitude, so every robot climbs the same height and the files add one
row each (:mod:`api.export.crazyswarm`). A 3D plan starts every robot at its own z: the take-off
climbs every robot at once, vertically below its start, from the take-off height to its start's
z, and the landing descends every robot at once, vertically below its goal, from its goal's z to
the take-off height (or :data:`LAND_HEIGHT`). Both last as long as the longest climb (descent)
needs, so the robots stay in step and start and end the plan together, and
:func:`spatial_motion` makes them pieces of one trajectory, which the pipeline certifies whole.
"""

from __future__ import annotations

import numpy as np

from api.export.base import ExportOptions
from planner._types import FloatArray
from planner.smooth import Trajectory

#: Height (m) a landing descends to without a take-off height: the firmware's ``land`` ends it.
LAND_HEIGHT = 0.1
#: Degree of the climb and the descent.
QUINTIC = 5


def vertical_duration(height: float, speed: float, accel: float) -> float:
    """The shortest rest-to-rest quintic over ``height`` m within ``speed`` m/s and ``accel``
    m/s^2 (its peak speed is 15/8 h/T, its peak acceleration 10/sqrt(3) h/T^2)."""
    h = abs(height)
    return max(15.0 / 8.0 * h / speed, (10.0 / np.sqrt(3.0) * h / accel) ** 0.5)


def quintic(z0: float, h: float, duration: float) -> list[float]:
    """Ascending coefficients (6) in the local time of the rest-to-rest climb of ``h`` m from
    ``z0`` in ``duration`` s (a descent for ``h`` < 0)."""
    return [z0, 0.0, 0.0, 10 * h / duration**3, -15 * h / duration**4, 6 * h / duration**5]


def bottom_of_landing(options: ExportOptions) -> float:
    """The height a landing ends at: the take-off height, else :data:`LAND_HEIGHT`."""
    return options.takeoff if options.takeoff is not None else LAND_HEIGHT


def _vertical_piece(
    xy: FloatArray, z0: FloatArray, z1: FloatArray, options: ExportOptions
) -> tuple[float, FloatArray]:
    """The common duration and coefficients (N, 3, 6) of every robot hovering above ``xy``
    (N, 2) while its z goes from ``z0`` to ``z1`` (N,), all in the longest one's time."""
    duration = max(
        vertical_duration(float(b - a), options.vertical_speed, options.vertical_accel)
        for a, b in zip(z0, z1, strict=True)
    )
    c = np.zeros((xy.shape[0], 3, QUINTIC + 1))
    c[:, :2, 0] = xy
    for i, (a, b) in enumerate(zip(z0, z1, strict=True)):
        c[i, 2] = quintic(float(a), float(b - a), duration)
    return duration, c


def spatial_motion(trajectory: Trajectory, options: ExportOptions) -> Trajectory:
    """The 3D ``trajectory`` with the take-off before it and the landing after it (as
    ``options`` ask), one trajectory: a first piece from the take-off height below every start
    to the start, a last piece from every goal to the landing height below it. The plan's pieces
    keep their times. ``trajectory`` itself when neither is asked."""
    if options.takeoff is None and not options.land:
        return trajectory
    degree = max(trajectory.degree, QUINTIC)
    durations = [trajectory.durations]
    blocks = [trajectory.padded_coefficients(degree)]
    start_time = trajectory.start_time
    ends = trajectory.evaluate(trajectory.times[[0, -1]])  # (2, N, 3): starts, goals
    width = degree - QUINTIC
    if options.takeoff is not None:
        bottom = np.full(trajectory.n, options.takeoff)
        t, c = _vertical_piece(ends[0, :, :2], bottom, ends[0, :, 2], options)
        durations.insert(0, np.array([t]))
        blocks.insert(0, np.pad(c, ((0, 0), (0, 0), (0, width)))[None])
        start_time -= t
    if options.land:
        bottom = np.full(trajectory.n, bottom_of_landing(options))
        t, c = _vertical_piece(ends[1, :, :2], ends[1, :, 2], bottom, options)
        durations.append(np.array([t]))
        blocks.append(np.pad(c, ((0, 0), (0, 0), (0, width)))[None])
    return Trajectory(np.concatenate(durations), np.concatenate(blocks), start_time)


def vertical_time(trajectory: Trajectory, options: ExportOptions) -> float:
    """Seconds the take-off and the landing of ``options`` add to every file (0 without)."""
    if trajectory.dim == 3:
        full = spatial_motion(trajectory, options).durations
        return float(full[0] * (options.takeoff is not None) + full[-1] * options.land)
    total = 0.0
    if options.takeoff is not None:
        total += vertical_duration(
            options.altitude - options.takeoff, options.vertical_speed, options.vertical_accel
        )
    if options.land:
        total += vertical_duration(
            options.altitude - bottom_of_landing(options),
            options.vertical_speed,
            options.vertical_accel,
        )
    return total


__all__ = [
    "LAND_HEIGHT",
    "bottom_of_landing",
    "quintic",
    "spatial_motion",
    "vertical_duration",
    "vertical_time",
]
