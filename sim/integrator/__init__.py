"""Closed-loop validation of a plan (docs/model.md section 7.1): every robot a PD-controlled
double integrator tracking the plan, checked independently of the certificate.

- :func:`simulate_plan` (waypoint plans) and :func:`simulate_trajectory` (smooth
  :class:`planner.smooth.Trajectory` plans): exact per interval and vectorised over robots
  (:mod:`sim.integrator.exact`), by the exact tracking of :mod:`sim.integrator.tracking` (its
  parts: :mod:`.propagation`, :mod:`.bounds`, :mod:`.fallback`, :mod:`.record`) and the pair
  and obstacle checks of :mod:`sim.integrator.checks`;
- the loop itself: the reference of a waypoint plan and the position term of the law
  (:mod:`sim.integrator.law`);
- :class:`ValidationReport` and the tolerances (:mod:`sim.integrator.report`).

The fine time-stepping integrator the exact one is checked against lives with the tests
(``tests/stepping_reference.py``).
"""

from sim.integrator.exact import simulate_plan as simulate_plan_exact
from sim.integrator.exact import simulate_trajectory
from sim.integrator.law import plan_reference, position_correction
from sim.integrator.report import REF_TOL, TRACK_TOL, ValidationReport

#: The validation every waypoint plan goes through: exact per interval, pairs judged by their
#: tracked offsets (``simulate_plan_exact`` is the same function, under its former name).
simulate_plan = simulate_plan_exact

__all__ = [
    "REF_TOL",
    "TRACK_TOL",
    "ValidationReport",
    "plan_reference",
    "position_correction",
    "simulate_plan",
    "simulate_plan_exact",
    "simulate_trajectory",
]
