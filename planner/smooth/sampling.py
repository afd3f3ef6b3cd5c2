"""The sampling rule of a smooth plan: waypoints through its trajectory that certify as a linear
plan (docs/model.md section 6), the step between them halved until they do.

The smooth plan's answer carries these waypoints next to the trajectory, so a client that only
reads waypoints still holds a plan that is certified as it stands (``certificate.linear``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from planner.certificate import Certificate, certify
from planner.problem import Plan, Problem
from planner.smooth.trajectory import Trajectory

#: Default largest step (s) between waypoints sampled from a smooth plan; halved (up to
#: SAMPLE_HALVINGS times) until the samples certify as a linear plan.
DEFAULT_SAMPLE_DT = 0.05
SAMPLE_HALVINGS = 8
#: Robot positions (rows times robots) the default step aims at, at most: past it the default
#: step grows (a 1,000-robot, 90 s plan at 0.05 s would be 3.6 million numbers, 70 MB of JSON).
DEFAULT_SAMPLE_POSITIONS = 100_000


def default_sample_dt(trajectory: Trajectory) -> float:
    """:data:`DEFAULT_SAMPLE_DT` (s), or coarser so that about :data:`DEFAULT_SAMPLE_POSITIONS`
    positions are sampled (breakpoints come on top, and halving still refines the step)."""
    rows = DEFAULT_SAMPLE_POSITIONS / max(1, trajectory.n)
    return max(DEFAULT_SAMPLE_DT, trajectory.makespan / max(1.0, rows))


def sample_positions(trajectory: Trajectory, step: float) -> int:
    """Robot positions (rows x robots) :meth:`Trajectory.sample_times` at ``step`` samples."""
    return (int(np.ceil(trajectory.durations / step).sum()) + 1) * trajectory.n


def sample_waypoints(
    problem: Problem,
    trajectory: Trajectory,
    max_step: float | None = None,
    deadline: float | None = None,
    max_positions: int | None = None,
) -> tuple[Plan, Certificate, float]:
    """Waypoints ``(K+1, N, D)`` m through ``trajectory`` at every breakpoint and at most
    ``max_step`` s apart (default :func:`default_sample_dt`), the step halved until they certify
    as a linear plan.

    Rest-to-rest pieces certify at any step (their chords stay on the linear plan's own joint
    path); blends cut corners, and a chord of a piece with |a| <= a_max strays at most
    ``a_max dt**2 / 8`` from it, so they certify once that is inside the blends' margin.
    Halving stops before the samples would pass ``max_positions`` (rows x robots), so the
    answer stays bounded. Returns the plan, its certificate (not ok if no step certified) and
    the step used (s)."""
    step = default_sample_dt(trajectory) if max_step is None else float(max_step)
    for attempt in range(SAMPLE_HALVINGS + 1):
        waypoints = _pinned(problem, trajectory.sample(trajectory.sample_times(step)))
        cert = certify(problem, waypoints, deadline)
        if cert.ok or attempt == SAMPLE_HALVINGS:
            break
        if max_positions is not None and sample_positions(trajectory, step / 2.0) > max_positions:
            break
        step /= 2.0
    return waypoints, cert, step


def _pinned(problem: Problem, waypoints: Plan) -> Plan:
    """``waypoints`` whose first and last rows are the starts and goals to the bit (the curve
    ends there to round-off; the contract says ``waypoints[-1]`` equals ``goals``)."""
    positions = np.array(waypoints.positions, dtype=float)
    positions[0] = problem.starts
    positions[-1] = problem.goals
    return replace(waypoints, positions=positions)
