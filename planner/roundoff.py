"""How far below 2R (between robots) or R (to an obstacle) a computed distance may fall and
still count: the round-off of the arithmetic that measured it, never a planner's shortfall.

A distance is computed from coordinates of magnitude up to ``scale`` (m): differences of two
coordinates, then a closest-approach or polynomial evaluation of a few operations. Each operation
rounds by at most half an ulp of the numbers it handles, which are no larger than a small multiple
of ``scale``, so the computed distance is within a few dozen ulps of ``scale`` of the true one.
:data:`ROUNDOFF_ULPS` of them is what every check allows (docs/model.md section 6): for
coordinates within 10 km that is 1.5e-10 m, at any radius.
"""

from __future__ import annotations

import numpy as np

from planner._types import FloatArray

#: Units in the last place (of ``scale``) a computed distance may fall short by.
ROUNDOFF_ULPS = 64


def roundoff(scale: float) -> float:
    """Round-off (m) allowed on a distance computed from coordinates up to ``scale`` (m) in
    magnitude: ``ROUNDOFF_ULPS * eps * scale``, eps = 2**-52."""
    return ROUNDOFF_ULPS * float(np.finfo(np.float64).eps) * abs(float(scale))


def coordinate_scale(*arrays: FloatArray, radius: float) -> float:
    """The magnitude (m) of the coordinates a distance check handles: the largest absolute
    coordinate of ``arrays`` plus 2R (the distance itself)."""
    top = max((float(np.abs(a).max(initial=0.0)) for a in arrays), default=0.0)
    return top + 2.0 * radius


def separation_floor(radius: float, scale: float) -> float:
    """Smallest computed pair distance (m) accepted as 2R: ``2R - roundoff(scale)``."""
    return 2.0 * radius - roundoff(scale)


def clearance_floor(radius: float, scale: float) -> float:
    """Smallest computed robot-to-obstacle distance (m) accepted as R: ``R - roundoff(scale)``."""
    return radius - roundoff(scale)
