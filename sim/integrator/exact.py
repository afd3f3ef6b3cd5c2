"""Closed-loop validation, exact per segment: :func:`simulate_plan` (a waypoint plan) and
:func:`simulate_trajectory` (a smooth :class:`planner.smooth.Trajectory`).

Both write the reference and its feedforward as polynomials on consecutive intervals
(:class:`sim.integrator.propagation.PolyReference`), let :func:`sim.integrator.tracking.track` carry
every robot's tracking error exactly from interval to interval (stepping finely only where the
command may saturate), and judge the result with the tolerance policy of docs/model.md section
7.1 (:mod:`sim.integrator.report`). The work is a fixed amount per interval and robot, so it does
not grow with the plan's duration: a certified plan of any length can be validated.

A waypoint plan with the ``"smooth"`` feedforward has two intervals per segment, split at its
midpoint (where the interpolated velocity feedforward has its knots), and one more for the
settle window at the goals. A trajectory has one interval per piece, with the curve's own
velocity and acceleration as feedforward, so a robot that starts on the curve tracks it with
zero error up to round-off.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from planner._types import FloatArray
from planner.errors import TimeLimitError
from planner.prism import band, segments_clearance
from planner.problem import Plan, Problem
from planner.smooth.certify import metric_trajectory, min_squared_distance, piece_clearances
from planner.smooth.trajectory import Trajectory
from planner.tracking_margin import KD, KP
from sim.integrator.bounds import SAT_TOL
from sim.integrator.checks import (
    ALL_PAIRS_MAX_N,
    ChordClearance,
    box_pairs,
    clearances,
    planar_clearance,
    prism_distance,
    separations,
    tracked_box_margins,
    tracked_clearances,
    tracked_separation,
)
from sim.integrator.fallback import FALLBACK_STEP
from sim.integrator.propagation import PolyReference, derivative
from sim.integrator.record import Tracking, scaled
from sim.integrator.report import REF_TOL, TRACK_TOL, ValidationReport
from sim.integrator.tracking import track

logger = logging.getLogger(__name__)

#: Samples per trajectory piece for its speed and acceleration, chords for its clearance.
PIECE_SAMPLES = 32
#: Pair-piece rows given to the exact minimum at once.
PAIR_ROWS = 100_000


def _check_knobs(feedforward: str, accel_factor: float) -> None:
    if feedforward not in ("smooth", "segment"):
        raise ValueError(f"feedforward must be 'smooth' or 'segment', got {feedforward!r}")
    if not accel_factor > 0.0:
        raise ValueError(f"accel_factor must be positive, got {accel_factor!r}")


def _settle(plan_vmax: float, problem: Problem, a_lim: float, kp: float, given: float | None):
    if given is not None:
        return float(given)
    # Stop from the plan's fastest motion at the limit, then let the PD loop settle.
    return min(plan_vmax, problem.robot.max_speed) / a_lim + 8.0 / math.sqrt(kp)


def plan_intervals(plan: Plan, feedforward: str, settle: float) -> PolyReference:
    """The plan's reference and feedforward as polynomial intervals (degree 1), the settle
    window at the goals last; segment k of the plan is segment k, the settle window segment K."""
    p = plan.positions
    dt = np.diff(plan.times)
    k_seg = dt.shape[0]
    v = np.diff(p, axis=0) / dt[:, None, None]  # (K, N, 2)
    zero = np.zeros_like(p[0])
    pos, vel, acc, seg, dur = [], [], [], [], []

    def add(d: float, s: int, r0, r1, v0, v1, a0) -> None:
        dur.append(d)
        seg.append(s)
        pos.append(np.stack([r0, r1], axis=2))
        vel.append(np.stack([v0, v1], axis=2))
        acc.append(np.stack([a0, zero], axis=2))

    if feedforward == "smooth":
        vpad = np.concatenate([zero[None], v, zero[None]])  # velocity knots at the midpoints
        span = np.concatenate([[dt[0] / 2], (dt[:-1] + dt[1:]) / 2, [dt[-1] / 2]])
        slope = np.diff(vpad, axis=0) / span[:, None, None]  # (K+1, N, 2): a_ff around t_k
        for k in range(k_seg):
            half = dt[k] / 2
            v_at = vpad[k] + slope[k] * (dt[k - 1] / 2 if k else 0.0)
            add(half, k, p[k], v[k], v_at, slope[k], slope[k])
            add(half, k, p[k] + v[k] * half, v[k], v[k], slope[k + 1], slope[k + 1])
    else:
        for k in range(k_seg):
            add(float(dt[k]), k, p[k], v[k], v[k], zero, zero)
    add(max(settle, 1e-9), k_seg, p[-1], zero, zero, zero, zero)
    return PolyReference(
        np.asarray(dur), np.stack(pos), np.stack(vel), np.stack(acc), np.asarray(seg), k_seg + 1
    )


def trajectory_intervals(trajectory: Trajectory, settle: float) -> PolyReference:
    """The curve as its own reference, with its velocity and acceleration as feedforward, one
    interval per piece, then the settle window at rest at its end (segment P)."""
    c = trajectory.coefficients
    if c.shape[-1] < 3:
        c = np.pad(c, ((0, 0), (0, 0), (0, 0), (0, 3 - c.shape[-1])))
    vel = derivative(c)
    acc = derivative(vel)
    end = trajectory.evaluate(np.array([trajectory.times[-1]]))[0]
    rest = np.zeros((1,) + c.shape[1:])
    rest[0, :, :, 0] = end
    zero = np.zeros_like(rest)
    pieces = trajectory.pieces
    return PolyReference(
        np.concatenate([trajectory.durations, [max(settle, 1e-9)]]),
        np.concatenate([c, rest]),
        np.concatenate([vel, zero]),
        np.concatenate([acc, zero]),
        np.arange(pieces + 1),
        pieces + 1,
    )


def piece_samples(trajectory: Trajectory) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Positions (P, S+1, N, D), speeds and acceleration norms (P, S+1, N) of every piece at
    ``S = PIECE_SAMPLES`` uniform local times, both ends included, each piece on its own
    polynomial (one product with the pieces' Vandermonde matrices, no search)."""
    c = trajectory.coefficients
    m = c.shape[-1]
    u = np.arange(PIECE_SAMPLES + 1) / PIECE_SAMPLES
    tau = u[None, :] * trajectory.durations[:, None]  # (P, S+1)
    vander = tau[..., None] ** np.arange(m)  # (P, S+1, m)
    k = np.arange(m)
    vel = np.zeros_like(c)
    vel[..., : m - 1] = c[..., 1:] * k[1:]
    acc = np.zeros_like(c)
    acc[..., : m - 1] = vel[..., 1:] * k[1:]
    pieces, n, dim = c.shape[:3]
    stacked = np.concatenate([c, vel, acc], axis=1).reshape(pieces, 3 * dim * n, m)
    values = np.matmul(stacked, vander.transpose(0, 2, 1)).reshape(pieces, 3, n, dim, -1)
    pos = values[:, 0].transpose(0, 3, 1, 2)
    speed = np.sqrt(_sum_squares(values[:, 1], 2)).transpose(0, 2, 1)
    accel = np.sqrt(_sum_squares(values[:, 2], 2)).transpose(0, 2, 1)
    return pos, speed, accel


def piece_minima(
    trajectory: Trajectory,
    err: FloatArray,
    reach: float,
    pos: FloatArray | None = None,
) -> tuple[float, float, tuple[int, int, int] | None]:
    """The curve's exact smallest pair distance and a sound lower bound on the tracked one,
    over pairs whose control-point boxes come within ``reach`` on a piece (a pair beyond it
    counts at ``reach``): (reference, tracked, (piece, i, j)). ``err`` (P, N) bounds each
    robot's tracking error on each piece. Euclidean: a 3D curve comes in the ellipsoid metric
    with its errors times ``RobotLimits.error_gain`` (and ``pos`` sampled from it).

    The candidate pairs of every piece go through one call of the core's exact
    :func:`planner.smooth.certify.min_squared_distance`, except those that cannot be the
    smallest: with the pieces' samples ``pos`` (P, S+1, N, D) given, a row's sampled distances
    bound its minimum from above, its control-point box gap from below, and a row whose gap is
    above the smallest sampled distance (reference, or tracked: minus the errors) is skipped."""
    n = trajectory.n
    if n < 2:
        return math.inf, math.inf, None
    cp = trajectory.control_points()  # (P, N, d+1, D)
    lo, hi = cp.min(axis=2), cp.max(axis=2)
    if n <= ALL_PAIRS_MAX_N:
        i, j = np.triu_indices(n, 1)
        piece = np.repeat(np.arange(trajectory.pieces), i.size)
        i, j = np.tile(i, trajectory.pieces), np.tile(j, trajectory.pieces)
    else:
        found = [
            box_pairs(lo[p] - 0.5 * reach, hi[p] + 0.5 * reach) for p in range(trajectory.pieces)
        ]
        piece = np.repeat(np.arange(trajectory.pieces), [len(f) for f in found])
        both = np.concatenate(found) if found else np.zeros((0, 2), dtype=np.intp)
        i, j = both[:, 0], both[:, 1]
    if i.size == 0:
        return reach, reach, None
    slack = err[piece, i] + err[piece, j]
    if pos is not None:
        gap = np.linalg.norm(
            np.maximum(0.0, np.maximum(lo[piece, i] - hi[piece, j], lo[piece, j] - hi[piece, i])),
            axis=1,
        )
        ends = pos[:, :: PIECE_SAMPLES // 2]  # (P, 3, N, D): both ends and the middle
        if n <= ALL_PAIRS_MAX_N:  # rows piece-major over the same pairs: one dense pass
            pi, pj = i[: i.size // trajectory.pieces], j[: i.size // trajectory.pieces]
            diff = ends[:, :, pi] - ends[:, :, pj]  # (P, 3, M, D)
            upper = np.sqrt(_sum_squares(diff, -1).min(axis=1)).ravel()
        else:
            upper = np.empty(i.size)
            for s in range(0, i.size, PAIR_ROWS):
                rows = slice(s, s + PAIR_ROWS)
                diff = ends[piece[rows], :, i[rows]] - ends[piece[rows], :, j[rows]]
                upper[rows] = np.sqrt(_sum_squares(diff, -1).min(axis=1))
        best_ref, best_track = float(upper.min()), float((upper - slack).min())
        keep = np.flatnonzero((gap <= best_ref) | (gap - slack <= best_track))
        piece, i, j, slack = piece[keep], i[keep], j[keep], slack[keep]
    powers = np.arange(trajectory.degree + 1)
    c = trajectory.coefficients * (trajectory.durations[:, None, None, None] ** powers)
    d = np.empty(i.size)
    for s in range(0, i.size, PAIR_ROWS):
        rows = slice(s, s + PAIR_ROWS)
        d2, _ = min_squared_distance(c[piece[rows], i[rows]] - c[piece[rows], j[rows]])
        d[rows] = np.sqrt(d2)
    tracked = d - slack
    w = int(np.argmin(d))
    ref_min, track_min = float(d[w]), float(tracked.min())
    if n > ALL_PAIRS_MAX_N:
        # Pairs whose boxes stay beyond ``reach`` were not measured: they count at ``reach``.
        ref_min, track_min = min(ref_min, reach), min(track_min, reach)
    return ref_min, track_min, (int(piece[w]), int(i[w]), int(j[w]))


def _sum_squares(values: FloatArray, axis: int) -> FloatArray:
    """Squared norms along ``axis`` (the spatial one): x^2 + y^2 (+ z^2), summed in that
    order (a planar sum is what it always was, to the last bit)."""
    parts = np.moveaxis(values, axis, 0)
    out = parts[0] ** 2 + parts[1] ** 2
    for part in parts[2:]:
        out = out + part**2
    return out


def prism_clearance(problem: Problem, a: FloatArray, b: FloatArray) -> float:
    """The exact smallest clearance of 3D chords ``a``-``b`` ((M, 3) each) from the problem's
    prisms (:func:`planner.prism.segments_clearance`)."""
    best = math.inf
    for o in problem.obstacles:
        z_range = band(o.z_min, o.z_max, problem.robot.vertical)
        best = min(best, float(segments_clearance(a, b, o.vertices, z_range).min()))
    return best


def _leaves_workspace(problem: Problem, points: FloatArray, err: FloatArray) -> str | None:
    """Why the tracked robots may leave the workspace, or None: ``points`` (J, N, M, D) hold, in
    their convex hull, robot i's reference on segment (or piece) j, which the robot tracks
    within ``err`` (J, N); the box is convex, so each robot stays within ``err`` of it."""
    box = problem.workspace
    if box is None:
        return None
    inside = np.minimum(points - box.lo, box.hi - points).min(axis=(2, 3)) - err
    worst = float(inside.min())
    if worst >= -TRACK_TOL * problem.robot.radius:
        return None
    j, i = (int(x) for x in np.unravel_index(int(np.argmin(inside)), inside.shape))
    return f"tracked robot {i} may leave the workspace by {-worst:.4g} m (segment {j})"


def _leaves_tracked(
    problem: Problem, tracked: Tracking, kp: float, kd: float, accel_bound: float
) -> str | None:
    """Why the tracked robots of a waypoint plan may leave the workspace, or None, window by
    window (:func:`sim.integrator.checks.tracked_box_margins`): for a plan the segments' error
    bounds say may leave it."""
    box = problem.workspace
    assert box is not None and tracked.pieces is not None
    inside = tracked_box_margins(tracked, kp, kd, box.lo, box.hi, accel_bound)
    worst = float(inside.min())
    if worst >= -TRACK_TOL * problem.robot.radius:
        return None
    k, i = (int(x) for x in np.unravel_index(int(np.argmin(inside)), inside.shape))
    j = int(tracked.pieces.segment[k])
    return f"tracked robot {i} may leave the workspace by {-worst:.4g} m (segment {j})"


def _finish(
    problem: Problem,
    tracked: Tracking,
    *,
    violations: list[str],
    sep: tuple[float, float, tuple[int, int, int] | None, str],
    clear: tuple[float, float],
    plan_vmax: float,
    start_err: float,
    goal_err: float,
    total_time: float,
    settle: float,
    tol: float,
    dt: float,
    judge_reference: bool = True,
    track_where: str = "",
) -> ValidationReport:
    r = problem.robot.radius
    n = problem.n
    sep_ref, sep_track, worst, where = sep
    clear_ref, clear_track = clear
    if tracked.timed_out:
        violations.append(
            f"the time limit ran out after simulating {tracked.simulated:.4g} of "
            f"{total_time:.4g} s: the plan was not validated"
        )
    if judge_reference and sep_ref < 2.0 * r * (1.0 - REF_TOL) and worst is not None:
        violations.append(
            f"plan brings robots {worst[1]} and {worst[2]} to {sep_ref:.4g} m "
            f"(< 2R = {2 * r:.4g} m) {where}"
        )
    if sep_track < 2.0 * r * (1.0 - TRACK_TOL):
        violations.append(
            f"tracked robots come {sep_track:.4g} m apart (< 2R = {2 * r:.4g} m){track_where}"
        )
    if judge_reference and clear_ref < r * (1.0 - REF_TOL):
        violations.append(f"plan brings a robot {clear_ref:.4g} m from an obstacle (< R = {r:.4g})")
    if clear_track < r * (1.0 - TRACK_TOL):
        violations.append(f"tracked robot comes {clear_track:.4g} m from an obstacle (< R)")
    if tracked.exhausted:
        violations.append("the command stayed saturated too long to simulate: not validated")
    x = tracked.x
    if not (np.isfinite(x).all() and math.isfinite(tracked.tracking_error)):
        violations.append("the simulation diverged (non-finite state)")
    final = np.linalg.norm(x - problem.goals, axis=1)
    final_err = float(final.max())
    timed_out = tracked.timed_out
    arrived = final_err <= tol and goal_err <= 1e-6 and not timed_out
    if final_err > tol and not timed_out:
        violations.append(
            f"{int(np.sum(final > tol))} of {n} robots are more than {tol:.3g} m from their "
            f"goals after a {settle:.3g} s settle (worst {final_err:.3g} m)"
        )
    return ValidationReport(
        ok=not violations,
        tracking_error=tracked.tracking_error,
        min_separation=sep_track,
        reference_min_separation=sep_ref,
        min_clearance=clear_track,
        reference_min_clearance=clear_ref,
        max_speed=tracked.max_speed,
        plan_max_speed=plan_vmax,
        max_accel=tracked.max_accel,
        saturated_fraction=tracked.saturated_time / max(total_time * n, 1e-300),
        arrived=arrived,
        final_goal_error=final_err,
        goal_error=goal_err,
        start_error=start_err,
        dt=dt,
        steps=tracked.intervals + tracked.fallback_steps,
        settle_time=settle,
        violations=tuple(violations),
        timed_out=timed_out,
    )


def _ends(problem: Problem, first: FloatArray, last: FloatArray, violations: list[str]):
    start_err = float(np.linalg.norm(first - problem.starts, axis=1).max())
    goal_err = float(np.linalg.norm(last - problem.goals, axis=1).max())
    if start_err > 1e-6:
        violations.append(f"first waypoint is {start_err:.3g} m from the starts")
    if goal_err > 1e-6:
        violations.append(f"last waypoint is {goal_err:.3g} m from the goals")
    return start_err, goal_err


def _tracked_pairs(
    problem: Problem,
    plan: Plan,
    ref: PolyReference,
    tracked: Tracking,
    kp: float,
    kd: float,
    a_lim: float,
    deadline: float | None,
) -> tuple[float, str, bool]:
    """:func:`sim.integrator.checks.tracked_separation` of a tracked plan, the reach doubled
    until the smallest bound lies within it (so the minimum reported is the true bound), and
    where it is reached, for the report. In 3D the pairs are measured on the run in the
    ellipsoid metric (:func:`sim.integrator.record.scaled`), where a robot's acceleration is at
    most ``RobotLimits.error_gain`` times its true one."""
    r = problem.robot.radius
    dim = problem.dim
    gain = problem.robot.error_gain(dim)
    apart = tracked if dim == 2 else scaled(tracked, problem.robot.metric(np.ones(dim)))
    where_ = plan.positions if dim == 2 else problem.robot.metric(plan.positions)
    span = float(np.ptp(where_.reshape(-1, dim), axis=0).max())
    reach = 3.0 * r
    while True:
        bound, worst, tau, late = tracked_separation(
            apart,
            kp,
            kd,
            reach,
            accel_bound=gain * a_lim * (1.0 + SAT_TOL),
            deadline=deadline,
        )
        # A small swarm has every pair measured whatever the reach: one call is the answer.
        if late or bound < reach or reach > 2.0 * span + 1.0 or problem.n <= ALL_PAIRS_MAX_N:
            break
        reach *= 2.0
    pair = ""
    if worst is not None:
        k, i, j = worst
        t = float(plan.times[0] + ref.durations[:k].sum() + tau)
        pair = f" (robots {i} and {j} near t = {t:.4g} s)"
    return bound, pair, late


def simulate_plan(
    problem: Problem,
    plan: Plan,
    *,
    dt: float | None = None,
    kp: float = KP,
    kd: float = KD,
    accel_factor: float = 1.0,
    settle_time: float | None = None,
    arrive_tol: float | None = None,
    feedforward: str = "smooth",
    deadline: float | None = None,
) -> ValidationReport:
    """Track ``plan`` with one PD-controlled double integrator per robot and check the result.

    Args:
        problem: starts/goals (N, D) m, robot radius and limits, obstacles (simple polygons; in
            3D vertical prisms), an optional workspace.
        plan: ``times`` (K+1,) s and ``positions`` (K+1, N, D) m, linear in between.
        dt: ignored (kept for compatibility): the motion is exact per interval, and the fine
            step where the command may saturate is ``0.1 / sqrt(kp)``.
        kp, kd: PD gains on position (1/s^2) and velocity (1/s) error; the defaults are critically
            damped with natural frequency 5 rad/s, the gains the linear planners' tracking margin
            is computed for (:mod:`planner.tracking_margin`).
        feedforward: ``"smooth"`` (default): velocity feedforward interpolated between segment
            velocities (knots at the segment midpoints) and its slope, the plan's discrete
            acceleration, as acceleration feedforward; ``"segment"``: the segment's own velocity
            and no acceleration feedforward.
        accel_factor: the command is saturated at ``accel_factor * max_accel`` (norm).
        settle_time: extra simulated time after the plan ends (default: the time to stop from
            the plan's largest speed at that saturation, plus ``8 / sqrt(kp)`` s).
        arrive_tol: arrival tolerance in m (default ``0.05 * R``).
        deadline: a ``time.monotonic()`` instant; past it the run stops and the report says so
            (``timed_out``, not ok).

    Returns:
        A :class:`ValidationReport`: ``ok`` follows docs/model.md section 7.1; ``steps`` counts
        the intervals processed plus any fine steps; ``min_separation`` and ``min_clearance`` are
        sound lower bounds on the tracked motion.

    In 3D (D = 3) every axis tracks with the same law, the command saturated in norm; pairs are
    measured on the tracked run in the ellipsoid metric (z times R / H, the run scaled exactly:
    :func:`sim.integrator.record.scaled`), obstacles as prisms (:mod:`planner.prism`), and the
    separations reported are in that metric, as the certificate's. A plan at one height gives
    the planar numbers.
    """
    del dt
    _check_knobs(feedforward, accel_factor)
    if plan.positions.shape[1:] != problem.starts.shape:
        raise ValueError(f"plan has {plan.positions.shape[1]} robots, problem has {problem.n}")
    r = problem.robot.radius
    violations: list[str] = []
    a_lim = accel_factor * problem.robot.max_accel
    seg_speed = (
        np.linalg.norm(np.diff(plan.positions, axis=0), axis=2) / np.diff(plan.times)[:, None]
    )
    plan_vmax = float(seg_speed.max())
    settle = _settle(plan_vmax, problem, a_lim, kp, settle_time)
    start_err, goal_err = _ends(problem, plan.positions[0], plan.positions[-1], violations)
    if plan_vmax > problem.robot.max_speed * (1.0 + REF_TOL):
        seg, robot = (int(x) for x in np.unravel_index(int(np.argmax(seg_speed)), seg_speed.shape))
        violations.append(
            f"plan speed {plan_vmax:.4g} m/s (robot {robot}, segment {seg}) exceeds max_speed "
            f"{problem.robot.max_speed:.4g}"
        )
    ref = plan_intervals(plan, feedforward, settle)
    x0 = plan.positions[0].astype(float)
    tracked = track(ref, x0, np.zeros_like(x0), kp=kp, kd=kd, a_lim=a_lim, deadline=deadline)
    a = np.concatenate([plan.positions[:-1], plan.positions[-1:]])
    b = np.concatenate([plan.positions[1:], plan.positions[-1:]])
    leaves = _leaves_workspace(problem, np.stack([a, b], axis=2), tracked.error_bound)
    if leaves is not None:  # the segments' error bounds are coarse: window by window
        leaves = _leaves_tracked(problem, tracked, kp, kd, a_lim * (1.0 + SAT_TOL))
    if leaves is not None:
        violations.append(leaves)
    lim = problem.robot
    # Pairs in the ellipsoid metric (3D: z times R / H), the plane's own segments otherwise.
    ma, mb = (a, b) if problem.dim == 2 else (lim.metric(a), lim.metric(b))
    ref_sep, _, worst, late = separations(ma, mb, np.zeros(a.shape[:2]), 3.0 * r, deadline)
    track_sep, pair, late_track = _tracked_pairs(
        problem, plan, ref, tracked, kp, kd, a_lim, deadline
    )
    tracked.timed_out = tracked.timed_out or late or late_track
    where = f"near t = {plan.times[min(worst[0], len(plan.times) - 1)]:.4g} s" if worst else ""
    distance: ChordClearance = planar_clearance
    if problem.dim == 2:
        clear_ref, _ = clearances(a, b, np.zeros(a.shape[:2]), problem.obstacles)
    else:  # vertical prisms: a tracked robot's band widened by what is taken off (planner.prism)
        clear_ref = prism_clearance(problem, a.reshape(-1, 3), b.reshape(-1, 3))
        distance = prism_distance(lim.vertical)
    clear = (
        clear_ref,
        tracked_clearances(
            tracked, kp, kd, problem.obstacles, r, a_lim * (1.0 + SAT_TOL), distance
        ),
    )
    report = _finish(
        problem,
        tracked,
        violations=violations,
        sep=(ref_sep, track_sep, worst, where),
        track_where=pair,
        clear=clear,
        plan_vmax=plan_vmax,
        start_err=start_err,
        goal_err=goal_err,
        total_time=float(plan.times[-1] - plan.times[0]) + settle,
        settle=settle,
        tol=0.05 * r if arrive_tol is None else float(arrive_tol),
        dt=FALLBACK_STEP / math.sqrt(kp),
    )
    logger.debug(
        "simulate_plan: %d robots, %d intervals, ok=%s", problem.n, report.steps, report.ok
    )
    return report


def simulate_trajectory(
    problem: Problem,
    trajectory: Trajectory,
    *,
    deadline: float | None = None,
    kp: float = KP,
    kd: float = KD,
    accel_factor: float = 1.0,
    settle_time: float | None = None,
    arrive_tol: float | None = None,
    curve_separation: tuple[float, tuple[int, int, int] | None] | None = None,
) -> ValidationReport:
    """Track a smooth ``trajectory`` (pieces of :class:`planner.smooth.Trajectory`) with position,
    velocity and acceleration feedforward from the curve itself, and check the tracked motion.

    The curve's own separation and clearance are certified by
    :func:`planner.smooth.certify_trajectory`; here the reference's minimum separation and
    clearance are sampled (``PIECE_SAMPLES`` chords per piece) and reported, and the tracked
    separation is bounded by each piece's exact minimum
    (:func:`planner.smooth.certify.piece_separations`) minus twice the piece's largest tracking
    error. The curve's speed and acceleration are sampled at every piece end and
    ``PIECE_SAMPLES - 1`` interior times and must be within the limits (``1 + 1e-6``). Knobs and
    the rest of the policy as :func:`simulate_plan`.

    ``curve_separation`` is the curve's exact smallest pair distance and where it is (``piece,
    i, j``), when the caller has it from :func:`planner.smooth.certify_trajectory`: the tracked
    pairs are then at least that minus twice the largest tracking error, and only when that
    bound is not enough are the pieces' minima measured pair by pair.

    In 3D the robots track on all three axes with the same law (the command saturated in norm),
    and pairs are judged in the ellipsoid metric (:mod:`planner.ellipsoid`): the scaled curve's
    exact minima minus the tracking errors times ``max(1, R / H)``, the most the scaling can
    stretch a true error; speeds and accelerations stay true.
    """
    _check_knobs("smooth", accel_factor)
    if trajectory.n != problem.n:
        raise ValueError(f"trajectory has {trajectory.n} robots, problem has {problem.n}")
    if trajectory.dim != problem.dim:
        raise ValueError(f"trajectory has {trajectory.dim} axes, problem has {problem.dim}")
    r = problem.robot.radius
    lim = problem.robot
    violations: list[str] = []
    a_lim = accel_factor * lim.max_accel
    pos, speed_s, accel_s = piece_samples(trajectory)
    speeds, accels = speed_s.reshape(-1, problem.n), accel_s.reshape(-1, problem.n)
    plan_vmax = float(speeds.max())
    curve_amax = float(accels.max())
    settle = _settle(plan_vmax, problem, a_lim, kp, settle_time)
    first = pos[0, 0]
    last = pos[-1, -1]
    start_err, goal_err = _ends(problem, first, last, violations)
    if plan_vmax > lim.max_speed * (1.0 + REF_TOL):
        violations.append(f"curve speed {plan_vmax:.4g} m/s exceeds max_speed {lim.max_speed:.4g}")
    if curve_amax > a_lim * (1.0 + REF_TOL):
        violations.append(
            f"curve acceleration {curve_amax:.4g} m/s^2 exceeds max_accel {a_lim:.4g}"
        )
    ref = trajectory_intervals(trajectory, settle)
    rest = np.zeros((1, problem.n))
    maxima = (
        np.concatenate([speed_s.max(axis=1), rest]),
        np.concatenate([accel_s.max(axis=1), rest]),
    )
    tracked = track(
        ref,
        first,
        np.zeros_like(first),
        kp=kp,
        kd=kd,
        a_lim=a_lim,
        deadline=deadline,
        ref_maxima=maxima,
    )
    err_piece = tracked.error_bound[:-1]  # (P, N)
    settling = (last[None, :, None, :], tracked.error_bound[-1:])  # at rest at the goals
    for hull, err in ((trajectory.control_points(), err_piece), settling):
        leaves = _leaves_workspace(problem, hull, err)
        if leaves is not None:
            violations.append(leaves)
            break
    # Pairs in the ellipsoid metric (3D): the curve scaled, each error by the most the scaling
    # can stretch it. The plane's own curve, errors and samples otherwise.
    gain = lim.error_gain(problem.dim)
    err_pair = err_piece if gain == 1.0 else gain * err_piece
    reach = 4.0 * r + 4.0 * float(err_pair.max(initial=0.0))
    quick = None
    if curve_separation is not None:
        known, at = curve_separation
        bound = known - 2.0 * float(err_pair.max(initial=0.0))
        if bound >= 2.0 * r * (1.0 - TRACK_TOL):
            quick = (known, bound, at)
    ref_sep, track_sep, worst = quick or piece_minima(
        metric_trajectory(problem, trajectory), err_pair, reach, lim.metric(pos)
    )
    late = deadline is not None and time.monotonic() > deadline
    clear_ref = clear_track = math.inf
    if problem.obstacles:
        err_chord = np.repeat(err_piece, PIECE_SAMPLES, axis=0)
        a = pos[:, :-1].reshape(-1, problem.n, problem.dim)
        b = pos[:, 1:].reshape(-1, problem.n, problem.dim)
        # In 3D a prism's band is widened by the largest error: a tracked robot inside the band
        # has its reference within that of it (planner.prism).
        widen = 0.0 if problem.dim == 2 else float(err_piece.max(initial=0.0))
        if problem.dim == 2:
            clear_ref, _ = clearances(a, b, err_chord, problem.obstacles)
        else:
            clear_ref = prism_clearance(problem, a.reshape(-1, 3), b.reshape(-1, 3))
        try:
            bounds = piece_clearances(problem, trajectory, deadline, widen)
            clear_track = float(np.min(bounds - err_piece.max(axis=1)))
        except TimeLimitError:
            late = True
    tracked.timed_out = tracked.timed_out or late
    where = f"near t = {trajectory.times[worst[0]]:.4g} s" if worst else ""
    report = _finish(
        problem,
        tracked,
        violations=violations,
        sep=(ref_sep, track_sep, worst, where),
        clear=(clear_ref, clear_track),
        plan_vmax=plan_vmax,
        start_err=start_err,
        goal_err=goal_err,
        total_time=trajectory.makespan + settle,
        settle=settle,
        tol=0.05 * r if arrive_tol is None else float(arrive_tol),
        dt=FALLBACK_STEP / math.sqrt(kp),
        judge_reference=False,
    )
    logger.debug("simulate_trajectory: %d robots, ok=%s", problem.n, report.ok)
    return report
