"""From a certified linear plan to a smooth one that is safe by construction (the baseline).

Every robot keeps its polyline, but the joint motion is retimed: on each straight stretch of the
plan's *joint* path (the configuration of all N robots, a point of R^{DN}, moves on a straight
line), all robots follow one rest-to-rest time law ``s(u)``, u = tau / T, from 0 to 1:

    p_i(tau) = a_i + s(tau / T) (b_i - a_i).

Why it is safe: at every instant the configuration is one the linear plan itself passes through
(the same point of its joint path, reached at a different time), so every pair distance and every
obstacle clearance along the curve is one the linear certificate already measured; only speed
and acceleration change. On a stretch, speed is ``s'(u) |b_i - a_i| / T`` and acceleration
``s''(u) |b_i - a_i| / T**2``, so the stretch lasts

    T = max(peak_rate * L / v_max, sqrt(peak_accel * L / a_max)),   L = max_i |b_i - a_i|,

which meets both limits for the worst robot, with equality at the binding one. The law has
s' = s'' = 0 at both ends, so velocity and acceleration are zero at every joint: the curve is C2
(the septic law also C3). Consecutive segments merge into one stretch when their joint
displacements point the same way in R^{DN} (every robot's displacement is the same positive
multiple of its previous one): a straight-line plan sampled at any number of times becomes one
piece. A segment on which nobody moves is a pure wait and disappears.

The cost is a stop at every corner of the joint path. :func:`planner.smooth.certify_trajectory`
has the last word, as always.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner._types import FloatArray
from planner.errors import InvalidInputError
from planner.problem import Plan, Problem
from planner.smooth.trajectory import Trajectory

#: Relative tolerance for "the same direction in R^{DN}" (round-off of a sampled straight line).
MERGE_TOL = 1e-9


@dataclass(frozen=True)
class TimeLaw:
    """A rest-to-rest law s(u) on [0, 1], s(0) = 0, s(1) = 1, monotone.

    ``coefficients`` ascending in u; ``peak_rate`` = max s', ``peak_accel`` = max |s''|."""

    name: str
    coefficients: tuple[float, ...]
    peak_rate: float
    peak_accel: float

    @property
    def degree(self) -> int:
        return len(self.coefficients) - 1

    def duration(self, length: float, max_speed: float, max_accel: float) -> float:
        """Shortest T (s) covering ``length`` (m) within both limits."""
        return max(
            self.peak_rate * length / max_speed, math.sqrt(self.peak_accel * length / max_accel)
        )


#: 10u^3 - 15u^4 + 6u^5: s', s'' zero at the ends; s' peaks 15/8 at 1/2, |s''| 10/sqrt(3)
#: at 1/2 -+ 1/(2 sqrt 3). Its Bézier control values are (0, 0, 0, 1, 1, 1).
QUINTIC = TimeLaw("quintic", (0.0, 0.0, 0.0, 10.0, -15.0, 6.0), 15.0 / 8.0, 10.0 / math.sqrt(3.0))
#: 35u^4 - 84u^5 + 70u^6 - 20u^7 ("smootherstep"): s', s'', s''' zero at the ends; s' peaks
#: 35/16, |s''| 84/(5 sqrt 5) at 1/2 -+ 1/sqrt(20). Bézier control values (0,0,0,0,1,1,1,1).
SEPTIC = TimeLaw(
    "septic",
    (0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0),
    35.0 / 16.0,
    84.0 / (5.0 * math.sqrt(5.0)),
)

LAWS = {law.name: law for law in (QUINTIC, SEPTIC)}


def straight_stretches(plan: Plan, tol: float = MERGE_TOL) -> list[tuple[int, int]]:
    """Waypoint index pairs (a, b), a < b, whose segments a..b-1 form one straight stretch of
    the joint path in R^{DN}; pure waits are left out. Empty when nobody ever moves."""
    steps = np.diff(plan.positions, axis=0).reshape(plan.positions.shape[0] - 1, -1)
    norms = np.linalg.norm(steps, axis=1)
    scale = max(1.0, float(np.abs(plan.positions).max()))
    moving = norms > tol * scale
    out: list[tuple[int, int]] = []
    direction: FloatArray | None = None
    for k in np.flatnonzero(moving):
        u = steps[k] / norms[k]
        if direction is not None and float(np.linalg.norm(u - direction)) <= tol:
            out[-1] = (out[-1][0], int(k) + 1)
            continue
        out.append((int(k), int(k) + 1))
        direction = u
    return out


def rest_to_rest_plan(problem: Problem, plan: Plan, law: TimeLaw = QUINTIC) -> Trajectory:
    """A C2 trajectory along ``plan``'s joint path (see the module docstring), one piece of
    degree ``law.degree`` per straight stretch.

    ``plan`` has times (K+1,) and positions (K+1, N, D) for ``problem``'s N robots; it should be
    certified (then the result is safe by construction). If nobody moves, one still piece of the
    plan's duration."""
    n = problem.n
    dim = problem.dim
    if plan.positions.shape[1:] != (n, dim):
        raise InvalidInputError(
            "plan", f"plan has {plan.positions.shape[1]} robots, problem has {n}"
        )
    lim = problem.robot
    pos = plan.positions
    law_c = np.asarray(law.coefficients)
    stretches = straight_stretches(plan)
    if not stretches:
        coeffs = np.zeros((1, n, dim, law.degree + 1))
        coeffs[0, :, :, 0] = pos[0]
        return Trajectory(np.array([plan.makespan]), coeffs, float(plan.times[0]))
    durations = np.empty(len(stretches))
    coeffs = np.zeros((len(stretches), n, dim, law.degree + 1))
    # Stretch p runs from ends[p] to ends[p+1]: waits (moves below MERGE_TOL) are dropped, so
    # each stretch starts exactly where the last one ended, and the first at the starts.
    ends = [pos[0]] + [pos[b] for _, b in stretches[:-1]] + [pos[-1]]
    for p in range(len(stretches)):
        start = ends[p]
        delta = ends[p + 1] - start
        length = float(np.linalg.norm(delta, axis=1).max())
        t = law.duration(length, lim.max_speed, lim.max_accel)
        durations[p] = t
        coeffs[p, :, :, 0] = start
        k = np.arange(1, law.degree + 1)
        coeffs[p, :, :, 1:] = delta[:, :, None] * (law_c[1:] / t**k)
    return Trajectory(durations, coeffs, float(plan.times[0]))
