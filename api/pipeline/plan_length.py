"""The longest plan the product makes: ``FORMATION_MAX_PLAN_S`` [3,600 s, an hour], read in
every entry point that plans (service, CLI, batch, jobs): a Crazyflie flies about 7 min on
a battery, and an hour is long for any formation change. Goals that no plan reaches within it
are refused before planning, a 422 naming ``target`` with the least time any plan would take
(:func:`planner.transformation.check_plan_length`): no swarm flies such a plan, and planning it
would only spend the request's time limit."""

from __future__ import annotations

import math
import os

ENV = "FORMATION_MAX_PLAN_S"
DEFAULT_MAX_PLAN_S = 3_600.0


def max_plan_s() -> float:
    """The configured bound (s; the environment's when it is a positive number, else the
    default)."""
    raw = os.environ.get(ENV, "").strip()
    try:
        value = float(raw) if raw else DEFAULT_MAX_PLAN_S
    except ValueError:
        return DEFAULT_MAX_PLAN_S
    return value if math.isfinite(value) and value > 0 else DEFAULT_MAX_PLAN_S


__all__ = ["DEFAULT_MAX_PLAN_S", "ENV", "max_plan_s"]
