"""Normalised coordinates for ``min_sum``: each point set centred and scaled to unit RMS radius.

Over perfect matchings ``sum |s_i - g_m(i)|^2 = const - 2 sum s_i . g_m(i)``, so translating or
scaling either set changes every matching's cost by one constant and one positive factor: the
minimisers are the same, and the costs no longer share one dominant term when the goals lie far
away or at another scale (which is what makes the solvers slow and the certificate imprecise).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray


def normalise(points: FloatArray) -> NDArray[np.float64]:
    """Centred at the centroid and scaled to unit RMS radius (a single point stays at 0)."""
    p = np.asarray(points, dtype=np.float64)
    p = p - p.mean(axis=0)
    rms = float(np.sqrt(np.mean(np.sum(p * p, axis=1))))
    return p / rms if rms > 0 else p
