"""Smooth plans (docs/model.md section 6): piecewise polynomial trajectories of degree <= 7 that
a vehicle can fly, built from a certified linear plan and certified exactly in continuous time.

- :class:`Trajectory`: the value type (shared breakpoints, monomial coefficients, Bézier form).
- :func:`smooth_plan`: one entry point (smoothing.py) over two constructions: stopping at every
  corner of the joint path, safe by argument (:func:`rest_to_rest_plan`, construct.py), and
  parabolic corner blends, faster, kept only if certified (:func:`blend_plan`, blend.py);
  :func:`smooth_certified` the same with the trajectory's certificate, computed once.
- :func:`certify_trajectory`: the independent check, without sampling (certify.py).
- :func:`sample_waypoints`: waypoints through a trajectory that certify as a linear plan, the
  step halved until they do (sampling.py).
"""

from planner.smooth.blend import blend_plan
from planner.smooth.certify import certify_trajectory
from planner.smooth.construct import LAWS, QUINTIC, SEPTIC, TimeLaw, rest_to_rest_plan
from planner.smooth.sampling import sample_waypoints
from planner.smooth.smoothing import smooth_certified, smooth_plan
from planner.smooth.trajectory import MAX_DEGREE, Trajectory

__all__ = [
    "LAWS",
    "MAX_DEGREE",
    "QUINTIC",
    "SEPTIC",
    "TimeLaw",
    "blend_plan",
    "rest_to_rest_plan",
    "Trajectory",
    "certify_trajectory",
    "sample_waypoints",
    "smooth_certified",
    "smooth_plan",
]
