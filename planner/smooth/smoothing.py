"""One entry point for smooth plans: :func:`smooth_plan` picks a construction from a registry.

- ``stop`` (:func:`planner.smooth.construct.rest_to_rest_plan`): stops at every corner of the
  joint path; safe by argument (same configurations as the linear plan), C2. Always available.
- ``blend`` (:func:`planner.smooth.blend.blend_plan`): parabolic corner blends, C1, faster;
  accepted only when :func:`planner.smooth.certify_trajectory` passes it.

``auto`` builds both (blends shrunk where they come too close, see
:func:`planner.smooth.blend.certified_blend`) and returns the shorter, ``stop`` unless the blends
certify.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

from planner.certificate import Certificate
from planner.errors import InvalidInputError
from planner.problem import Plan, Problem
from planner.smooth.blend import blend_plan, certified_blend
from planner.smooth.certify import certify_trajectory
from planner.smooth.construct import QUINTIC, TimeLaw, rest_to_rest_plan
from planner.smooth.trajectory import Trajectory

Method = Literal["auto", "stop", "blend"]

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
    """A smooth trajectory through ``plan``'s motion (times (K+1,), positions (K+1, N, 2)).

    ``plan`` should be certified: then ``stop`` is safe by construction. ``blend`` is returned
    as built (certify it); ``auto`` certifies blends itself (before ``deadline``, a
    ``time.monotonic()`` instant; past it :class:`planner.errors.TimeLimitError`) and keeps them
    only if they certify and are shorter than ``stop``."""
    if method != "auto":
        if method not in CONSTRUCTIONS:
            raise InvalidInputError("method", f"unknown smoothing {method!r}")
        return CONSTRUCTIONS[method](problem, plan, law)
    return _auto(problem, plan, law, deadline)[0]


def _auto(
    problem: Problem, plan: Plan, law: TimeLaw, deadline: float | None
) -> tuple[Trajectory, Certificate | None]:
    """``auto``'s choice: the certified blends with their certificate if they are shorter,
    else the rest-to-rest plan (safe by construction, not certified here: None)."""
    stop = rest_to_rest_plan(problem, plan, law)
    blended = certified_blend(problem, plan, deadline)
    if blended is not None and blended[0].makespan < stop.makespan:
        return blended
    return stop, None


def smooth_certified(
    problem: Problem, plan: Plan, law: TimeLaw = QUINTIC, deadline: float | None = None
) -> tuple[Trajectory, Certificate]:
    """:func:`smooth_plan` ``auto`` and the trajectory's certificate
    (:func:`planner.smooth.certify_trajectory`), computed once: blends come certified from
    their search, the rest-to-rest plan is certified here."""
    trajectory, cert = _auto(problem, plan, law, deadline)
    if cert is None:
        cert = certify_trajectory(problem, trajectory, deadline)
    return trajectory, cert
