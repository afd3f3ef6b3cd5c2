"""One entry point for smooth plans: :func:`smooth_plan` picks a construction from a registry.

- ``stop`` (:func:`planner.smooth.construct.rest_to_rest_plan`): stops at every corner of the
  joint path; safe by argument (same configurations as the linear plan), C2. Always available.
- ``blend`` (:func:`planner.smooth.blend.blend_plan`): parabolic corner blends, C1, faster;
  accepted only when :func:`planner.smooth.certify_trajectory` passes it.

- ``optimise`` (:func:`planner.smooth.optimise.optimise_curve`): the flown curve optimised
  directly, C2 and of degree 5, warm-started from the linear plan; certified by its search.

``auto`` builds ``stop`` and ``blend`` (blends shrunk where they come too close, see
:func:`planner.smooth.blend.certified_blend`) and keeps the shorter, ``stop`` unless the blends
certify. Then, given a deadline (the pipeline always gives one; without it ``auto`` is the
deterministic choice of the two constructions), unless the problem has method 1's own path
(``Problem.pattern``: its plan keeps the pattern's shape, which only ``stop`` and ``blend``
follow), if that curve is more than ``OPTIMISE_GAIN`` times the linear plan's makespan, or more than
``OPTIMISE_BOUND_GAIN`` times the makespan lower bound, or has more than ``OPTIMISE_PIECES`` pieces,
it runs the optimiser on ``OPTIMISE_SHARE`` of the time left and keeps its curve if it certifies and
is shorter (or, against a construction of too many pieces, no longer). ``optimise`` alone runs it
until the deadline, or ``OPTIMISE_BUDGET_S`` without one.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Literal

from planner.bounds import makespan_lower_bound
from planner.certificate import Certificate
from planner.errors import InfeasibleError, InvalidInputError
from planner.problem import Plan, Problem
from planner.smooth.blend import blend_plan, certified_blend
from planner.smooth.certify import certify_trajectory
from planner.smooth.construct import QUINTIC, TimeLaw, rest_to_rest_plan
from planner.smooth.optimise import optimise_curve
from planner.smooth.trajectory import Trajectory

log = logging.getLogger(__name__)

Method = Literal["auto", "stop", "blend", "optimise"]

#: ``auto`` optimises the curve only when its construction is longer than this times the linear
#: plan's makespan (within 3 % the optimiser rarely does better: ten robots exchanging places,
#: blends 4 % over the NLP's plan, get a curve 1 % shorter than the blends) ...
OPTIMISE_GAIN = 1.03
#: ... or longer than this times the makespan lower bound (the linear plan itself is long) ...
OPTIMISE_BOUND_GAIN = 1.3
#: ... or has more pieces than a Crazyflie holds (``CRAZYFLIE_MAX_PIECES`` of the export); the
#: optimiser's curves never have more (``CurveSettings.max_pieces``).
OPTIMISE_PIECES = 31
#: The share of the time left before the deadline ``auto`` lets the optimiser use (the rest is
#: for sampling, certifying and tracking the curve), and ``optimise``'s budget without one.
OPTIMISE_SHARE = 0.6
OPTIMISE_BUDGET_S = 5.0
#: What is left after the optimiser is at least this many times what the constructions took,
#: and the optimiser is not started with less than OPTIMISE_MIN_S s (one QP, at least).
OPTIMISE_RESERVE = 4.0
OPTIMISE_MIN_S = 0.5

CONSTRUCTIONS: dict[str, Callable[[Problem, Plan, TimeLaw], Trajectory]] = {
    "stop": lambda problem, plan, law: rest_to_rest_plan(problem, plan, law),
    "blend": lambda problem, plan, law: blend_plan(problem, plan),
}


def smooth_plan(
    problem: Problem,
    plan: Plan,
    method: Method = "auto",
    law: TimeLaw = QUINTIC,
    deadline: float | None = None,
) -> Trajectory:
    """A smooth trajectory through ``plan``'s motion (times (K+1,), positions (K+1, N, D)).

    ``plan`` should be certified: then ``stop`` is safe by construction. ``blend`` is returned
    as built (certify it); ``auto`` certifies blends itself (before ``deadline``, a
    ``time.monotonic()`` instant; past it :class:`planner.errors.TimeLimitError`) and keeps them
    only if they certify and are shorter than ``stop``."""
    if method == "optimise":
        limit = time.monotonic() + OPTIMISE_BUDGET_S if deadline is None else deadline
        found = optimise_curve(problem, plan, limit)
        if found is None:
            raise InfeasibleError("smoothing", "the curve optimiser found no certified curve")
        return found.trajectory
    if method != "auto":
        if method not in CONSTRUCTIONS:
            raise InvalidInputError("method", f"unknown smoothing {method!r}")
        return CONSTRUCTIONS[method](problem, plan, law)
    return _auto(problem, plan, law, deadline)[0]


def _auto(
    problem: Problem, plan: Plan, law: TimeLaw, deadline: float | None, c2: bool = False
) -> tuple[Trajectory, Certificate | None]:
    """``auto``'s choice: the certified blends with their certificate if they are shorter,
    else the rest-to-rest plan (safe by construction, not certified here: None).

    With ``c2`` only C2 curves are candidates: the rest-to-rest plan (C2 with the quintic law:
    every robot at rest at every waypoint) and, whenever there is a deadline and time left, the
    optimiser's curve (no gate), the shorter one; the C1 blends are never built."""
    started = time.monotonic()
    stop = rest_to_rest_plan(problem, plan, law)
    blended = None if c2 else certified_blend(problem, plan, deadline)
    built = time.monotonic() - started
    best: tuple[Trajectory, Certificate | None] = (stop, None)
    if blended is not None and blended[0].makespan < stop.makespan:
        best = blended
    if (
        deadline is None
        or problem.pattern is not None
        or not (c2 or _worth_optimising(problem, plan, best[0]))
    ):
        return best
    until = _optimise_deadline(deadline, built)
    if until is None:
        return best
    found = optimise_curve(problem, plan, until, longest=best[0].makespan)
    # Against a construction of too many pieces, an optimised curve no longer than it is better.
    if found is not None and (
        found.trajectory.makespan < best[0].makespan
        or (best[0].pieces > OPTIMISE_PIECES and found.trajectory.makespan <= best[0].makespan)
    ):
        log.debug(
            "auto: optimised curve %.3f s over %.3f s (%d solves, %.2f s)",
            found.trajectory.makespan,
            best[0].makespan,
            found.solves,
            found.solve_time_s,
        )
        return found.trajectory, found.certificate
    return best


def _worth_optimising(problem: Problem, plan: Plan, curve: Trajectory) -> bool:
    """``auto``'s gate (the module docstring): the construction ``curve`` is long against the
    linear ``plan`` or the makespan lower bound, or has too many pieces."""
    lim = problem.robot
    lower = float(makespan_lower_bound(problem.starts, problem.goals, lim.max_speed, lim.max_accel))
    return (
        curve.makespan > OPTIMISE_GAIN * plan.makespan
        or curve.makespan > OPTIMISE_BOUND_GAIN * lower
        or curve.pieces > OPTIMISE_PIECES
    )


def _optimise_deadline(deadline: float, built: float) -> float | None:
    """The optimiser's own deadline in ``auto``: :data:`OPTIMISE_SHARE` of the time left, and
    never less than ``OPTIMISE_RESERVE`` times what building and certifying the constructions
    took (``built`` s, the measure of what sampling, certifying and tracking a curve will need)
    left after it; None when that leaves less than :data:`OPTIMISE_MIN_S`."""
    now = time.monotonic()
    left = max(0.0, deadline - now)
    span = min(OPTIMISE_SHARE * left, left - OPTIMISE_RESERVE * built)
    return now + span if span >= OPTIMISE_MIN_S else None


def smooth_certified(
    problem: Problem,
    plan: Plan,
    law: TimeLaw = QUINTIC,
    deadline: float | None = None,
    c2: bool = False,
) -> tuple[Trajectory, Certificate]:
    """:func:`smooth_plan` ``auto`` (C2 curves only with ``c2``: see :func:`_auto`) and the
    trajectory's certificate (:func:`planner.smooth.certify_trajectory`), computed once: blends
    come certified from their search, the rest-to-rest plan is certified here."""
    trajectory, cert = _auto(problem, plan, law, deadline, c2)
    if cert is None:
        cert = certify_trajectory(problem, trajectory, deadline)
    return trajectory, cert
