"""What a flight found (:func:`sim.flight.fly`): per vehicle and for the swarm, and the safety
margin the plan should have been made with.

The margin: a vehicle that stays within e of its reference keeps ``2(R + m) - 2e`` from another
whose reference is ``2(R + m)`` away, and ``R + m - e`` from an obstacle its reference keeps
``R + m`` from, so ``m >= e`` keeps 2R and R. A plan made with a margin is not the same plan
(longer paths, other timing), so its own tracking error differs a little; the recommendation
adds :data:`MARGIN_FACTOR` and :data:`MARGIN_EXTRA` on top of the error measured:
``m = 1.25 e + 0.01 m``, rounded up to the millimetre.

In 3D the margin is added to both semi-axes, R and H, and ``m >= e`` is no longer enough for a
pair: the body ellipsoid of semi-axes (R, R, H) grown by a ball of radius e is not inside the one
of (R + m, R + m, H + m) when m = e (along a slanted direction the support grows by less than m).
:func:`covering_margin` is the smallest m for which it is (exact: a one-variable minimum and a
bisection), e in the plane, and the recommendation is ``1.25 m_e + 0.01 m``. Obstacles (prisms:
R horizontally or H above or below) need only ``m >= e``, which ``m_e`` is at least.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

#: How far (m) a vehicle may end from its goal after settling and still be ``ok``.
GOAL_TOL = 0.05
#: The recommended margin: MARGIN_FACTOR * (largest tracking error) + MARGIN_EXTRA (m).
MARGIN_FACTOR = 1.25
MARGIN_EXTRA = 0.01


def support_growth(radius: float, height: float, margin: float) -> float:
    """The least, over directions n, of ``h'(n) - h(n)``: h the support function of the
    ellipsoid of semi-axes (R, R, H), h' that of (R + m, R + m, H + m). With t = the squared
    horizontal part of n, ``h(n) = sqrt(R^2 t + H^2 (1 - t))``; the difference of two such square
    roots has one stationary point in t (where their slopes agree), so the least is at it or at
    t = 0 or 1 (where it is m)."""
    p, q = radius**2, height**2
    big_p, big_q = (radius + margin) ** 2, (height + margin) ** 2

    def growth(t: float) -> float:
        return math.sqrt(big_p * t + big_q * (1 - t)) - math.sqrt(p * t + q * (1 - t))

    candidates = [0.0, 1.0]
    if radius != height:
        rho = (radius + height + 2 * margin) / (radius + height)  # sqrt(L') / sqrt(L) there
        denominator = (big_p - big_q) - rho**2 * (p - q)
        if denominator != 0:
            candidates.append(min(1.0, max(0.0, (rho**2 * q - big_q) / denominator)))
    return min(growth(t) for t in candidates)


def covering_margin(error: float, radius: float, height: float | None = None) -> float:
    """The smallest margin m (m) such that a vehicle within ``error`` m of a reference that
    keeps the grown body apart keeps its body apart: ``error`` in the plane (``height`` None),
    in 3D the least m whose :func:`support_growth` is ``error`` (bisection to 1e-12 m)."""
    if height is None or error <= 0.0:
        return max(0.0, error)
    lo, hi = error, 2.0 * error
    while support_growth(radius, height, hi) < error:
        lo, hi = hi, 2.0 * hi
    while hi - lo > 1e-12:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if support_growth(radius, height, mid) < error else (lo, mid)
    return hi


def recommended_margin(
    max_tracking_error: float, radius: float = 1.0, height: float | None = None
) -> float:
    """``robot.margin`` (m) for a plan whose vehicles track within ``max_tracking_error`` m:
    the body's ``radius`` and (3D) ``height`` decide how much margin covers that error
    (:func:`covering_margin`; in the plane the error itself, whatever the radius)."""
    m = MARGIN_FACTOR * covering_margin(max_tracking_error, radius, height) + MARGIN_EXTRA
    return math.ceil(m * 1000.0 - 1e-9) / 1000.0


@dataclass(frozen=True)
class RobotFlight:
    """One flown vehicle: largest and final (after settling) distance from its reference (m),
    largest tilt from vertical (degrees) and the fraction of steps at which some rotor command
    was outside the rotors' speed range (saturated)."""

    robot: int
    max_tracking_error: float
    final_tracking_error: float
    max_tilt_deg: float
    saturated_fraction: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "max_tracking_error": self.max_tracking_error,
            "final_tracking_error": self.final_tracking_error,
            "max_tilt_deg": self.max_tilt_deg,
            "saturated_fraction": self.saturated_fraction,
        }


@dataclass(frozen=True)
class FlightReport:
    """A flown plan. ``ok``: every pair of vehicles kept 2R (``radius`` R, the body's, without
    the plan's ``margin``) at every step, every vehicle kept R from every obstacle, and every
    vehicle ended within :data:`GOAL_TOL` of its goal; ``violations`` say which failed. A planar
    plan (``height`` None) is flown at ``altitude`` and measured horizontally; a 3D plan
    (``altitude`` None) on its own z, its pairs in the body's ellipsoid metric (``height`` H, the
    body's, z times R / H: ``min_separation`` is in those scaled metres, comparable to 2R) and
    its obstacles as prisms. ``min_separation`` between ``separation_pair`` at
    ``separation_time`` s;
    ``min_clearance`` m (infinite without obstacles); ``flown_s`` the simulated time (the
    plan's ``makespan`` plus settling); ``compute_time_s`` the wall time it took and
    ``compute_cpu_s`` the CPU time of flying the vehicles (summed over processes: on an idle
    machine with k cores and k workers the wall time is about this over k)."""

    ok: bool
    vehicle: str
    radius: float
    height: float | None
    margin: float
    altitude: float | None
    dt: float
    flown_s: float
    makespan: float
    max_tracking_error: float
    per_robot: tuple[RobotFlight, ...]
    min_separation: float
    separation_pair: tuple[int, int]
    separation_time: float
    min_clearance: float
    recommended_margin: float
    violations: tuple[str, ...]
    compute_time_s: float
    compute_cpu_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "vehicle": self.vehicle,
            "radius": self.radius,
            "height": self.height,
            "margin": self.margin,
            "altitude": self.altitude,
            "dt": self.dt,
            "flown_s": self.flown_s,
            "makespan": self.makespan,
            "max_tracking_error": self.max_tracking_error,
            "per_robot": [r.to_dict() for r in self.per_robot],
            "min_separation": self.min_separation,
            "min_separation_over_2R": self.min_separation / (2.0 * self.radius),
            "separation_pair": list(self.separation_pair),
            "separation_time": self.separation_time,
            "min_clearance": self.min_clearance if math.isfinite(self.min_clearance) else None,
            "recommended_margin": self.recommended_margin,
            "violations": list(self.violations),
            "compute_time_s": self.compute_time_s,
            "compute_cpu_s": self.compute_cpu_s,
        }
