"""Export of a smooth plan (:class:`planner.smooth.Trajectory`) to files other tools read:
Crazyswarm's ``uav_trajectory`` CSV per robot (:mod:`api.export.crazyswarm`), a sampled CSV of
positions, velocities and accelerations (:mod:`api.export.samples`), or the contract's own
trajectory object as JSON. Pure functions from a trajectory to text; no I/O here: the pipeline
(:func:`api.pipeline.export.export`) parses, refits and warns, the CLI and the route write or send.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from api.export.crazyswarm import crazyswarm_files
from api.export.samples import samples_files
from planner.smooth import Trajectory


@dataclass(frozen=True)
class ExportOptions:
    """``altitude`` m (Crazyswarm's constant z), ``dt`` s (the sampled CSV's step)."""

    altitude: float = 1.0
    dt: float = 0.1


Exporter = Callable[[Trajectory, ExportOptions], dict[str, str]]

#: Format name -> the files (name -> text) it writes; ``json`` is added by the pipeline, which
#: owns the contract's encoding of a trajectory.
EXPORTERS: dict[str, Exporter] = {
    "crazyswarm": lambda trajectory, options: crazyswarm_files(trajectory, options.altitude),
    "csv": lambda trajectory, options: samples_files(trajectory, options.dt),
}

__all__ = ["EXPORTERS", "ExportOptions", "Exporter"]
