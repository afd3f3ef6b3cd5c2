"""SCP iterations at one horizon, shared by the full and the symmetric SCP planners.

Each iteration solves one convex subproblem around the last iterate (``step``), turns the iterate
into every robot's waypoints (``lift``: the identity for the full problem, the turned copies for a
symmetric one) and asks the certificate, after an optional cheaper ``screen`` that a certified
plan always passes; the first certified plan ends the loop.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.certificate import certify
from planner.errors import SolverError, TimeLimitError
from planner.problem import Plan, Problem
from planner.trajectory._scpqp import QpOutcome
from planner.trajectory.options import PlanOptions

log = logging.getLogger(__name__)

#: ``step(x, horizon, seconds_left)``: one convex subproblem around the iterate ``x``.
Step = Callable[[NDArray[Any], float, float], QpOutcome]
#: ``lift(x)``: every robot's waypoints (K+1, N, 2) from an iterate.
Lift = Callable[[NDArray[Any]], NDArray[Any]]
#: ``screen(positions)``: a cheap necessary test before the certificate (False: not certified).
Screen = Callable[[NDArray[Any]], bool]
#: ``check(plan)``: a certified plan's further test (None: passed, else why not).
Check = Callable[[Plan], str | None]


def iterate(
    problem: Problem,
    options: PlanOptions,
    step: Step,
    lift: Lift,
    x: NDArray[Any],
    horizon: float,
    iterations: int,
    log_state: dict[str, object],
    screen: Screen | None = None,
    check: Check | None = None,
) -> tuple[Plan | None, NDArray[Any]]:
    """Up to ``iterations`` SCP steps at one horizon (s) from ``x``; (certified plan or None,
    last iterate).

    With ``check``, a certified plan is returned only if it also passes ``check``; the first
    certified plan that does not is kept in ``log_state["certified"]`` (and why not in
    ``log_state["check"]``), for the caller to fall back on.

    Stops early when the largest slack stops shrinking. Raises TimeLimitError at the deadline.
    """
    k_steps = x.shape[0] - 1
    best_slack = np.inf
    stall = 0
    for _ in range(iterations):
        left = options.remaining()
        if left <= 0:
            raise TimeLimitError
        try:
            out = step(x, horizon, left)
        except SolverError as exc:
            log.debug("scp: %s at horizon %.3f", exc, horizon)
            log_state["status"] = exc.solver_status
            log_state["reason"] = str(exc)
            return None, x
        log_state["iterations"] = int(log_state.get("iterations", 0)) + 1  # type: ignore[call-overload]
        log_state["status"] = out.status
        x = out.x
        plan = Plan(times=np.linspace(0.0, horizon, k_steps + 1), positions=lift(x))
        passed = screen is None or screen(plan.positions)
        cert = certify(problem, plan) if passed else None
        log.debug(
            "scp T=%.3f slack=%.2e pair rows=%d obstacle rows=%d osqp=%s (%d it) ok=%s",
            horizon,
            out.max_slack,
            out.pair_rows,
            out.obstacle_rows,
            out.status,
            out.iterations,
            cert is not None and cert.ok,
        )
        if cert is not None and cert.ok:
            why = check(plan) if check is not None else None
            if why is None:
                return plan, x
            log.debug("scp T=%.3f certified, but %s", horizon, why)
            log_state.setdefault("certified", plan)
            log_state.setdefault("check", why)
            log_state["reason"] = why
        else:
            log_state["reason"] = (
                "; ".join(cert.violations) if cert else "robots come closer than 2R"
            )
        if out.max_slack < 0.7 * best_slack:
            best_slack = out.max_slack
            stall = 0
        else:
            stall += 1
            if stall >= 2:
                break
    return None, x
