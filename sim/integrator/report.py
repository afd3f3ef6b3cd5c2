"""The integrator's report and its tolerance policy (docs/model.md section 7.1), shared by the
exact per-segment validation (:mod:`sim.integrator.exact`) and the tests' stepping reference
(``tests/stepping_reference.py``)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

#: Relative round-off slack on the plan (reference) checks.
REF_TOL = 1e-6
#: Relative slack on the tracked trajectory's separation and clearance.
TRACK_TOL = 1e-3


@dataclass(frozen=True)
class ValidationReport:
    """Outcome of :func:`sim.integrator.simulate_plan` and
    :func:`sim.integrator.simulate_trajectory`. Distances in m, speeds in m/s, accelerations in
    m/s^2, times in s."""

    ok: bool
    tracking_error: float
    min_separation: float
    reference_min_separation: float
    min_clearance: float
    reference_min_clearance: float
    max_speed: float
    plan_max_speed: float
    max_accel: float
    saturated_fraction: float
    arrived: bool
    final_goal_error: float
    goal_error: float
    start_error: float
    dt: float
    steps: int
    settle_time: float
    violations: tuple[str, ...]
    #: The deadline passed before the run finished; the report then judges nothing.
    timed_out: bool = False

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready dict (``inf`` clearance becomes ``None``)."""
        d = asdict(self)
        d["violations"] = list(self.violations)
        for key, value in d.items():
            if isinstance(value, float) and not math.isfinite(value):
                d[key] = None
        return d
