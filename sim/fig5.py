"""The paper's Figure 5 study: time to transform a polygon into a line vs n, for both methods.

Both methods run in the same simulator (:mod:`sim.particles` via :func:`sim.scenes.run_scripted`)
with the same robots, the same formation radius and the same slot speed, so their times are
comparable with each other (not with the paper's Processing/Traer seconds). The time of a run is
the simulated time from the start of the script until every robot is within ``settle_tol * R``
of its final slot.

* Method 1 (:func:`sim.scenes.macroscopic_plan`): rotate by an offset, deflate ``s_y`` to 0
  (inflating ``s_x`` when the line would be too crowded), corrective rotation.
* Method 2 (:func:`sim.scenes.mobius_plan`): circle to line with ``w = i(1-z)/(1+z)``, magnified
  so every gap keeps ``2R(1 + margin)``, straight lines with alternate robots slowed or delayed.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.scenes import SwarmParams, macroscopic_plan, mobius_plan, run_scripted

logger = logging.getLogger(__name__)

#: The paper's averages (its simulator's seconds).
PAPER_MEAN_METHOD1 = 20.35
PAPER_MEAN_METHOD2 = 21.40


@dataclass(frozen=True)
class Fig5Row:
    """One n: times (s, simulated) and what each method did."""

    n: int
    method1_time: float
    method2_time: float
    method1_min_separation: float
    method2_min_separation: float
    method1_info: dict
    method2_info: dict


@dataclass(frozen=True)
class Fig5Result:
    """All rows and the per-method averages (s)."""

    rows: tuple[Fig5Row, ...]
    params: SwarmParams

    @property
    def ns(self) -> list[int]:
        return [r.n for r in self.rows]

    @property
    def method1(self) -> list[float]:
        return [r.method1_time for r in self.rows]

    @property
    def method2(self) -> list[float]:
        return [r.method2_time for r in self.rows]

    @property
    def mean_method1(self) -> float:
        return float(np.mean(self.method1))

    @property
    def mean_method2(self) -> float:
        return float(np.mean(self.method2))

    def to_dict(self) -> dict[str, object]:
        def clean(x):
            return x if not isinstance(x, float) or math.isfinite(x) else None

        return {
            "units": "seconds of simulated time; metres",
            "params": {
                "robot_radius": self.params.radius,
                "formation_radius": self.params.formation_radius,
                "slot_speed": self.params.slot_speed,
                "margin": self.params.margin,
                "dt": self.params.dt,
                "settle_tol_in_R": self.params.settle_tol,
            },
            "n": self.ns,
            "method1_time": self.method1,
            "method2_time": self.method2,
            "mean_method1": self.mean_method1,
            "mean_method2": self.mean_method2,
            "paper_mean_method1": PAPER_MEAN_METHOD1,
            "paper_mean_method2": PAPER_MEAN_METHOD2,
            "rows": [
                {
                    "n": r.n,
                    "method1_time": r.method1_time,
                    "method2_time": r.method2_time,
                    "method1_min_separation": clean(r.method1_min_separation),
                    "method2_min_separation": clean(r.method2_min_separation),
                    "method1": r.method1_info,
                    "method2": r.method2_info,
                }
                for r in self.rows
            ],
        }

    def table(self) -> str:
        """A plain-text table: n, method-1 time, method-2 time (s)."""
        lines = [f"{'n':>3}  {'method 1 [s]':>12}  {'method 2 [s]':>12}  notes"]
        for r in self.rows:
            notes = []
            if r.method1_info.get("inflated"):
                notes.append(f"m1 inflates s_x to {r.method1_info['s_x_line']:.2f} m")
            notes.append(f"m2 line half-length {r.method2_info['line_half_length']:.2f} m")
            lines.append(
                f"{r.n:>3}  {r.method1_time:>12.2f}  {r.method2_time:>12.2f}  {'; '.join(notes)}"
            )
        lines.append(f"avg  {self.mean_method1:>12.2f}  {self.mean_method2:>12.2f}")
        lines.append(f"paper {PAPER_MEAN_METHOD1:>11.2f}  {PAPER_MEAN_METHOD2:>12.2f}")
        return "\n".join(lines)


def run_fig5(
    ns: range | list[int] = range(3, 26),
    params: SwarmParams | None = None,
    *,
    max_steps: int = 40_000,
) -> Fig5Result:
    """Time both methods' polygon-to-line transformation for every n in ``ns``."""
    p = params or SwarmParams(radius=0.05)
    rows = []
    for n in ns:
        phases1, info1 = macroscopic_plan(int(n), p)
        run1 = run_scripted("macroscopic", phases1, (), p, max_steps=max_steps, extra=info1)
        plan2 = mobius_plan(int(n), p)
        run2 = run_scripted("mobius", plan2.phases, (), p, max_steps=max_steps, extra=plan2.info)
        if not (run1.completed and run2.completed):
            logger.warning("n = %d: a run hit the step cap", n)
        rows.append(
            Fig5Row(
                n=int(n),
                method1_time=run1.time_taken,
                method2_time=run2.time_taken,
                method1_min_separation=run1.min_separation,
                method2_min_separation=run2.min_separation,
                method1_info=run1.extra,
                method2_info=run2.extra,
            )
        )
        logger.info("n = %d: method 1 %.2f s, method 2 %.2f s", n, run1.time_taken, run2.time_taken)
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
        result.method1,
        result.method2,
        out / "fig5.png",
        paper=(PAPER_MEAN_METHOD1, PAPER_MEAN_METHOD2),
    )
    return json_path, png_path
