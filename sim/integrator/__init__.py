"""Closed-loop validation of a plan (docs/model.md section 7.1): every robot a PD-controlled
double integrator tracking the plan, checked independently of the certificate.

- :func:`simulate_plan` (waypoint plans) and :func:`simulate_trajectory` (smooth
  :class:`planner.smooth.Trajectory` plans): exact per interval and vectorised over robots
  (:mod:`sim.integrator.exact`, :mod:`sim.integrator.tracking`, :mod:`sim.integrator.checks`);
- :class:`ValidationReport` and the tolerances (:mod:`sim.integrator.report`);
- :mod:`sim.integrator.stepping`: the reference's helpers (:func:`plan_reference`,
  :func:`position_correction`, ...) and ``_simulate_stepping``, the fine time-stepping
  implementation kept as an independent reference for the tests and the benchmark.
"""

from sim.integrator.exact import simulate_plan as simulate_plan_exact
from sim.integrator.exact import simulate_trajectory
from sim.integrator.report import REF_TOL, TRACK_TOL, ValidationReport
from sim.integrator.stepping import (
    _simulate_stepping,
    min_obstacle_clearance,
    min_pair_distance,
    plan_reference,
    position_correction,
)

#: The validation every waypoint plan goes through: exact per interval, pairs judged by their
#: tracked offsets (``simulate_plan_exact`` is the same function, under its former name).
simulate_plan = simulate_plan_exact

__all__ = [
    "REF_TOL",
    "TRACK_TOL",
    "ValidationReport",
    "_simulate_stepping",
    "min_obstacle_clearance",
    "min_pair_distance",
    "plan_reference",
    "position_correction",
    "simulate_plan",
    "simulate_plan_exact",
    "simulate_trajectory",
]
