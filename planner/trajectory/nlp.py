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
from planner.errors import SolverError
from planner.problem import Plan, PlanResult, Problem, Status
from planner.trajectory._common import failed, finished, out_of_time, precheck
from planner.trajectory._scpqp import QpSettings, close_pairs, obstacle_halfplanes, solve_subproblem
from planner.trajectory.base import PlanOptions, register
from planner.trajectory.scp import choose_guess

log = logging.getLogger(__name__)

METHOD = "nlp"
STEPS = 20
#: Largest swarm the NLP is tried on (the pair constraints grow with N^2).
MAX_ROBOTS = 30
LIMIT_MARGIN = 0.99
SEP_MARGIN = 1.02
POLISH_STEPS = 4


def _solve_ipopt(
    problem: Problem, x0: NDArray[Any], t0: float, time_limit: float
) -> tuple[NDArray[Any], float, str]:
    """Minimum-time NLP from guess ``x0`` (K+1, N, 2) and horizon ``t0`` (s).

    Returns (waypoints (K+1, N, 2), makespan (s), IPOPT return status).
    """
    k_steps, n = x0.shape[0] - 1, x0.shape[1]
    r = problem.robot.radius
    v = problem.robot.max_speed * LIMIT_MARGIN
    a = problem.robot.max_accel * LIMIT_MARGIN
    opti = ca.Opti()
    X = [opti.variable(n, 2) for _ in range(k_steps + 1)]
    T = opti.variable()
    dt = T / k_steps
    opti.subject_to(X[0] == problem.starts)
    opti.subject_to(X[-1] == problem.goals)
    opti.subject_to(T >= 1e-3)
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
    kp, ip, jp, _ = close_pairs(x0, 4.0 * 2.0 * r)
    seen: set[tuple[int, int]] = set()
    for i, j in zip(ip.tolist(), jp.tolist(), strict=True):
        seen.add((i, j))
    for i, j in sorted(seen):
        for k in range(1, k_steps):
            d = X[k][i, :] - X[k][j, :]
            opti.subject_to(ca.sumsqr(d) >= (2.0 * r * SEP_MARGIN) ** 2)
    for piece in (p for o in problem.obstacles for p in o.convex_parts):  # convex pieces
        a_pts = x0[:-1].reshape(-1, 2)
        b_pts = x0[1:].reshape(-1, 2)
        nrm, c, dist = obstacle_halfplanes(a_pts, b_pts, piece)
        for idx in np.flatnonzero(dist < 4.0 * r):
            k, i = divmod(int(idx), n)
            for kk in (k, k + 1):
                if 0 < kk < k_steps:
                    lhs = ca.mtimes(X[kk][i, :], ca.DM(nrm[idx]))
                    opti.subject_to(lhs >= float(c[idx]) + r * SEP_MARGIN)
    opti.minimize(T + 1e-3 * smooth / (r * r))
    for k in range(k_steps + 1):
        opti.set_initial(X[k], x0[k])
    opti.set_initial(T, t0)
    opti.solver(
        "ipopt",
        {"print_time": False},
        {"print_level": 0, "sb": "yes", "max_cpu_time": max(time_limit, 0.1), "max_iter": 500},
    )
    try:
        sol = opti.solve()
        status = str(sol.stats().get("return_status", "Solve_Succeeded"))
        x = np.stack([np.asarray(sol.value(X[k])).reshape(n, 2) for k in range(k_steps + 1)])
        return x, float(sol.value(T)), status
    except RuntimeError:
        status = str(opti.stats().get("return_status", "unknown"))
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
    guess_name, x0 = choose_guess(problem, STEPS)
    guess_len = float(np.linalg.norm(np.diff(x0, axis=0), axis=2).sum(axis=0).max())
    t0 = max(1.1 * t_lb, 1.05 * float(rest_to_rest_time(guess_len, v, a)))
    left = options.remaining()
    if left <= 0:
        return out_of_time(options, METHOD, started, "setting up the NLP")
    try:
        x, horizon, status = _solve_ipopt(problem, x0, t0, 0.7 * left)
    except SolverError as exc:
        if "CpuTime" in exc.solver_status:
            return out_of_time(options, METHOD, started, "IPOPT was solving")
        return failed(
            Status.SOLVER_ERROR, METHOD, str(exc), started, solver_status=exc.solver_status
        )
    log.debug("nlp: IPOPT %s, T = %.3f (lower bound %.3f)", status, horizon, t_lb)
    settings = QpSettings()
    iterations = 1
    reason = "not refined"
    for scale in (1.0, 1.03, 1.08):
        xi = x
        for _ in range(POLISH_STEPS):
            left = options.remaining()
            if left <= 0:
                return out_of_time(options, METHOD, started, "refining the IPOPT solution")
            try:
                out = solve_subproblem(problem, xi, horizon * scale, settings, left)
            except SolverError as exc:
                reason = str(exc)
                break
            iterations += 1
            xi = out.x
            plan = Plan(times=np.linspace(0.0, horizon * scale, STEPS + 1), positions=xi)
            cert = certify(problem, plan)
            if cert.ok:
                return finished(
                    plan,
                    METHOD,
                    started,
                    iterations,
                    ipopt_status=status,
                    guess=guess_name,
                    horizon_factor=horizon * scale / t_lb,
                )
            reason = "; ".join(cert.violations)
    return failed(
        Status.NOT_CERTIFIED,
        METHOD,
        f"IPOPT answered ({status}) but the continuous-time refinement did not certify: {reason}",
        started,
        iterations,
        solver_status=status,
    )
