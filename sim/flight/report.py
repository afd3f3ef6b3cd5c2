"""What a flight found (:func:`sim.flight.fly`): per vehicle and for the swarm, and the safety
margin the plan should have been made with.

The margin: a vehicle that stays within e of its reference keeps ``2(R + m) - 2e`` from another
whose reference is ``2(R + m)`` away, and ``R + m - e`` from an obstacle its reference keeps
``R + m`` from, so ``m >= e`` keeps 2R and R. A plan made with a margin is not the same plan
(longer paths, other timing), so its own tracking error differs a little; the recommendation
adds :data:`MARGIN_FACTOR` and :data:`MARGIN_EXTRA` on top of the error measured:
``m = 1.25 e + 0.01 m``, rounded up to the millimetre.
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


def recommended_margin(max_tracking_error: float) -> float:
    """``robot.margin`` (m) for a plan whose vehicles track within ``max_tracking_error`` m."""
    m = MARGIN_FACTOR * max_tracking_error + MARGIN_EXTRA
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
    the plan's ``margin``) horizontally at every step, every vehicle kept R from every
    obstacle, and every vehicle ended within :data:`GOAL_TOL` of its goal; ``violations`` say
    which failed. ``min_separation`` m between ``separation_pair`` at ``separation_time`` s;
    ``min_clearance`` m (infinite without obstacles); ``flown_s`` the simulated time (the
    plan's ``makespan`` plus settling); ``compute_time_s`` the wall time it took and
    ``compute_cpu_s`` the CPU time of flying the vehicles (summed over processes: on an idle
    machine with k cores and k workers the wall time is about this over k)."""

    ok: bool
    vehicle: str
    radius: float
    margin: float
    altitude: float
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
