"""A smooth plan sampled on a uniform grid: one CSV row per time and robot,
``t, robot, x, y, vx, vy, ax, ay`` (s, index, m, m/s, m/s^2), in 3D ``t, robot, x, y, z, vx, vy,
vz, ax, ay, az``, evaluated from the polynomials themselves (not finite differences)."""

from __future__ import annotations

import numpy as np

from api.export.base import ExportOptions, register_format
from planner._types import FloatArray
from planner.errors import InvalidInputError
from planner.smooth import Trajectory

COLUMNS = ("t", "robot", "x", "y", "vx", "vy", "ax", "ay")
COLUMNS_3D = ("t", "robot", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
FILE_NAME = "samples.csv"


def grid(trajectory: Trajectory, dt: float) -> FloatArray:
    """Times (M,) s: ``start + k dt`` up to the end, and the end itself."""
    if not dt > 0:
        raise InvalidInputError("dt", f"must be > 0, got {dt}")
    t0, t1 = float(trajectory.times[0]), float(trajectory.times[-1])
    steps = int(np.floor((t1 - t0) / dt * (1.0 + 1e-12)))
    t = t0 + dt * np.arange(steps + 1)
    if t1 - t[-1] > 1e-9 * max(1.0, t1):
        t = np.append(t, t1)
    return t


def sample_rows(trajectory: Trajectory, dt: float) -> FloatArray:
    """Rows (M*N, 2 + 3D) in time order, robots in start order within each time."""
    t = grid(trajectory, dt)
    n = trajectory.n
    p, v, a = trajectory.evaluate(t), trajectory.velocity(t), trajectory.acceleration(t)
    robot = np.broadcast_to(np.arange(n, dtype=float), (t.size, n))
    times = np.broadcast_to(t[:, None], (t.size, n))
    axes = range(trajectory.dim)
    cols = [times, robot] + [x[..., k] for x in (p, v, a) for k in axes]
    return np.stack([c.reshape(-1) for c in cols], axis=1)


def samples_csv(trajectory: Trajectory, dt: float) -> str:
    """The sampled CSV text (header ``t,robot,x,y,vx,vy,ax,ay``, or with z in 3D)."""
    lines = [",".join(COLUMNS if trajectory.dim == 2 else COLUMNS_3D)]
    for row in sample_rows(trajectory, dt):
        lines.append(
            ",".join([repr(float(row[0])), str(int(row[1]))] + [repr(float(v)) for v in row[2:]])
        )
    return "\n".join(lines) + "\n"


@register_format(
    "csv", "samples.csv: t, robot, x, y, vx, vy, ax, ay every dt", (FILE_NAME,), sampled=True
)
def samples_files(trajectory: Trajectory, options: ExportOptions) -> dict[str, str]:
    return {FILE_NAME: samples_csv(trajectory, options.dt)}
