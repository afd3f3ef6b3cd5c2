"""The contract's own trajectory object (docs/contract.md) as ``trajectory.json``."""

from __future__ import annotations

from api.contract.convert import trajectory_schema
from api.contract.encode import encode
from api.export.base import ExportOptions, register_format
from planner.smooth import Trajectory

FILE_NAME = "trajectory.json"


@register_format("json", "trajectory.json: the plan's trajectory object", (FILE_NAME,))
def json_files(trajectory: Trajectory, options: ExportOptions) -> dict[str, str]:
    return {FILE_NAME: encode(trajectory_schema(trajectory), indent=2) + "\n"}
