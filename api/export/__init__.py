"""Export of a smooth plan (:class:`planner.smooth.Trajectory`) to files other tools read, one
module per format, each registered in :data:`FORMATS` (:mod:`api.export.base`): Crazyswarm's
``uav_trajectory`` CSV per robot (:mod:`api.export.crazyswarm`), a sampled CSV of positions,
velocities and accelerations (:mod:`api.export.samples`), the contract's own trajectory object
as JSON (:mod:`api.export.json_`). Pure functions from a trajectory to text; no I/O here: the
pipeline (:func:`api.pipeline.export.export`) parses, certifies, refits and warns, the CLI and
the route write or send.

A new format: a module here with one ``@register_format`` writer, its import below, its name in
``ExportRequest.format`` (api/contract/schemas.py) and a line in docs/contract.md.
"""

from __future__ import annotations

from api.export import crazyswarm, json_, samples
from api.export.base import FORMATS, ExportFormat, ExportOptions, register_format

__all__ = [
    "FORMATS",
    "ExportFormat",
    "ExportOptions",
    "crazyswarm",
    "json_",
    "register_format",
    "samples",
]
