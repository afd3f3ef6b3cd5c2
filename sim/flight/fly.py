"""Fly a smooth plan through rotorpy's multirotor model and SE(3) controller, every robot a
vehicle (a planar plan at a constant altitude, a 3D plan on its own z), and report what the
flown vehicles did.

Each vehicle starts hovering at its start (a planar plan's ``altitude`` m up, a 3D plan's own
start; rotors at hover speed) and its controller (``rotorpy.controllers.quadrotor_control.
SE3Control``, Lee et al. 2010) is given the plan's flat outputs at every step: position,
velocity, acceleration, jerk and snap from the trajectory's own polynomials (on x and y and a
constant z for a planar plan, on all three axes for a 3D one; yaw 0). The vehicle
(``rotorpy.vehicles.multirotor.Multirotor``: rotor dynamics with the motor time constant, rotor
drag, rotor speed limits) is stepped every ``dt`` s (rotorpy's ``solve_ivp`` per step) from the
plan's first time to ``settle_s`` after its last, so the final error is what is left once the
vehicle has had time to settle. Vehicles do not interact (no downwash), so each flies on its own,
in parallel processes when ``workers > 1``, and they are compared at equal times afterwards.

What is judged (:class:`~sim.flight.report.FlightReport`): the tracking error (3-D distance
from the reference), the distance between every pair of flown vehicles at every step against 2R
(the body's radius, without any planning margin): horizontal for a planar plan, in the body's
ellipsoid metric for a 3D one (z times R / H with the body's R and H, :mod:`planner.ellipsoid`),
the clearance from every obstacle against R (horizontal; in 3D only while the vehicle is within
the body's H of the prism's height, :mod:`planner.prism`), and the distance from every vehicle's
goal at the end (within :data:`GOAL_TOL`).
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray
from planner.ellipsoid import SPATIAL, metric_points
from planner.errors import InvalidInputError
from planner.geometry import pair_indices, points_polygon_distance
from planner.prism import band, points_clearance
from planner.problem import Problem
from planner.smooth import Trajectory
from sim.flight.report import (
    GOAL_TOL,
    FlightReport,
    RobotFlight,
    recommended_margin,
)
from sim.flight.vehicles import vehicle_params

#: Simulation step (s): rotorpy's own examples step at 100 Hz.
FLIGHT_DT = 0.01
#: Time (s) flown after the plan ends, hovering at the goal, before the final error is measured.
SETTLE_S = 2.0
#: Default altitude (m): a planar plan's constant z (a 3D plan flies its own).
DEFAULT_ALTITUDE = 1.0
G = 9.81

Progress = Callable[[int, int], None]


def flight_times(trajectory: Trajectory, dt: float, settle_s: float) -> FloatArray:
    """Step times (M,) s: ``dt`` apart from the plan's start to ``settle_s`` past its end."""
    t0, t1 = float(trajectory.times[0]), float(trajectory.times[-1]) + settle_s
    steps = math.ceil((t1 - t0) / dt - 1e-9)
    return t0 + dt * np.arange(steps + 1)


def lifted(points: FloatArray, altitude: float | None) -> FloatArray:
    """Points (..., D) in space (..., 3): planar ones at z = ``altitude``, 3D ones as they are."""
    if points.shape[-1] == SPATIAL:
        return points
    assert altitude is not None, "a planar plan flies at an altitude"
    return np.concatenate([points, np.full((*points.shape[:-1], 1), altitude)], axis=-1)


def flat_outputs(trajectory: Trajectory, times: FloatArray, altitude: float | None) -> FloatArray:
    """The reference's derivatives of orders 0..4 (5, M, 3) of one robot (``trajectory`` of
    N = 1) at ``times``: a planar plan's at z = ``altitude`` (its z derivatives 0), a 3D plan's
    on all three axes."""
    out = np.zeros((5, len(times), 3))
    for order in range(5):
        d = trajectory.derivative(times, order)[:, 0]
        out[order, :, : d.shape[-1]] = d
    if trajectory.dim != SPATIAL:
        out[0] = lifted(out[0, :, :2], altitude)
    return out


def fly_vehicle(
    vehicle: str, trajectory: Trajectory, times: FloatArray, altitude: float | None
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Fly one robot (``trajectory`` of N = 1) at ``times`` (M,) s (``altitude``: a planar
    plan's z, None for a 3D plan): positions (M, 3) m, tilt (M,) rad (the body z axis from
    vertical) and whether any rotor command was outside the rotors' speed range at each step
    (M,); the last step has no command (False)."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.vehicles.multirotor import Multirotor

    params = vehicle_params(vehicle)
    m = len(times)
    ref = flat_outputs(trajectory, times, altitude)
    rotors = int(params["num_rotors"])
    hover = math.sqrt(params["mass"] * G / (rotors * params["k_eta"]))
    state = {
        "x": ref[0, 0].copy(),
        "v": np.zeros(3),
        "q": np.array([0.0, 0.0, 0.0, 1.0]),
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(rotors, hover),
    }
    body = Multirotor(params, initial_state=state)
    controller = SE3Control(params)
    low, high = float(params["rotor_speed_min"]), float(params["rotor_speed_max"])
    positions = np.empty((m, 3))
    tilt = np.empty(m)
    saturated = np.zeros(m, dtype=bool)
    for k in range(m):
        positions[k] = state["x"]
        qx, qy = state["q"][0], state["q"][1]
        tilt[k] = math.acos(min(1.0, max(-1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))
        if k == m - 1:
            break
        flat = {
            "x": ref[0, k],
            "x_dot": ref[1, k],
            "x_ddot": ref[2, k],
            "x_dddot": ref[3, k],
            "x_ddddot": ref[4, k],
            "yaw": 0.0,
            "yaw_dot": 0.0,
        }
        command = controller.update(float(times[k]), state, flat)
        speeds = command["cmd_motor_speeds"]
        saturated[k] = bool(np.any(speeds > high) or np.any(speeds < low))
        state = body.step(state, command, float(times[k + 1] - times[k]))
    return positions, tilt, saturated


Flown = tuple[FloatArray, FloatArray, NDArray[np.bool_]]


def _one(job: tuple[str, Trajectory, FloatArray, float | None]) -> tuple[Flown, float]:
    """:func:`fly_vehicle` of ``job`` and the CPU seconds it took (in whichever process)."""
    started = time.process_time()
    flown = fly_vehicle(*job)
    return flown, time.process_time() - started


def _pool_context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def fly(
    problem: Problem,
    trajectory: Trajectory,
    vehicle: str = "crazyflie",
    *,
    altitude: float | None = None,
    dt: float = FLIGHT_DT,
    settle_s: float = SETTLE_S,
    workers: int = 1,
    progress: Progress | None = None,
) -> FlightReport:
    """Fly every robot of ``trajectory`` (the plan of ``problem``: starts, goals, the robots'
    radius, height and obstacles) on ``vehicle`` and report it (see the module docstring): a
    planar plan at ``altitude`` m (None: :data:`DEFAULT_ALTITUDE`), a 3D plan on its own z (an
    ``altitude`` is refused). ``workers`` > 1 flies vehicles in that many processes;
    ``progress(done, n)`` is called as vehicles land. Raises InvalidInputError (bad arguments,
    an unknown vehicle) or UnavailableError (rotorpy is not installed)."""
    started = time.perf_counter()
    if trajectory.n != problem.n:
        raise InvalidInputError(
            "plan.trajectory", f"{trajectory.n} robots, the problem has {problem.n}"
        )
    if trajectory.dim != problem.dim:
        raise InvalidInputError(
            "plan.trajectory",
            f"{trajectory.dim} coordinates per point, the problem's have {problem.dim}",
        )
    if problem.dim == SPATIAL:
        if altitude is not None:
            raise InvalidInputError(
                "altitude", "a 3D plan flies its own z: the altitude is for planar plans only"
            )
    else:
        altitude = DEFAULT_ALTITUDE if altitude is None else altitude
        if not (math.isfinite(altitude) and altitude > 0):
            raise InvalidInputError("altitude", f"must be > 0 m, got {altitude!r}")
    if not (math.isfinite(dt) and 0 < dt <= 0.05):
        raise InvalidInputError("dt", f"must be in (0, 0.05] s, got {dt!r}")
    if not (math.isfinite(settle_s) and settle_s >= 0):
        raise InvalidInputError("settle_s", f"must be >= 0 s, got {settle_s!r}")
    if workers < 1:
        raise InvalidInputError("workers", f"must be >= 1, got {workers!r}")
    vehicle_params(vehicle)  # unknown vehicle or no rotorpy: raise before any work
    # Imported here, once, so that forked workers inherit rotorpy instead of importing it each.
    import rotorpy.controllers.quadrotor_control  # noqa: F401
    import rotorpy.vehicles.multirotor  # noqa: F401

    times = flight_times(trajectory, dt, settle_s)
    n = problem.n
    jobs = [
        (vehicle, Trajectory(trajectory.durations, trajectory.coefficients[:, i : i + 1],
                             trajectory.start_time), times, altitude)
        for i in range(n)
    ]  # fmt: skip
    flown: list[Flown | None] = [None] * n
    cpu = 0.0
    if workers == 1 or n == 1:
        for i, job in enumerate(jobs):
            flown[i], seconds = _one(job)
            cpu += seconds
            if progress is not None:
                progress(i + 1, n)
    else:
        with ProcessPoolExecutor(min(workers, n), mp_context=_pool_context()) as pool:
            futures = {pool.submit(_one, job): i for i, job in enumerate(jobs)}
            for done, future in enumerate(as_completed(futures), start=1):
                flown[futures[future]], seconds = future.result()
                cpu += seconds
                if progress is not None:
                    progress(done, n)
    positions = np.stack([f[0] for f in flown if f is not None], axis=1)  # (M, N, 3)
    tilts = np.stack([f[1] for f in flown if f is not None], axis=1)
    saturated = np.stack([f[2] for f in flown if f is not None], axis=1)
    report = judge(
        problem, trajectory, vehicle, times, altitude, positions, tilts, saturated, started
    )
    return replace(report, compute_cpu_s=cpu)


def judge(
    problem: Problem,
    trajectory: Trajectory,
    vehicle: str,
    times: FloatArray,
    altitude: float | None,
    positions: FloatArray,
    tilts: FloatArray,
    saturated: NDArray[np.bool_],
    started: float,
) -> FlightReport:
    """The report of flown ``positions`` (M, N, 3) m at ``times`` (M,) s against the plan
    (``altitude``: a planar plan's z, None for a 3D plan)."""
    radius = problem.robot.body_radius
    spatial = problem.dim == SPATIAL
    height = problem.robot.body_height if spatial else None
    reference = lifted(trajectory.evaluate(times), altitude)
    error = np.linalg.norm(positions - reference, axis=2)  # (M, N)
    goals = lifted(problem.goals, altitude)
    final = np.linalg.norm(positions[-1] - goals, axis=1)
    steps = max(1, len(times) - 1)
    per_robot = tuple(
        RobotFlight(
            robot=i,
            max_tracking_error=float(error[:, i].max()),
            final_tracking_error=float(final[i]),
            max_tilt_deg=math.degrees(float(tilts[:, i].max())),
            saturated_fraction=float(saturated[:-1, i].sum()) / steps,
        )
        for i in range(problem.n)
    )
    # Planar: the horizontal distance; 3D: the body's ellipsoid metric (z times R / H).
    measured = (
        metric_points(positions, radius, height) if height is not None else positions[..., :2]
    )
    i, j = pair_indices(problem.n)
    sep = np.linalg.norm(measured[:, i] - measured[:, j], axis=2)  # (M, pairs)
    k, p = np.unravel_index(int(np.argmin(sep)), sep.shape)
    min_sep = float(sep[k, p])
    clearance = math.inf
    for o in problem.obstacles:
        if height is None:
            d = points_polygon_distance(positions[..., :2].reshape(-1, 2), o.vertices)
        else:  # a prism: the horizontal distance while within H of its floor and top
            z_range = band(o.z_min, o.z_max, height)
            d = points_clearance(positions.reshape(-1, 3), o.vertices, z_range)
        clearance = min(clearance, float(d.min()))
    violations = []
    if min_sep < 2.0 * radius:
        violations.append(
            f"vehicles {int(i[p])} and {int(j[p])} came {min_sep:.4g} m apart"
            f"{' in the ellipsoid metric' if spatial else ''} at t = {times[k]:.3f} s, closer "
            f"than 2R = {2 * radius:.4g} m"
        )
    if clearance < radius:
        violations.append(
            f"a vehicle came {clearance:.4g} m from an obstacle, closer than R = {radius:.4g} m"
        )
    far = np.flatnonzero(final > GOAL_TOL)
    if far.size:
        violations.append(
            f"{far.size} vehicle(s) ended farther than {GOAL_TOL:g} m from their goal (robot "
            f"{int(far[0])}: {final[far[0]]:.3g} m)"
        )
    max_error = float(error.max())
    return FlightReport(
        ok=not violations,
        vehicle=vehicle,
        radius=radius,
        height=height,
        margin=float(problem.robot.margin),
        altitude=altitude,
        dt=float(times[1] - times[0]) if len(times) > 1 else 0.0,
        flown_s=float(times[-1] - times[0]),
        makespan=trajectory.makespan,
        max_tracking_error=max_error,
        per_robot=per_robot,
        min_separation=min_sep,
        separation_pair=(int(i[p]), int(j[p])),
        separation_time=float(times[k]),
        min_clearance=clearance,
        recommended_margin=recommended_margin(max_error, radius, height),
        violations=tuple(violations),
        compute_time_s=time.perf_counter() - started,
    )
