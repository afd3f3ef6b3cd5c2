""":class:`TransformPlan`, the answer of ``POST /transform`` with its arrays as numpy arrays."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray


def _array(value: Any, shape_tail: tuple[int, ...] = ()) -> NDArray[np.float64]:
    if value is None:
        return np.empty((0, *shape_tail))
    return np.asarray(value, dtype=float)


@dataclass(frozen=True)
class TransformPlan:
    """A plan answer: ``goals`` (N, 2) m, ``assignment`` (N,), ``times`` (K+1,) s, ``waypoints``
    (K+1, N, 2) m (empty arrays when the status has no plan); ``raw`` is the JSON as received."""

    status: str
    reason: str | None
    case: int | None
    goals: NDArray[np.float64]
    assignment: NDArray[np.int64]
    times: NDArray[np.float64]
    waypoints: NDArray[np.float64]
    metrics: dict[str, Any] = field(default_factory=dict)
    validation: dict[str, Any] = field(default_factory=dict)
    solver: dict[str, Any] = field(default_factory=dict)
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @staticmethod
    def from_json(data: dict[str, Any]) -> TransformPlan:
        assignment = data.get("assignment")
        return TransformPlan(
            status=str(data["status"]),
            reason=data.get("reason"),
            case=data.get("case"),
            goals=_array(data.get("goals"), (2,)),
            assignment=np.asarray(assignment if assignment is not None else [], dtype=np.int64),
            times=_array(data.get("times")),
            waypoints=_array(data.get("waypoints"), (0, 2)),
            metrics=dict(data.get("metrics") or {}),
            validation=dict(data.get("validation") or {}),
            solver=dict(data.get("solver") or {}),
            raw=data,
        )

    def to_json(self) -> dict[str, Any]:
        """The plan fields ``POST /validate`` reads: ``times``, ``waypoints`` and ``goals``."""
        return {
            "times": self.times.tolist(),
            "waypoints": self.waypoints.tolist(),
            "goals": self.goals.tolist(),
        }
