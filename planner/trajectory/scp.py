"""Sequential convex programming in 2D (Augugliaro, Schoellig and D'Andrea, 2012).

A discretised double integrator: waypoints at K uniform steps over a horizon T, at rest at the
starts and goals, speed and acceleration inside polygons inscribed in the limit discs, separation
and obstacle constraints linearised around the last iterate with the same separating line at both
ends of every segment (continuous-time safe by construction; see
:mod:`planner.trajectory._scpqp`). One sparse QP per iteration (OSQP through qpsolvers,
warm-started). The horizon starts at the makespan lower bound times a factor and grows until a
plan is certified, so the makespan is close to what the limits allow.

The initial guess is either the straight synchronised lines or a "vortex" that turns every robot
the same way about the common centre (the good guess for swaps through the centre); the one with
fewer collisions per unit of extra path length is searched first, the other too when it would
start from a shorter horizon than the first certified, and the shorter plan wins.

Once an iterate certifies, every QP also keeps the tracker's error (the tracking margin,
:mod:`planner.tracking_margin`), and a certified plan is accepted only when that bound proves the
tracked robots 2R apart (docs/model.md section 7.4); failing that within a few longer horizons,
the first certified plan is answered with why.

A rotationally symmetric problem without obstacles is first planned over one robot per orbit from
a roundabout guess (:mod:`planner.trajectory.symscp`); the full SCP runs only if that fails.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.bounds import makespan_lower_bound, path_length_lower_bound, rest_to_rest_time
from planner.certificate import certify
from planner.errors import TimeLimitError
from planner.problem import Plan, PlanResult, Problem, Status
from planner.tracking_margin import check_tracking, tracking_error
from planner.trajectory._common import (
    failed,
    finished,
    out_of_time,
    precheck,
)
from planner.trajectory._scploop import Check, iterate
from planner.trajectory._scpqp import QpOutcome, QpSettings, close_pairs, solve_subproblem
from planner.trajectory._symqp import room_allows
from planner.trajectory.altitude import altitude_guess
from planner.trajectory.guesses import straight_guess, vortex_guess
from planner.trajectory.options import PlanOptions
from planner.trajectory.registry import register
from planner.trajectory.symmetry import Symmetry, rotational_symmetry
from planner.trajectory.symscp import plan_symmetric

log = logging.getLogger(__name__)

METHOD = "scp"


@dataclass(frozen=True)
class ScpSettings:
    """Horizon search and iteration limits."""

    steps: int = 24  # K, segments of the plan
    steps_with_obstacles: int = 32
    first_factor: float = 1.08  # first horizon = first_factor * makespan lower bound
    growth: float = 1.12  # horizon growth after a failed horizon
    max_factor: float = 6.0
    iterations_per_horizon: int = 6
    descents: int = 1
    # OSQP's tolerance: an iterate is only the next QP's linearisation point and the certificate
    # judges it (docs/model.md section 6.3: 1e-4 took 2,300 iterations on one QP at n = 100).
    qp: QpSettings = QpSettings(eps=1e-3)


#: Horizons tried past the first certified one for a plan whose tracked motion the tracking
#: bound proves safe; after them the first certified plan is answered, with why not.
TRACKING_GROWTHS = 3


def _collisions(problem: Problem, x: NDArray[Any]) -> int:
    """Number of (segment, pair) closer than 2R on the waypoints ``x`` (in 3D in the ellipsoid
    metric)."""
    k, _, _, d = close_pairs(problem.robot.metric(x), 2.0 * problem.robot.radius)
    return int(k.size)


def _guesses(
    problem: Problem, deadline: float | None
) -> tuple[tuple[str, Callable[[Problem, int], NDArray[Any]]], ...]:
    """The initial guesses by name: straight and vortex, and in 3D the altitude guess too
    (crossing streams pass above and below each other, lifted over prisms with a top,
    :mod:`planner.trajectory.altitude`; it watches ``deadline`` and raises TimeLimitError)."""
    planar = (("straight", straight_guess), ("vortex", vortex_guess))
    if problem.dim == 2:
        return planar

    def altitude(p: Problem, k_steps: int) -> NDArray[Any]:
        return altitude_guess(p, k_steps, deadline)

    return (*planar, ("altitude", altitude))


def ranked_guesses(
    problem: Problem, k_steps: int, deadline: float | None = None
) -> list[tuple[str, NDArray[Any]]]:
    """The initial guesses, lower score first: colliding pair-segments plus N times the
    relative extra path length."""
    lb = max(path_length_lower_bound(problem.starts, problem.goals), 1e-12)
    scored: list[tuple[float, str, NDArray[Any]]] = []
    for name, fn in _guesses(problem, deadline):
        x = fn(problem, k_steps)
        length = float(np.linalg.norm(np.diff(x, axis=0), axis=2).sum())
        score = _collisions(problem, x) + problem.n * (length / lb - 1.0)
        log.debug("scp guess %s: score %.2f", name, score)
        scored.append((score, name, x))
    scored.sort(key=lambda item: item[0])
    return [(name, x) for _, name, x in scored]


def choose_guess(problem: Problem, k_steps: int) -> tuple[str, NDArray[Any]]:
    """The initial guess with the lower score (:func:`ranked_guesses`)."""
    return ranked_guesses(problem, k_steps)[0]


def _attempt(
    problem: Problem,
    options: PlanOptions,
    settings: ScpSettings,
    x: NDArray[Any],
    horizon: float,
    log_state: dict[str, object],
) -> tuple[Plan | None, NDArray[Any]]:
    """SCP iterations on every robot at one horizon (s) from ``x``; see :func:`iterate`."""

    # The tracking margins join once an iterate certifies, and stay: margins measured on an
    # iterate that still collides are the error of a plan nobody flies, and asking them from
    # the first (colliding) guess on led a tunnel's robots into a plan that never certified.
    # The check of a certified iterate keeps its tracking error for the step that follows.
    margins = {"on": False}
    last: dict[str, Any] = {}

    def step(x_prev: NDArray[Any], t: float, left: float) -> QpOutcome:
        plan = Plan(np.linspace(0.0, t, x_prev.shape[0]), x_prev)
        known = last.get("x") is x_prev and last.get("horizon") == t
        if not margins["on"]:
            # Only certified iterates are checked; the attempt's own start is certified here.
            margins["on"] = known or (x_prev is x and certify(problem, plan, options.deadline).ok)
        tracked = None
        if margins["on"]:
            tracked = last["tracked"] if known else tracking_error(plan, problem.robot.radius)
        return solve_subproblem(problem, x_prev, t, settings.qp, left, tracked)

    return iterate(
        problem,
        options,
        step,
        _same,
        x,
        horizon,
        settings.iterations_per_horizon,
        log_state,
        check=tracking_check(problem, last),
    )


def tracking_check(problem: Problem, last: dict[str, Any] | None = None) -> Check:
    """The check of a certified plan that the tracker's error bound keeps its robots apart
    (:func:`planner.tracking_margin.check_tracking`): None, or why not. ``last``, if given,
    keeps the plan's positions (``x``), makespan (``horizon``) and tracking error
    (``tracked``)."""

    def check(plan: Plan) -> str | None:
        tracked = tracking_error(plan, problem.robot.radius)
        if last is not None:
            last.update(x=plan.positions, horizon=float(plan.times[-1]), tracked=tracked)
        return check_tracking(problem, plan, tracked).reason

    return check


def tracking_details(problem: Problem, plan: Plan, note: str | None = None) -> dict[str, object]:
    """What a linear plan's result says of its tracking margin (``PlanResult.extra``): the
    largest bound on a near pair's relative tracking error (m), the tracked separation bound
    (m), and, when the bound does not prove the tracked motion safe, why not."""
    found = check_tracking(problem, plan)
    out: dict[str, object] = {
        "tracking_margin": found.margin,
        "tracked_separation_bound": found.min_separation,
    }
    reason = found.reason or note
    if reason is not None:
        out["tracking_unproven"] = reason
    return out


def _same(x: NDArray[Any]) -> NDArray[Any]:
    return x


def run_scp(
    problem: Problem,
    options: PlanOptions,
    settings: ScpSettings,
    x0: NDArray[Any] | None,
    method: str,
) -> PlanResult:
    """Horizon search around the SCP loop (:func:`search`); ``x0`` (K+1, N, 2) overrides the
    initial guess.

    Without ``x0`` the search starts from the better-scored guess; if the horizon it certifies
    is longer than the one the other guess would start from, the other guess is searched too,
    up to that horizon, in the time left, and the shorter plan is answered (a plan whose
    tracked motion the tracking bound proves safe before one it does not).
    """
    started = time.perf_counter()
    if x0 is not None:
        return search(problem, options, settings, x0, "given", method)
    k_steps = settings.steps_with_obstacles if problem.obstacles else settings.steps
    ranked = ranked_guesses(problem, k_steps, options.deadline)
    name, x = ranked[0]
    result = search(problem, options, settings, x, name, method)
    if result.status is not Status.OK or result.plan is None:
        return result
    found = float(result.extra.get("horizon_factor", settings.max_factor))
    spent = time.perf_counter() - started
    for other, x_other in ranked[1:]:
        t_lb = _lower_bound(problem)
        if _start_factor(problem, settings, x_other, t_lb) * settings.growth > found:
            continue
        if options.remaining() < 2.0 * spent:
            break
        capped = replace(settings, max_factor=found / settings.growth)
        alt = search(
            problem, _alternative_options(problem, options, spent), capped, x_other, other, method
        )
        if alt.status is Status.OK and alt.plan is not None and _better(alt, result):
            result = alt
    spent = time.perf_counter() - started
    return replace(result, solver=replace(result.solver, solve_time_s=spent))


def _alternative_options(problem: Problem, options: PlanOptions, spent: float) -> PlanOptions:
    """The options another guess is searched with after the first took ``spent`` s: in 3D at
    most twice that (its QPs are larger, and a search from a poor guess would otherwise take
    the time the answer's own checks need); in the plane the same options."""
    if problem.dim == 2:
        return options
    return replace(options, deadline=time.monotonic() + min(options.remaining(), 2.0 * spent))


def _better(a: PlanResult, b: PlanResult) -> bool:
    """Whether ok result ``a`` beats ``b``: proven tracked-safe first, then shorter."""
    assert a.plan is not None and b.plan is not None
    proven_a, proven_b = "tracking_unproven" not in a.extra, "tracking_unproven" not in b.extra
    if proven_a != proven_b:
        return proven_a
    return a.plan.makespan < b.plan.makespan


def _lower_bound(problem: Problem) -> float:
    v, a = problem.robot.max_speed, problem.robot.max_accel
    return max(makespan_lower_bound(problem.starts, problem.goals, v, a), 1e-3)


def _start_factor(problem: Problem, settings: ScpSettings, x: NDArray[Any], t_lb: float) -> float:
    """The first horizon (over the lower bound ``t_lb``) searched from guess ``x``: the larger of
    ``first_factor`` and what the guess itself needs at the limits."""
    v, a = problem.robot.max_speed, problem.robot.max_accel
    guess_len = float(np.linalg.norm(np.diff(x, axis=0), axis=2).sum(axis=0).max())
    guess_time = float(rest_to_rest_time(guess_len, v, a)) / settings.qp.limit_margin
    return max(settings.first_factor, 1.02 * guess_time / t_lb)


def search(
    problem: Problem,
    options: PlanOptions,
    settings: ScpSettings,
    x: NDArray[Any],
    guess_name: str,
    method: str,
) -> PlanResult:
    """Horizon search around the SCP loop from the guess ``x`` (K+1, N, 2).

    Upward: from the larger of ``first_factor`` times the makespan lower bound and the time the
    guess itself needs, grow the horizon until a plan is certified and the tracking bound
    proves its tracked motion safe (for :data:`TRACKING_GROWTHS` horizons past the first
    certified one; then that one is answered, with why). Downward: from the plan, try shorter
    horizons while they keep passing (at most ``descents`` times).
    """
    started = time.perf_counter()
    pre = precheck(problem, method, started)
    if pre is not None:
        return pre
    t_lb = _lower_bound(problem)
    factor = _start_factor(problem, settings, x, t_lb)
    state: dict[str, object] = {"iterations": 0}
    best: Plan | None = None
    fallback: Plan | None = None
    fallback_factor = factor
    try:
        while best is None and factor <= settings.max_factor:
            plan, x = _attempt(problem, options, settings, x, factor * t_lb, state)
            if plan is not None:
                best = plan
                break
            certified = state.get("certified")
            if fallback is None and isinstance(certified, Plan):
                fallback, fallback_factor = certified, factor
            if fallback is not None and factor >= fallback_factor * settings.growth ** (
                TRACKING_GROWTHS - 0.5
            ):
                break
            factor *= settings.growth
        if best is None and fallback is None:
            return failed(
                Status.NOT_CERTIFIED,
                method,
                f"no certified plan up to {settings.max_factor:g} x the makespan lower bound "
                f"(last OSQP status {state.get('status')!r}; last check: {state.get('reason')})",
                started,
                int(state["iterations"]),  # type: ignore[call-overload]
                solver_status=str(state.get("status")),
            )
        x_best = best.positions if best is not None else x
        for _ in range(settings.descents if best is not None else 0):
            lower = max(factor / settings.growth, settings.first_factor)
            if lower >= factor * 0.995 or options.remaining() < 0.5 * (
                time.perf_counter() - started
            ):
                break
            plan, _x = _attempt(problem, options, settings, x_best, lower * t_lb, state)
            if plan is None:
                break
            best, x_best, factor = plan, plan.positions, lower
    except TimeLimitError:
        if best is None and fallback is None:
            return out_of_time(
                options,
                method,
                started,
                f"searching the horizon (reached {factor * t_lb:.3g} s, "
                f"{factor:.2f} x the lower bound)",
            )
    note = None
    if best is None:
        # Certified, but the tracking bound proved no plan safe within the horizons tried: the
        # first certified plan, with why (the integrator still judges it).
        assert fallback is not None
        best, factor, note = fallback, fallback_factor, str(state.get("check"))
    return finished(
        best,
        method,
        started,
        int(state["iterations"]),  # type: ignore[call-overload]
        guess=guess_name,
        horizon_factor=factor,
        **tracking_details(problem, best, note),
    )


def run_symmetric_scp(
    problem: Problem, options: PlanOptions, settings: ScpSettings, sym: Symmetry
) -> PlanResult:
    """SCP over the representatives of ``sym`` from a roundabout (:mod:`symscp`)."""
    started = time.perf_counter()
    pre = precheck(problem, METHOD, started)
    if pre is not None:
        return pre
    state: dict[str, object] = {"iterations": 0}
    try:
        got = plan_symmetric(
            problem,
            options,
            sym,
            settings.steps,
            settings.qp,
            settings.iterations_per_horizon,
            settings.max_factor,
            state,
        )
    except TimeLimitError:
        return out_of_time(options, METHOD, started, "searching the symmetric horizon")
    iterations = int(state["iterations"])  # type: ignore[call-overload]
    if got is None:
        return failed(
            Status.NOT_CERTIFIED,
            METHOD,
            f"no certified symmetric plan up to {settings.max_factor:g} x the makespan lower "
            f"bound (last check: {state.get('reason')})",
            started,
            iterations,
        )
    return finished(got[0], METHOD, started, iterations, **got[1])


@register(
    METHOD,
    cost_rank=50,
    description="sequential convex programming (OSQP), horizon search",
)
def plan_scp(problem: Problem, options: PlanOptions) -> PlanResult:
    """SCP with the default settings; see the module docstring. A rotationally symmetric problem
    is first planned over its representatives, and in full only if that fails."""
    settings = ScpSettings()
    # In 3D the turn is about the vertical, and a room's box is kept by rows a turn keeps
    # (:func:`planner.trajectory._symqp.room_reach`), where the starts and goals allow them.
    sym = rotational_symmetry(problem)
    if sym is not None and not room_allows(
        problem, sym, settings.qp.box_inset * problem.robot.radius
    ):
        sym = None
    if sym is not None:
        result = run_symmetric_scp(problem, options, settings, sym)
        log.debug("scp: symmetric attempt %s (%s)", result.status.value, result.reason)
        if result.status is Status.OK or options.remaining() <= 0:
            return result
    return run_scp(problem, options, settings, None, METHOD)
