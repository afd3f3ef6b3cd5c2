"""A nonlinear program with the exact constraints and the makespan as a decision variable
(CasADi Opti with IPOPT).

Waypoints (K+1, N, 2) at K uniform steps of ``T / K``, T free: minimise T plus a small smoothness
term, subject to rest at the starts and goals, ``|v| <= v_max`` and ``|a| <= a_max`` exactly as
the certificate measures them (docs/model.md section 6), and ``|p_i - p_j|^2 >= (2R)^2`` at every
waypoint for pairs that come close in the initial guess (straight lines or the SCP vortex).
Obstacles enter as the separating lines of the initial guess (linear, both segment ends).

Sampled pair constraints are not continuous-time safe, so IPOPT's answer is then refined by the
SCP subproblem (:mod:`planner.trajectory._scpqp`), which imposes one separating line per pair and
segment at both segment ends; the certificate decides.

In 3D (the SCP subproblem is planar) the pair constraints are in the ellipsoid metric and hold
between waypoints too: on a segment a pair's scaled offset moves on a chord of length at most
``L = 2 g v dt`` (g = ``max(1, R / H)``), and ``|a + u (b - a)|^2 = (1 - u) |a|^2 + u |b|^2 -
u (1 - u) |b - a|^2 >= min(|a|^2, |b|^2) - L^2 / 4``, so every inner waypoint keeps ``|d|^2 >=
(2R)^2 + (g v dt)^2`` (the segments at the starts and goals, where robots leave and reach rest,
are left to the certificate). Pairs the guess keeps apart are not constrained: where one comes
close in IPOPT's answer, IPOPT solves again from the guess with it constrained too. The guess
flies conflicting lines above and below each other, or turns the swarm about its centre,
whichever collides less (:mod:`planner.trajectory.altitude`); IPOPT's answer goes to the
certificate as it is.

The deadline is wall-clock time: IPOPT gets ``max_wall_time`` (and ``max_cpu_time``, the same) from
the time left once the problem is built, plus an iteration callback that stops it at the deadline,
since CasADi builds its derivatives before IPOPT's own clock starts. The NLP is not started when
less time is left than building it took (CasADi's part takes about as long again).
"""

from __future__ import annotations

import logging
import time
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from planner.bounds import makespan_lower_bound, rest_to_rest_time
from planner.certificate import certify
from planner.errors import SolverError, TimeLimitError
from planner.problem import Plan, PlanResult, Problem, Status
from planner.tracking_margin import tracking_error
from planner.trajectory._common import failed, finished, out_of_time, precheck
from planner.trajectory._scpqp import QpSettings, close_pairs, obstacle_halfplanes, solve_subproblem
from planner.trajectory.altitude import spatial_guess
from planner.trajectory.options import PlanOptions
from planner.trajectory.registry import register
from planner.trajectory.scp import choose_guess, tracking_check, tracking_details

log = logging.getLogger(__name__)

METHOD = "nlp"
STEPS = 20
#: Largest swarm the NLP is tried on (the pair constraints grow with N^2).
MAX_ROBOTS = 30
LIMIT_MARGIN = 0.99
SEP_MARGIN = 1.02
POLISH_STEPS = 4
#: IPOPT's return statuses that mean it ran out of time (``User_Requested_Stop``: our callback).
OUT_OF_TIME = ("Maximum_WallTime_Exceeded", "Maximum_CpuTime_Exceeded", "User_Requested_Stop")
#: 3D: statuses whose last iterate is still worth certifying (IPOPT creeping along a degenerate
#: optimum, a floor or a ceiling of the workspace, feasible all the while; or stopped at its share
#: of the time), and IPOPT's iterations there (its iterate is feasible long before).
LAST_ITERATE = ("Maximum_Iterations_Exceeded",)
#: The workspace's box as the NLP sees it: this many R inside, past IPOPT's tolerance.
BOX_INSET = 1e-2
SPATIAL_MAX_ITER = 200


class _StopAtDeadline(ca.Callback):
    """IPOPT iteration callback: asks IPOPT to stop once ``deadline`` (monotonic) has passed."""

    def __init__(self, deadline: float, nx: int, ng: int, np_: int) -> None:
        ca.Callback.__init__(self)
        self.deadline = deadline
        self.sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "p": np_, "lam_p": np_}
        self.construct("stop_at_deadline", {})

    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> Any:
        name = str(ca.nlpsol_out(i))
        if name == "f":
            return ca.Sparsity.scalar()
        return ca.Sparsity.dense(self.sizes[name], 1)

    def eval(self, arg: Any) -> list[int]:
        return [1 if time.monotonic() > self.deadline else 0]


def _solve_ipopt(
    problem: Problem,
    x0: NDArray[Any],
    t0: float,
    deadline: float,
    also: frozenset[tuple[int, int]] = frozenset(),
) -> tuple[NDArray[Any], float, str]:
    """Minimum-time NLP from guess ``x0`` (K+1, N, 2) and horizon ``t0`` (s), stopped at
    ``deadline`` (a ``time.monotonic()`` instant) with TimeLimitError.

    Returns (waypoints (K+1, N, D), makespan (s), IPOPT return status). ``also``: pairs (i, j)
    constrained besides those that come close in the guess.
    """
    building = time.monotonic()
    k_steps, n, dim = x0.shape[0] - 1, x0.shape[1], x0.shape[2]
    r = problem.robot.radius
    v = problem.robot.max_speed * LIMIT_MARGIN
    a = problem.robot.max_accel * LIMIT_MARGIN
    opti = ca.Opti()
    X = [opti.variable(n, dim) for _ in range(k_steps + 1)]
    T = opti.variable()
    dt = T / k_steps
    opti.subject_to(X[0] == problem.starts)
    opti.subject_to(X[-1] == problem.goals)
    opti.subject_to(T >= 1e-3)
    if problem.workspace is not None:  # the box of centres, at every inner waypoint
        inset = BOX_INSET * r  # IPOPT meets bounds to its tolerance: a little inside them
        box = (problem.workspace.lo + inset, problem.workspace.hi - inset)
        lo, hi = (ca.DM(np.tile(b, (n, 1))) for b in box)
        for k in range(1, k_steps):
            opti.subject_to(opti.bounded(lo, X[k], hi))
    for k in range(k_steps):
        d = X[k + 1] - X[k]
        opti.subject_to(ca.sum2(d**2) <= (v * dt) ** 2)
    smooth: Any = 0
    for k in range(k_steps + 1):
        if k == 0:
            acc = 2 * (X[1] - X[0])
        elif k == k_steps:
            acc = 2 * (X[k - 1] - X[k])
        else:
            acc = X[k + 1] - 2 * X[k] + X[k - 1]
        opti.subject_to(ca.sum2(acc**2) <= (a * dt * dt) ** 2)
        smooth = smooth + ca.sumsqr(acc)
    _, ip, jp, _ = close_pairs(problem.robot.metric(x0), 4.0 * 2.0 * r)
    pairs = sorted(set(zip(ip.tolist(), jp.tolist(), strict=True)) | also)
    if pairs:
        # One constraint block per waypoint: Opti's cost is per call, not per row.
        first = [i for i, _ in pairs]
        second = [j for _, j in pairs]
        for k in range(1, k_steps):
            if time.monotonic() > deadline:
                raise TimeLimitError("building the NLP")
            d = X[k][first, :] - X[k][second, :]
            if dim == 2:
                opti.subject_to(ca.sum2(d**2) >= (2.0 * r * SEP_MARGIN) ** 2)
            else:  # the ellipsoid metric, with the chord's dip between waypoints on top
                d = ca.mtimes(d, ca.DM(np.diag(problem.robot.metric(np.ones(dim)))))
                dip = problem.robot.error_gain(dim) * v * dt
                opti.subject_to(ca.sum2(d**2) >= (2.0 * r * SEP_MARGIN) ** 2 + dip**2)
    for piece in (p for o in problem.obstacles for p in o.convex_parts):  # convex pieces
        if time.monotonic() > deadline:
            raise TimeLimitError("building the NLP")
        # In 3D a prism is kept off horizontally, as if it were infinitely tall (sound; flying
        # over it is left to other plans).
        a_pts = x0[:-1, :, :2].reshape(-1, 2)
        b_pts = x0[1:, :, :2].reshape(-1, 2)
        nrm, c, dist = obstacle_halfplanes(a_pts, b_pts, piece)
        lhs, rhs = [], []
        for idx in np.flatnonzero(dist < 4.0 * r):
            k, i = divmod(int(idx), n)
            for kk in (k, k + 1):
                if 0 < kk < k_steps:
                    xy = X[kk][i, :] if dim == 2 else X[kk][i, :2]
                    lhs.append(ca.mtimes(xy, ca.DM(nrm[idx])))
                    rhs.append(float(c[idx]) + r * SEP_MARGIN)
        if lhs:
            opti.subject_to(ca.vertcat(*lhs) >= ca.DM(rhs))
    opti.minimize(T + 1e-3 * smooth / (r * r))
    for k in range(k_steps + 1):
        opti.set_initial(X[k], x0[k])
    opti.set_initial(T, t0)
    now = time.monotonic()
    left = deadline - now
    if left <= now - building:
        raise TimeLimitError("building the NLP")
    stop = _StopAtDeadline(deadline, int(opti.nx), int(opti.ng), int(opti.np))
    cap = max(left, 1e-3)
    opti.solver(
        "ipopt",
        {"print_time": False, "iteration_callback": stop},
        {
            "print_level": 0,
            "sb": "yes",
            "max_wall_time": cap,
            "max_cpu_time": cap,
            "max_iter": 500 if dim == 2 else SPATIAL_MAX_ITER,
        },
    )
    try:
        sol = opti.solve()
        status = str(sol.stats().get("return_status", "Solve_Succeeded"))
        x = np.stack([np.asarray(sol.value(X[k])).reshape(n, dim) for k in range(k_steps + 1)])
        return x, float(sol.value(T)), status
    except RuntimeError:
        status = str(opti.stats().get("return_status", "unknown"))
        if dim != 2 and status in LAST_ITERATE + OUT_OF_TIME:
            # No polish follows in 3D: the last iterate goes to the certificate as it is.
            x = np.stack(
                [np.asarray(opti.debug.value(X[k])).reshape(n, dim) for k in range(k_steps + 1)]
            )
            return x, float(opti.debug.value(T)), status
        if status in OUT_OF_TIME:
            raise TimeLimitError("IPOPT was solving") from None
        raise SolverError("ipopt", status, f"IPOPT stopped with status {status!r}") from None


@register(METHOD, cost_rank=60, description="minimum-time NLP (CasADi/IPOPT), refined by SCP lines")
def plan_nlp(problem: Problem, options: PlanOptions) -> PlanResult:
    """See the module docstring."""
    started = time.perf_counter()
    pre = precheck(problem, METHOD, started)
    if pre is not None:
        return pre
    if problem.n > MAX_ROBOTS:
        return failed(
            Status.NOT_CERTIFIED,
            METHOD,
            f"the NLP is limited to {MAX_ROBOTS} robots (got {problem.n}); use scp",
            started,
        )
    v, a = problem.robot.max_speed, problem.robot.max_accel
    t_lb = max(makespan_lower_bound(problem.starts, problem.goals, v, a), 1e-3)
    if problem.dim == 2:
        guess_name, x0 = choose_guess(problem, STEPS)
    else:
        guess_name, x0 = spatial_guess(problem, STEPS)
    guess_len = float(np.linalg.norm(np.diff(x0, axis=0), axis=2).sum(axis=0).max())
    t0 = max(1.1 * t_lb, 1.05 * float(rest_to_rest_time(guess_len, v, a)))
    left = options.remaining()
    if left <= 0:
        return out_of_time(options, METHOD, started, "setting up the NLP")
    if problem.dim != 2:
        return _spatial(problem, options, x0, t0, guess_name, started, t_lb)
    # IPOPT gets 70% of what is left, the SCP refinement the rest.
    try:
        x, horizon, status = _solve_ipopt(problem, x0, t0, time.monotonic() + 0.7 * left)
    except TimeLimitError as exc:
        return out_of_time(options, METHOD, started, str(exc))
    except SolverError as exc:
        return failed(
            Status.SOLVER_ERROR, METHOD, str(exc), started, solver_status=exc.solver_status
        )
    log.debug("nlp: IPOPT %s, T = %.3f (lower bound %.3f)", status, horizon, t_lb)
    settings = QpSettings()
    iterations = 1
    reason = "not refined"
    check = tracking_check(problem)
    # A certified plan whose tracked motion the tracking bound does not prove safe: answered
    # (with why) only if no refinement gives one that it does.
    fallback: tuple[Plan, float, str] | None = None

    def answer(plan: Plan, scale: float, iterations: int, why: str | None = None) -> PlanResult:
        """The refined ``plan`` at ``scale`` times IPOPT's horizon (``why`` the tracking bound
        does not prove it, if it does not)."""
        return finished(
            plan,
            METHOD,
            started,
            iterations,
            ipopt_status=status,
            guess=guess_name,
            horizon_factor=horizon * scale / t_lb,
            **tracking_details(problem, plan, why),
        )

    for scale in (1.0, 1.03, 1.08):
        xi = x
        for _ in range(POLISH_STEPS):
            left = options.remaining()
            if left <= 0:
                break
            times = np.linspace(0.0, horizon * scale, STEPS + 1)
            tracked = tracking_error(Plan(times, xi), problem.robot.radius)
            try:
                out = solve_subproblem(problem, xi, horizon * scale, settings, left, tracked)
            except SolverError as exc:
                reason = str(exc)
                break
            iterations += 1
            xi = out.x
            plan = Plan(times=times, positions=xi)
            try:
                cert = certify(problem, plan, options.deadline)
            except TimeLimitError:
                break
            if cert.ok:
                why = check(plan)
                if why is None:
                    return answer(plan, scale, iterations)
                if fallback is None:
                    fallback = (plan, scale, why)
                reason = why
            else:
                reason = "; ".join(cert.violations)
        if options.remaining() <= 0:
            break
    if fallback is not None:
        plan, scale, why = fallback
        return answer(plan, scale, iterations, why)
    if options.remaining() <= 0:
        return out_of_time(options, METHOD, started, "refining the IPOPT solution")
    return failed(
        Status.NOT_CERTIFIED,
        METHOD,
        f"IPOPT answered ({status}) but the continuous-time refinement did not certify: {reason}",
        started,
        iterations,
        solver_status=status,
    )


#: 3D: IPOPT solves from the guess at most this many times, each time also constraining the pairs
#: that came within 8R in the last answer; each solve gets this share of the time left.
SPATIAL_ROUNDS = 3
SPATIAL_SHARE = 0.6


def _spatial(
    problem: Problem,
    options: PlanOptions,
    x0: NDArray[Any],
    t0: float,
    guess: str,
    started: float,
    t_lb: float,
) -> PlanResult:
    """The 3D NLP (see the module docstring): IPOPT's answer certified as it is, at its horizon
    or a little slower (the geometry, and so every separation, is the same); where a pair the
    guess kept apart came close, solved again from the guess with that pair constrained too."""
    r = problem.robot.radius
    also: frozenset[tuple[int, int]] = frozenset()
    status, reason = "not solved", "not certified"
    for rounds in range(1, SPATIAL_ROUNDS + 1):
        left = options.remaining()
        if left <= 0:
            return out_of_time(options, METHOD, started, "solving the NLP again")
        try:
            until = time.monotonic() + (left if rounds == SPATIAL_ROUNDS else SPATIAL_SHARE * left)
            x, horizon, status = _solve_ipopt(problem, x0, t0, until, also)
        except TimeLimitError as exc:
            return out_of_time(options, METHOD, started, str(exc))
        except SolverError as exc:
            return failed(Status.SOLVER_ERROR, METHOD, str(exc), started, rounds, exc.solver_status)
        log.debug("nlp 3D round %d: IPOPT %s, T = %.3f", rounds, status, horizon)
        for scale in (1.0, 1.03, 1.08):
            plan = Plan(times=np.linspace(0.0, horizon * scale, STEPS + 1), positions=x)
            cert = certify(problem, plan, options.deadline)
            if cert.ok:
                return finished(
                    plan,
                    METHOD,
                    started,
                    rounds,
                    ipopt_status=status,
                    guess=guess,
                    horizon_factor=horizon * scale / t_lb,
                )
            reason = "; ".join(cert.violations)
        _, ip, jp, _ = close_pairs(problem.robot.metric(x), 8.0 * r)
        near = also | set(zip(ip.tolist(), jp.tolist(), strict=True))
        if near == also:
            break
        also = frozenset(near)
    return failed(
        Status.NOT_CERTIFIED,
        METHOD,
        f"IPOPT answered ({status}) but its 3D plan did not certify: {reason}",
        started,
        rounds,
        solver_status=status,
    )
