"""The largest answer: how many sampled robot positions (rows x robots) one answer may carry,
checked before anything is sampled, in every entry point (service, CLI, batch, jobs).

``FORMATION_MAX_ANSWER_POSITIONS`` [1,000,000, about 40 MB of JSON] bounds a smooth plan's
resampled ``waypoints`` (an explicit ``output.sample_dt`` finer than the bound allows is a 422
naming the field and the smallest step allowed; the sampling rule's own halving stops at the
bound) and ``/export``'s ``samples.csv`` (a ``dt`` past it is a 413 naming the size and the
limit, and the smallest ``dt`` allowed).
"""

from __future__ import annotations

import math
import os

from api.pipeline.errors import LimitExceededError
from planner.errors import InvalidInputError
from planner.smooth import Trajectory
from planner.smooth.sampling import sample_positions

ENV = "FORMATION_MAX_ANSWER_POSITIONS"
DEFAULT_MAX_ANSWER_POSITIONS = 1_000_000


def max_answer_positions() -> int:
    """The configured bound (the environment's, else the default); at least 1,000."""
    raw = os.environ.get(ENV, "").strip()
    try:
        value = int(raw) if raw else DEFAULT_MAX_ANSWER_POSITIONS
    except ValueError:
        value = DEFAULT_MAX_ANSWER_POSITIONS
    return max(1000, value)


def sampled_positions(trajectory: Trajectory, step: float) -> int:
    """Positions :meth:`Trajectory.sample_times` at ``step`` gives: (rows) x robots."""
    return sample_positions(trajectory, step)


def grid_positions(trajectory: Trajectory, dt: float) -> int:
    """Positions a fixed grid every ``dt`` s (``samples.csv``) gives: (rows) x robots."""
    rows = math.floor(trajectory.makespan / dt * (1.0 + 1e-12)) + 2
    return rows * trajectory.n


def smallest_step(trajectory: Trajectory, limit: int, grid: bool = False) -> float:
    """The smallest step (s, rounded up to 3 significant digits) whose samples stay within
    ``limit`` positions."""
    count = grid_positions if grid else sampled_positions
    rows = max(1, limit // max(1, trajectory.n) - 2 - (0 if grid else trajectory.pieces))
    step = max(trajectory.makespan, 1e-9) / rows
    step = _round_up(step)
    while count(trajectory, step) > limit:
        step = _round_up(step * 1.01)
    return step


def _round_up(x: float) -> float:
    exponent = math.floor(math.log10(x)) - 2
    return math.ceil(x / 10.0**exponent) * 10.0**exponent


def check_sample_dt(trajectory: Trajectory, sample_dt: float | None) -> None:
    """Raise InvalidInputError naming ``output.sample_dt`` when an explicit step would sample
    more positions than :func:`max_answer_positions` allows (the smallest step allowed said)."""
    if sample_dt is None:
        return
    limit = max_answer_positions()
    size = sampled_positions(trajectory, sample_dt)
    if size > limit:
        raise InvalidInputError(
            "output.sample_dt",
            f"{sample_dt:g} s samples {size} robot positions over this plan "
            f"({trajectory.n} robots, {trajectory.makespan:.4g} s); at most {limit} "
            f"({ENV}): the smallest step allowed is {smallest_step(trajectory, limit):g} s",
        )


def check_export_dt(trajectory: Trajectory, dt: float) -> None:
    """Raise LimitExceededError naming ``dt`` when ``samples.csv`` every ``dt`` would have more
    positions than :func:`max_answer_positions` allows (its size, the limit and the smallest
    ``dt`` allowed said)."""
    limit = max_answer_positions()
    size = grid_positions(trajectory, dt)
    if size > limit:
        raise LimitExceededError(
            "dt",
            f"samples.csv every {dt:g} s would have {size} rows of a robot's state "
            f"({trajectory.n} robots, {trajectory.makespan:.4g} s); at most {limit} ({ENV}): "
            f"the smallest dt allowed is {smallest_step(trajectory, limit, grid=True):g} s",
        )


__all__ = [
    "DEFAULT_MAX_ANSWER_POSITIONS",
    "check_export_dt",
    "check_sample_dt",
    "grid_positions",
    "max_answer_positions",
    "sampled_positions",
    "smallest_step",
]
