"""The paper's Figure 5 study: time to transform a polygon into a line vs n, for both methods.

For every n the product plans the transformation with its own methods, exactly as for a request
(:func:`planner.transformation.plan_transformation`): method 1 with a
:class:`~planner.targets.MacroscopicTarget` (shaping radii ``("auto", 0)``, rotation and
corrective rotation "auto", timed by the ``formation`` planner) and method 2 with a
:class:`~planner.targets.MobiusTarget` (circle to line, exact, magnification "auto",
timed by the cheapest certified planner). Two times are reported per n and method:

* the **plan makespan**: the certified plan's duration (s), the product's own answer;
* the **simulated time**: the particle simulator (:func:`sim.scenes.scripted.run_legs`) runs the
  slots along that plan and the robots follow on springs; the time until every robot is within
  ``settle_tol * R`` of its final slot (s of simulated time).

Both methods use the same robots, formation radius and slot limits, so their times are comparable
with each other (not with the paper's Processing/Traer seconds).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim.scenes.macroscopic import macroscopic_to_line
from sim.scenes.mobius import mobius_to_line
from sim.scenes.scripted import Leg, run_legs
from sim.scenes.swarm import SwarmParams

logger = logging.getLogger(__name__)

#: The paper's averages (its simulator's seconds).
PAPER_MEAN_METHOD1 = 20.35
PAPER_MEAN_METHOD2 = 21.40

#: Called after each (n, method) run with a short label, e.g. "n=7 method 2" (progress bars).
StudyProgress = Callable[[str], None]


@dataclass(frozen=True)
class MethodRun:
    """One method at one n: the product's plan and its simulation (times in s, distances in m)."""

    planner: str
    plan_makespan: float
    sim_time: float
    completed: bool
    min_separation: float
    details: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        def clean(x: float) -> float | None:
            return x if math.isfinite(x) else None

        return {
            "planner": self.planner,
            "plan_makespan": self.plan_makespan,
            "sim_time": self.sim_time,
            "completed": self.completed,
            "min_separation": clean(self.min_separation),
            **self.details,
        }


@dataclass(frozen=True)
class Fig5Row:
    """One n: both methods."""

    n: int
    method1: MethodRun
    method2: MethodRun


@dataclass(frozen=True)
class Fig5Result:
    """All rows and the per-method averages (s)."""

    rows: tuple[Fig5Row, ...]
    params: SwarmParams

    @property
    def ns(self) -> list[int]:
        return [r.n for r in self.rows]

    def sim_times(self, method: int) -> list[float]:
        """Simulated times (s) of method 1 or 2, one per n."""
        return [self._run(r, method).sim_time for r in self.rows]

    def makespans(self, method: int) -> list[float]:
        """Plan makespans (s) of method 1 or 2, one per n."""
        return [self._run(r, method).plan_makespan for r in self.rows]

    @staticmethod
    def _run(row: Fig5Row, method: int) -> MethodRun:
        if method not in (1, 2):
            raise ValueError(f"method must be 1 or 2, got {method!r}")
        return row.method1 if method == 1 else row.method2

    def mean_sim_time(self, method: int) -> float:
        return float(np.mean(self.sim_times(method)))

    def mean_makespan(self, method: int) -> float:
        return float(np.mean(self.makespans(method)))

    def to_dict(self) -> dict[str, object]:
        p = self.params
        return {
            "units": "seconds (plan makespan: the product's plan; sim time: simulated); metres",
            "params": {
                "robot_radius": p.radius,
                "planning_radius": p.planning_radius,
                "formation_radius": p.formation_radius,
                "slot_speed": p.slot_speed,
                "slot_accel": p.slot_accel,
                "margin": p.margin,
                "dt": p.dt,
                "settle_tol_in_R": p.settle_tol,
            },
            "n": self.ns,
            "method1_sim_time": self.sim_times(1),
            "method1_plan_makespan": self.makespans(1),
            "method2_sim_time": self.sim_times(2),
            "method2_plan_makespan": self.makespans(2),
            "mean_method1_sim_time": self.mean_sim_time(1),
            "mean_method1_plan_makespan": self.mean_makespan(1),
            "mean_method2_sim_time": self.mean_sim_time(2),
            "mean_method2_plan_makespan": self.mean_makespan(2),
            "paper_mean_method1": PAPER_MEAN_METHOD1,
            "paper_mean_method2": PAPER_MEAN_METHOD2,
            "rows": [
                {"n": r.n, "method1": r.method1.to_dict(), "method2": r.method2.to_dict()}
                for r in self.rows
            ],
        }

    def table(self) -> str:
        """A plain-text table: n, then plan makespan and simulated time (s) of each method."""
        head = (
            f"{'n':>3}  {'m1 plan [s]':>11}  {'m1 sim [s]':>10}  "
            f"{'m2 plan [s]':>11}  {'m2 sim [s]':>10}  notes"
        )
        lines = [head]
        for r in self.rows:
            notes = []
            if r.method1.details.get("inflated"):
                notes.append(f"m1 inflates s_x to {r.method1.details['s_x_line']:.2f} m")
            notes.append(f"m2 line half-length {r.method2.details['line_half_length']:.2f} m")
            notes.append(f"m2 {r.method2.planner}")
            lines.append(
                f"{r.n:>3}  {r.method1.plan_makespan:>11.2f}  {r.method1.sim_time:>10.2f}  "
                f"{r.method2.plan_makespan:>11.2f}  {r.method2.sim_time:>10.2f}  "
                + "; ".join(notes)
            )
        lines.append(
            f"avg  {self.mean_makespan(1):>11.2f}  {self.mean_sim_time(1):>10.2f}  "
            f"{self.mean_makespan(2):>11.2f}  {self.mean_sim_time(2):>10.2f}"
        )
        lines.append(
            f"paper {'':>11}  {PAPER_MEAN_METHOD1:>9.2f}  {'':>11}  {PAPER_MEAN_METHOD2:>10.2f}"
        )
        return "\n".join(lines)


def _simulate(scene: str, leg: Leg, p: SwarmParams, max_steps: int | None) -> MethodRun:
    run = run_legs(scene, [leg], (), p, max_steps=max_steps)
    if not run.completed:
        logger.warning("%s: the simulation hit the step cap", scene)
    return MethodRun(
        planner=leg.planner,
        plan_makespan=leg.makespan,
        sim_time=run.time_taken,
        completed=run.completed,
        min_separation=run.min_separation,
        details=leg.details,
    )


def run_fig5(
    ns: Iterable[int] = range(3, 26),
    params: SwarmParams | None = None,
    *,
    max_steps: int | None = None,
    progress: StudyProgress | None = None,
) -> Fig5Result:
    """Plan and simulate both methods' polygon-to-line transformation for every n in ``ns``.

    Raises :class:`sim.scenes.scripted.UncertifiedPlanError` when the product finds no certified
    plan (robots too large for the polygon, say)."""
    p = params or SwarmParams(radius=0.05)
    rows = []
    for n in ns:
        leg1, _ = macroscopic_to_line(int(n), p)
        run1 = _simulate(f"method 1, n = {n}", leg1, p, max_steps)
        if progress is not None:
            progress(f"n={n} method 1")
        leg2, _ = mobius_to_line(int(n), p)
        run2 = _simulate(f"method 2, n = {n}", leg2, p, max_steps)
        if progress is not None:
            progress(f"n={n} method 2")
        rows.append(Fig5Row(int(n), run1, run2))
        logger.info(
            "n = %d: method 1 plan %.2f s, sim %.2f s; method 2 plan %.2f s, sim %.2f s",
            n,
            run1.plan_makespan,
            run1.sim_time,
            run2.plan_makespan,
            run2.sim_time,
        )
    return Fig5Result(tuple(rows), p)


def write_fig5(result: Fig5Result, out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``fig5.json`` and ``fig5.png`` into ``out_dir``; returns both paths."""
    from sim.plotting import plot_fig5

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    json_path = out / "fig5.json"
    json_path.write_text(json.dumps(result.to_dict(), indent=2))
    png_path = plot_fig5(
        result.ns,
        (result.sim_times(1), result.sim_times(2)),
        (result.makespans(1), result.makespans(2)),
        out / "fig5.png",
        paper=(PAPER_MEAN_METHOD1, PAPER_MEAN_METHOD2),
    )
    return json_path, png_path
