""":class:`TransformPlan`, the answer of ``POST /transform`` with its arrays as numpy arrays, and
:class:`Trajectory`, a smooth plan's curves."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def _array(value: Any, shape_tail: tuple[int, ...] = ()) -> FloatArray:
    if value is None:
        return np.empty((0, *shape_tail))
    return np.asarray(value, dtype=float)


def _list_or_none(value: NDArray[Any]) -> list[Any] | None:
    """An array as JSON lists; an empty one (the answer had none) as None."""
    return None if value.size == 0 else value.tolist()


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A smooth plan's curves (the contract's ``trajectory``): N robots on P shared pieces.
    Piece p lasts ``durations[p]`` s and starts at ``time_origin + sum(durations[:p])``; on it
    robot i is at ``sum_k coefficients[p, i, axis, k] * tau**k`` for the local time tau
    (monomials, ascending). Shapes: durations (P,), coefficients (P, N, 2, degree + 1)."""

    degree: int
    durations: FloatArray
    coefficients: FloatArray
    time_origin: float = 0.0
    basis: str = "monomial"

    @staticmethod
    def from_json(data: dict[str, Any]) -> Trajectory:
        return Trajectory(
            degree=int(data["degree"]),
            durations=np.asarray(data["durations"], dtype=float),
            coefficients=np.asarray(data["coefficients"], dtype=float),
            time_origin=float(data.get("time_origin", 0.0)),
            basis=str(data.get("basis", "monomial")),
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "basis": self.basis,
            "degree": self.degree,
            "time_origin": self.time_origin,
            "durations": self.durations.tolist(),
            "coefficients": self.coefficients.tolist(),
        }

    @property
    def n(self) -> int:
        """Robots."""
        return int(self.coefficients.shape[1])

    @property
    def breakpoints(self) -> FloatArray:
        """Start and end of every piece, (P+1,) s."""
        return self.time_origin + np.concatenate([[0.0], np.cumsum(self.durations)])

    @property
    def makespan(self) -> float:
        return float(np.sum(self.durations))

    def positions(self, t: Any) -> FloatArray:
        """Every robot at the times ``t`` (M,): (M, N, 2) m; at rest before the first piece and
        after the last."""
        times = np.atleast_1d(np.asarray(t, dtype=float))
        edges = self.breakpoints
        piece = np.clip(np.searchsorted(edges, times, side="right") - 1, 0, len(self.durations) - 1)
        tau = np.clip(times - edges[piece], 0.0, self.durations[piece])
        coefficients = self.coefficients[piece]  # (M, N, 2, d+1)
        out = np.zeros(coefficients.shape[:3])
        for k in range(coefficients.shape[3] - 1, -1, -1):  # Horner's rule in local time
            out = out * tau[:, None, None] + coefficients[..., k]
        return out


#: The plan fields this class holds; any other field of an answer is kept as it came.
_FIELDS = (
    "id", "status", "reason", "field", "case", "goals", "assignment", "assignment_method",
    "times", "waypoints", "trajectory", "metrics", "validation", "certificate", "solver",
    "details", "queue_wait_s", "warnings",
)  # fmt: skip


@dataclass(frozen=True, eq=False)
class TransformPlan:
    """A plan answer: ``goals`` (N, 2) m, ``assignment`` (N,), ``times`` (K+1,) s, ``waypoints``
    (K+1, N, 2) m (empty arrays when the status has no plan), the smooth plan's ``trajectory``
    (None for a linear plan), the exact ``certificate`` and the integrator's ``validation`` (the
    contract's JSON objects, empty when absent) and ``warnings``; ``raw`` is the JSON as received.

    ``to_json()`` is the plan as the service wrote it, so it can be sent back as it is to
    ``validate`` and ``export``; two plans are equal when their ``to_json()`` are."""

    status: str
    reason: str | None
    case: int | None
    goals: FloatArray
    assignment: NDArray[np.int64]
    times: FloatArray
    waypoints: FloatArray
    metrics: dict[str, Any] = dataclasses.field(default_factory=dict)
    validation: dict[str, Any] = dataclasses.field(default_factory=dict)
    solver: dict[str, Any] = dataclasses.field(default_factory=dict)
    raw: dict[str, Any] = dataclasses.field(default_factory=dict, repr=False)
    trajectory: Trajectory | None = None
    certificate: dict[str, Any] = dataclasses.field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    details: dict[str, Any] = dataclasses.field(default_factory=dict)
    id: str | None = None
    field: str | None = None
    assignment_method: str | None = None
    queue_wait_s: float | None = None

    @property
    def ok(self) -> bool:
        """Certified and validated: safe to execute."""
        return self.status == "ok"

    @staticmethod
    def from_json(data: dict[str, Any]) -> TransformPlan:
        assignment = data.get("assignment")
        trajectory = data.get("trajectory")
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
            trajectory=None if trajectory is None else Trajectory.from_json(trajectory),
            certificate=dict(data.get("certificate") or {}),
            warnings=tuple(data.get("warnings") or ()),
            details=dict(data.get("details") or {}),
            id=data.get("id"),
            field=data.get("field"),
            assignment_method=data.get("assignment_method"),
            queue_wait_s=data.get("queue_wait_s"),
        )

    def to_json(self) -> dict[str, Any]:
        """The plan as JSON values: every field of the answer (those this class does not know
        as they came), the arrays from this plan's own, so ``from_json(p.to_json())`` equals
        ``p`` and an answer survives ``from_json`` and ``to_json`` unchanged."""
        out = {k: v for k, v in self.raw.items() if k not in _FIELDS}
        out.update(
            id=self.id,
            status=self.status,
            reason=self.reason,
            field=self.field,
            case=self.case,
            goals=_list_or_none(self.goals),
            assignment=_list_or_none(self.assignment),
            assignment_method=self.assignment_method,
            times=_list_or_none(self.times),
            waypoints=_list_or_none(self.waypoints),
            trajectory=None if self.trajectory is None else self.trajectory.to_json(),
            metrics=dict(self.metrics),
            validation=dict(self.validation) or None,
            certificate=dict(self.certificate) or None,
            solver=dict(self.solver) or None,
            details=dict(self.details),
            queue_wait_s=self.queue_wait_s,
            warnings=list(self.warnings),
        )
        return out

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TransformPlan):
            return NotImplemented
        return self.to_json() == other.to_json()

    __hash__ = None  # type: ignore[assignment]
