"""The fine time-stepping integrator, kept as the tests' and the integrator benchmark's independent
reference for the product's exact one (:mod:`sim.integrator.exact`); it ships in no package.

It runs docs/model.md section 7's simulation check, independent of the certificate: it
integrates ``x'' = sat(a_ff + c(r - x) + kd*(v_ref - v))`` for each robot at a step much finer
than the waypoints, with the product's own position term ``c``
(:func:`sim.integrator.law.position_correction`), and measures what a real
(acceleration-limited) robot would do. It checks two things:

* the **reference** itself (the plan's piecewise-linear motion), sampled at the fine step *and* at
  every waypoint time, so that between two consecutive samples motion is exactly linear and the
  closed-form closest approach of :func:`planner.geometry.closest_approach` is exact. This is what
  catches a plan that collides only between two waypoints;
* the **tracked** trajectory, whose separation may dip slightly below the reference's because of
  tracking error.

Tolerance policy (the ``ok`` flag): the reference must keep every pair at least ``2R`` apart (up to
a relative ``1e-6`` of round-off) and every robot at least ``R`` from every obstacle; the tracked
trajectory must keep ``2R * (1 - 1e-3)`` and ``R * (1 - 1e-3)``. Speed is judged on the plan
(``max_speed * (1 + 1e-6)``); the tracked speed and the commanded acceleration are reported, and the
fraction of steps where the acceleration command was saturated is reported rather than hidden.
The plan must start at the starts and end at the goals, and every robot must be within
``arrive_tol`` of its goal after the settle window: the time to stop from the plan's largest speed
at the acceleration limit, ``v / a``, plus the loop's own settling time ``8 / sqrt(kp)``, so it
scales with the plan's limits (a plan that reaches ``v`` from rest lasts at least ``2 v / a``,
so the window adds at most half the plan's duration and the step budget stays bounded).

Given a ``deadline`` (a ``time.monotonic()`` instant) the run stops once it has passed: the report
says so (``timed_out``) and is not ok, since a check that did not finish judges nothing.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from planner._types import FloatArray
from planner.geometry import (
    closest_approach,
    point_segment_distance,
    points_in_polygon,
    segment_polygon_distance,
)
from planner.problem import Obstacle, Plan, Problem
from sim.integrator.law import plan_reference, position_correction
from sim.integrator.report import REF_TOL, TRACK_TOL, ValidationReport

logger = logging.getLogger(__name__)

#: Largest number of integration steps; ``dt`` is enlarged to respect it.
MAX_STEPS = 20_000
#: Largest number of robot-steps (robots times steps) of one run, and the fewest steps allowed.
MAX_ROBOT_STEPS = 5_000_000
MIN_STEPS = 2_000
#: Largest stable ``dt * sqrt(kp)`` of the PD loop's integration.
STABLE_STEP = 0.5
#: Steps per chunk of trajectory kept in memory while checking separation.
CHUNK = 64
#: Swarms up to this size check every pair; larger ones prune with a k-d tree per chunk.
ALL_PAIRS_MAX_N = 60


def _candidate_pairs(x: FloatArray) -> NDArray[np.intp]:
    """Pairs (P, 2) that can realise the smallest distance over samples ``x`` (L, N, 2).

    The minimum over the chunk is at most the smallest distance at its first sample, d0; a pair
    can get below d0 only if its first-sample distance is within d0 + twice the largest excursion.
    Excursions are measured relative to the swarm's mean displacement, which leaves every pair
    distance unchanged, so a swarm translating together prunes as well as one at rest.
    """
    n = x.shape[1]
    if n <= ALL_PAIRS_MAX_N:
        return np.stack(np.triu_indices(n, 1), axis=1)
    first = x[0]
    tree = cKDTree(first)
    d_nn, _ = tree.query(first, k=2)
    d0 = float(d_nn[:, 1].min())
    disp = x - first[None]
    disp -= disp.mean(axis=1, keepdims=True)
    excursion = float(np.linalg.norm(disp, axis=2).max())
    return tree.query_pairs(d0 + 2.0 * excursion + 1e-12, output_type="ndarray")


def min_pair_distance(x: FloatArray) -> tuple[float, tuple[int, int, int] | None]:
    """Smallest pair distance over samples ``x`` (L, N, 2), motion linear between samples.

    Returns (distance m, (sample index, i, j)) or (inf, None) for fewer than two robots.
    """
    if x.shape[1] < 2:
        return math.inf, None
    pairs = _candidate_pairs(x)
    if len(pairs) == 0:
        return math.inf, None
    i, j = pairs[:, 0], pairs[:, 1]
    rel = x[:, i] - x[:, j]  # (L, P, 2)
    if x.shape[0] == 1:
        d = np.linalg.norm(rel[0], axis=1)[None]
    else:
        d0 = rel[:-1].reshape(-1, 2)
        dv = (rel[1:] - rel[:-1]).reshape(-1, 2)
        d = closest_approach(d0, dv).reshape(x.shape[0] - 1, len(pairs))
    flat = int(np.argmin(d))
    k, p = divmod(flat, d.shape[1])
    return float(d[k, p]), (k, int(i[p]), int(j[p]))


def _point_polygon_distance(p: FloatArray, vertices: FloatArray) -> FloatArray:
    """Distance from points (M, 2) to a simple polygon (V, 2), convex or not; zero inside."""
    v1 = np.roll(vertices, -1, axis=0)
    d = point_segment_distance(p[:, None, :], vertices[None], v1[None]).min(axis=1)
    return np.where(points_in_polygon(p, vertices), 0.0, d)


def min_obstacle_clearance(x: FloatArray, obstacles: tuple[Obstacle, ...]) -> float:
    """Smallest robot-centre-to-obstacle distance over samples ``x`` (L, N, 2), linear between.

    Robots whose first-sample distance minus their excursion cannot beat the best bound are
    skipped, so large swarms far from the walls are cheap.
    """
    if not obstacles:
        return math.inf
    first = x[0]
    excursion = np.linalg.norm(x - first[None], axis=2).max(axis=0)  # (N,)
    best = math.inf
    for obstacle in obstacles:
        d0 = _point_polygon_distance(first, obstacle.vertices)
        bound = float((d0 + excursion).min())
        cand = np.flatnonzero(d0 - excursion <= bound)
        if x.shape[0] == 1:
            best = min(best, float(d0[cand].min()))
            continue
        a = x[:-1, cand].reshape(-1, 2)
        b = x[1:, cand].reshape(-1, 2)
        best = min(best, float(segment_polygon_distance(a, b, obstacle.vertices).min()))
    return best


def _smooth_feedforward(plan: Plan, t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Velocity (M, N, 2) and acceleration (M, N, 2) feedforward at times ``t`` (M,).

    The velocity is interpolated linearly between segment velocities placed at segment
    midpoints (rest at the first and last waypoint), so its slope at waypoint k is exactly the
    plan's discrete acceleration of docs/model.md section 6, ``(v_k - v_{k-1}) / mean duration``.
    """
    times = plan.times
    vseg = np.diff(plan.positions, axis=0) / np.diff(times)[:, None, None]  # (K, N, 2)
    knots = np.concatenate([[times[0]], 0.5 * (times[:-1] + times[1:]), [times[-1]]])
    values = np.concatenate([np.zeros_like(vseg[:1]), vseg, np.zeros_like(vseg[:1])])
    k = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 2)
    span = knots[k + 1] - knots[k]
    slope = (values[k + 1] - values[k]) / span[:, None, None]
    tau = np.clip(t - knots[k], 0.0, span)
    vel = values[k] + tau[:, None, None] * slope
    outside = (t <= times[0]) | (t >= times[-1])
    vel[outside] = 0.0
    slope[outside] = 0.0
    return vel, slope


def _sample_times(plan: Plan, dt: float, t_end: float) -> FloatArray:
    """The fine grid plus every waypoint time, so motion is linear between samples."""
    t0 = float(plan.times[0])
    steps = int(math.ceil((t_end - t0) / dt))
    grid = t0 + dt * np.arange(steps + 1)
    return np.unique(np.concatenate([grid, plan.times]))


def simulate_stepping(
    problem: Problem,
    plan: Plan,
    *,
    dt: float | None = None,
    kp: float = 25.0,
    kd: float = 10.0,
    accel_factor: float = 1.0,
    settle_time: float | None = None,
    arrive_tol: float | None = None,
    feedforward: str = "smooth",
    deadline: float | None = None,
) -> ValidationReport:
    """Track ``plan`` with one PD-controlled double integrator per robot and check the result.

    Args:
        problem: starts/goals (N, 2) m, robot radius and limits, obstacles (simple polygons).
        plan: ``times`` (K+1,) s and ``positions`` (K+1, N, 2) m, linear in between.
        dt: integration step in s; default ``min segment duration / 20``, enlarged so that the
            run takes at most :data:`MAX_STEPS` steps and :data:`MAX_ROBOT_STEPS` robot-steps.
        kp, kd: PD gains on position (1/s^2) and velocity (1/s) error; the defaults are critically
            damped with natural frequency 5 rad/s. The position reference is always the plan's
            piecewise-linear motion.
        feedforward: ``"smooth"`` (default): velocity feedforward interpolated between segment
            velocities and acceleration feedforward equal to the plan's finite-difference
            acceleration (see :func:`_smooth_feedforward`); ``"segment"``: the segment's own
            velocity and zero acceleration feedforward (velocity steps at every waypoint).
            The position term is :func:`position_correction` either way.
        accel_factor: the command is saturated at ``accel_factor * max_accel`` (norm).
        settle_time: extra simulated time after the plan ends (default: the time to stop from
            the plan's largest speed at that saturation, plus ``8 / sqrt(kp)`` s).
        arrive_tol: arrival tolerance in m (default ``0.05 * R``).
        deadline: a ``time.monotonic()`` instant; past it the run stops and the report says so
            (``timed_out``, not ok).

    Returns:
        A :class:`ValidationReport`; ``ok`` follows the tolerance policy of the module docstring.
    """
    if feedforward not in ("smooth", "segment"):
        raise ValueError(f"feedforward must be 'smooth' or 'segment', got {feedforward!r}")
    if not accel_factor > 0.0:
        raise ValueError(f"accel_factor must be positive, got {accel_factor!r}")
    r = problem.robot.radius
    n = problem.n
    violations: list[str] = []
    if plan.positions.shape[1:] != problem.starts.shape:
        raise ValueError(f"plan has {plan.positions.shape[1]} robots, problem has {problem.n}")
    tol = 0.05 * r if arrive_tol is None else float(arrive_tol)
    t0, t_plan = float(plan.times[0]), float(plan.times[-1])
    a_lim = accel_factor * problem.robot.max_accel
    seg_speed = (
        np.linalg.norm(np.diff(plan.positions, axis=0), axis=2) / np.diff(plan.times)[:, None]
    )
    plan_vmax = float(seg_speed.max())
    if settle_time is None:
        # Stop from the plan's fastest motion at the limit, then let the PD loop settle.
        settle = min(plan_vmax, problem.robot.max_speed) / a_lim + 8.0 / math.sqrt(kp)
    else:
        settle = float(settle_time)
    t_end = t_plan + settle
    if dt is None:
        dt = float(np.diff(plan.times).min()) / 20.0
    # Bounded work: at most MAX_STEPS steps, and at most MAX_ROBOT_STEPS robot-steps in all.
    max_steps = int(min(MAX_STEPS, max(MIN_STEPS, MAX_ROBOT_STEPS // max(n, 1))))
    dt = max(min(float(dt), STABLE_STEP / math.sqrt(kp)), (t_end - t0) / max_steps)
    if dt * math.sqrt(kp) > STABLE_STEP * (1.0 + 1e-9):
        # Semi-implicit Euler on the PD loop is only trustworthy well below 1/sqrt(kp); a plan
        # that long cannot be judged with MAX_STEPS steps, so say so instead of guessing.
        violations.append(
            f"the plan lasts {t_plan - t0:.4g} s: too long to simulate at a stable step with "
            f"{max_steps} steps for {n} robots (at most "
            f"{STABLE_STEP / math.sqrt(kp) * max_steps:.4g} s)"
        )
        dt = STABLE_STEP / math.sqrt(kp)
        t_end = min(t_end, t0 + dt * max_steps)
    times = _sample_times(plan, dt, t_end)
    times = times[times <= t_end]

    start_err = float(np.linalg.norm(plan.positions[0] - problem.starts, axis=1).max())
    goal_err = float(np.linalg.norm(plan.positions[-1] - problem.goals, axis=1).max())
    if start_err > 1e-6:
        violations.append(f"first waypoint is {start_err:.3g} m from the starts")
    if goal_err > 1e-6:
        violations.append(f"last waypoint is {goal_err:.3g} m from the goals")
    if plan_vmax > problem.robot.max_speed * (1.0 + REF_TOL):
        seg, robot = (int(x) for x in np.unravel_index(int(np.argmax(seg_speed)), seg_speed.shape))
        violations.append(
            f"plan speed {plan_vmax:.4g} m/s (robot {robot}, segment {seg}) exceeds max_speed "
            f"{problem.robot.max_speed:.4g}"
        )

    x = plan.positions[0].astype(float).copy()
    v = np.zeros_like(x)
    track_err = 0.0
    sep_track = sep_ref = math.inf
    clear_track = clear_ref = math.inf
    worst_ref: tuple[float, int, int] | None = None
    vmax = amax = 0.0
    saturated = 0
    prev_x = x.copy()
    prev_ref = plan.positions[0].astype(float).copy()
    steps = len(times) - 1
    chunk = CHUNK
    if n > ALL_PAIRS_MAX_N:
        # Keep each chunk's excursion near R so the k-d tree pruning stays tight.
        chunk = int(np.clip(r / max(plan_vmax * dt, 1e-12), 4, CHUNK))
    timed_out = False
    for c0 in range(0, steps, chunk):
        if deadline is not None and time.monotonic() > deadline:
            timed_out = True
            violations.append(
                f"the time limit ran out after simulating {times[c0] - t0:.4g} of "
                f"{t_end - t0:.4g} s: the plan was not validated"
            )
            break
        c1 = min(c0 + chunk, steps)
        ref, vel = plan_reference(plan, times[c0 + 1 : c1 + 1])
        if feedforward == "smooth":
            vel, acc_ff = _smooth_feedforward(plan, times[c0 + 1 : c1 + 1])
        else:
            acc_ff = np.zeros_like(vel)
        xs = np.empty_like(ref)
        for s in range(c1 - c0):
            h = times[c0 + s + 1] - times[c0 + s]
            a = acc_ff[s] + position_correction(ref[s] - x, kp, kd, a_lim) + kd * (vel[s] - v)
            norm = np.linalg.norm(a, axis=1)
            over = norm > a_lim
            if over.any():
                saturated += int(over.sum())
                a[over] *= (a_lim / norm[over])[:, None]
                norm = np.minimum(norm, a_lim)
            amax = max(amax, float(norm.max()))
            # Semi-implicit Euler: exact enough at h << 1/sqrt(kp), and it does not gain energy.
            v = v + h * a
            x = x + h * v
            xs[s] = x
            vmax = max(vmax, float(np.linalg.norm(v, axis=1).max()))
        track_err = max(track_err, float(np.linalg.norm(xs - ref, axis=2).max()))
        path_x = np.concatenate([prev_x[None], xs])
        path_r = np.concatenate([prev_ref[None], ref])
        d, _ = min_pair_distance(path_x)
        sep_track = min(sep_track, d)
        d, where = min_pair_distance(path_r)
        if d < sep_ref:
            sep_ref = d
            if where is not None:
                worst_ref = (float(times[c0 + where[0]]), where[1], where[2])
        if problem.obstacles:
            clear_track = min(clear_track, min_obstacle_clearance(path_x, problem.obstacles))
            clear_ref = min(clear_ref, min_obstacle_clearance(path_r, problem.obstacles))
        prev_x, prev_ref = xs[-1].copy(), ref[-1].copy()

    if sep_ref < 2.0 * r * (1.0 - REF_TOL) and worst_ref is not None:
        t_hit, i, j = worst_ref
        violations.append(
            f"plan brings robots {i} and {j} to {sep_ref:.4g} m (< 2R = {2 * r:.4g} m) "
            f"near t = {t_hit:.4g} s"
        )
    if sep_track < 2.0 * r * (1.0 - TRACK_TOL):
        violations.append(f"tracked robots come {sep_track:.4g} m apart (< 2R = {2 * r:.4g} m)")
    if clear_ref < r * (1.0 - REF_TOL):
        violations.append(f"plan brings a robot {clear_ref:.4g} m from an obstacle (< R = {r:.4g})")
    if clear_track < r * (1.0 - TRACK_TOL):
        violations.append(f"tracked robot comes {clear_track:.4g} m from an obstacle (< R)")
    if not (np.isfinite(x).all() and math.isfinite(track_err)):
        violations.append("the simulation diverged (non-finite state)")
    final_err = float(np.linalg.norm(x - problem.goals, axis=1).max())
    arrived = final_err <= tol and goal_err <= 1e-6 and not timed_out
    if final_err > tol and not timed_out:
        late = int(np.sum(np.linalg.norm(x - problem.goals, axis=1) > tol))
        violations.append(
            f"{late} of {n} robots are more than {tol:.3g} m from their goals after a "
            f"{settle:.3g} s settle (worst {final_err:.3g} m)"
        )
    report = ValidationReport(
        ok=not violations,
        tracking_error=track_err,
        min_separation=sep_track,
        reference_min_separation=sep_ref,
        min_clearance=clear_track,
        reference_min_clearance=clear_ref,
        max_speed=vmax,
        plan_max_speed=plan_vmax,
        max_accel=amax,
        saturated_fraction=saturated / max(1, steps * n),
        arrived=arrived,
        final_goal_error=final_err,
        goal_error=goal_err,
        start_error=start_err,
        dt=dt,
        steps=steps,
        settle_time=settle,
        violations=tuple(violations),
        timed_out=timed_out,
    )
    logger.debug("simulate_stepping: %d robots, %d steps, ok=%s", n, steps, report.ok)
    return report
