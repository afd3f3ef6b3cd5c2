"""The ``formation`` planner: method 1's own path, the pattern moving as a whole through
``(phi, s_x, s_y)``.

Each phase of a :class:`~planner.pattern_path.MacroscopicPath` is run rest to rest under a
trapezoidal law in its parameter ``u``, with the rate and acceleration of ``u`` chosen from the
largest robot speed factor ``|dp/du|`` and curvature ``|d2p/du2|`` so that every robot keeps its
limits; the certificate has the last word and the law is slowed if it objects. The path comes
with the problem (``Problem.pattern``, set for a macroscopic target with the keep assignment) and
ignores obstacles, so the planner applies only to such problems without obstacles. Refinement
retimes its waypoints (:func:`planner.trajectory.refine.retime_result`).
"""

from __future__ import annotations

import time

import numpy as np

from planner.certificate import certify
from planner.errors import InvalidInputError
from planner.pattern_path import MacroscopicPath
from planner.problem import Plan, PlanResult, Problem, SolverInfo, Status
from planner.trajectory._common import finished, out_of_time, single_segment
from planner.trajectory.options import PlanOptions
from planner.trajectory.profile import trapezoid_samples
from planner.trajectory.registry import register

METHOD = "formation"

SAMPLES_PER_PHASE = 64
SAFETY = 0.9


def _time_phase(
    path: MacroscopicPath, phase: int, v_max: float, a_max: float, slow: float
) -> tuple[np.ndarray, np.ndarray] | None:
    u = np.linspace(0.0, 1.0, SAMPLES_PER_PHASE + 1)
    pts = path.sample_phase(phase, u)
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=2)
    if float(steps.max()) <= 1e-12:
        return None  # nothing moves in this phase
    du = 1.0 / SAMPLES_PER_PHASE
    speed_factor = float(steps.max()) / du
    curv = np.linalg.norm(np.diff(pts, n=2, axis=0), axis=2) / du**2
    curvature = float(curv.max()) if curv.size else 0.0
    rate = SAFETY * slow * v_max / speed_factor
    if curvature > 0:
        rate = min(rate, np.sqrt(0.5 * SAFETY * slow * a_max / curvature))
    accel = 0.5 * SAFETY * slow * a_max / speed_factor
    t, s = trapezoid_samples(1.0, rate, accel, SAMPLES_PER_PHASE + 1)
    return t, path.sample_phase(phase, s)


def time_pattern_path(
    path: MacroscopicPath,
    problem: Problem,
    options: PlanOptions | None = None,
    attempts: int = 6,
) -> PlanResult:
    """A certified plan that follows ``path`` exactly at its waypoints, or why there is none;
    TIME_LIMIT once ``options.remaining()`` runs out (no deadline without ``options``)."""
    start = time.perf_counter()
    lim = problem.robot
    slow = 1.0
    cert = None
    plan = None
    for attempt in range(1, attempts + 1):
        if options is not None and options.remaining() <= 0:
            return out_of_time(options, METHOD, start, "timing method 1's path")
        times_parts: list[np.ndarray] = []
        pos_parts: list[np.ndarray] = []
        t0 = 0.0
        for phase in range(path.phases):
            timed = _time_phase(path, phase, lim.max_speed, lim.max_accel, slow)
            if timed is None:
                continue
            t, p = timed
            skip = 1 if times_parts else 0
            times_parts.append(t[skip:] + t0)
            pos_parts.append(p[skip:])
            t0 += float(t[-1])
        if not times_parts:
            # Nothing moves along the path: staying put follows it.
            return finished(single_segment(problem), METHOD, start, attempt)
        positions = np.concatenate(pos_parts)
        positions[0] = problem.starts
        positions[-1] = problem.goals
        plan = Plan(np.concatenate(times_parts), positions)
        cert = certify(problem, plan)
        if cert.ok:
            return PlanResult(
                Status.OK,
                plan,
                SolverInfo(METHOD, attempt, time.perf_counter() - start),
                certificate=cert,
            )
        if not any("speed" in v or "acceleration" in v for v in cert.violations):
            break
        slow *= 0.7
    assert cert is not None
    return PlanResult(
        Status.NOT_CERTIFIED,
        plan,
        SolverInfo(METHOD, attempts, time.perf_counter() - start),
        reason="the pattern's own path is not safe: " + "; ".join(cert.violations),
        certificate=cert,
    )


def why_not_formation(problem: Problem) -> str | None:
    """None if the problem carries method 1's path and no obstacles, else why not."""
    if problem.pattern is None:
        return (
            "'formation' follows method 1's own path: it needs a macroscopic target, "
            "the keep assignment and no obstacles"
        )
    if problem.obstacles:
        return (
            "'formation' follows method 1's own path, which ignores obstacles: remove the "
            "obstacles or choose auto or a planner that avoids them"
        )
    return None


@register(
    METHOD,
    cost_rank=10,
    description="method 1's own path: the pattern moves as a whole",
    why_not=why_not_formation,
)
def plan_formation(problem: Problem, options: PlanOptions) -> PlanResult:
    """Time ``problem.pattern``; see the module docstring."""
    if problem.pattern is None:
        raise InvalidInputError("planner.method", why_not_formation(problem) or "")
    return time_pattern_path(problem.pattern, problem, options)
