"""The target kinds' registry: a kind is a frozen dataclass (what the request says) and a function
that makes its target points from the start, in its own module, added with :func:`target_kind`.

``resolve_goals`` (:mod:`planner.transformation`) looks the kind up by the target's type, so it
knows no kind by name. A kind also says which assignment is the default for it: ``min_sum`` for
explicit points (anyone may take any goal), ``keep`` for a method's own goals (robot i takes the
slot the method made for it).

Adding a kind: one module with its dataclass and a ``@target_kind`` function, imported in
``planner/targets/__init__.py`` and added to its ``Target`` union; at the edge, its schema in
``api/contract/schemas.py`` and its conversion in ``api/contract/targets.py``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

from planner._types import FloatArray
from planner.errors import InvalidInputError
from planner.formation import Formation
from planner.mobius import MobiusResult
from planner.pattern_path import MacroscopicPath


@dataclass(frozen=True)
class TargetInput:
    """What a kind makes its target points from: the starts ``(N, 2)`` m, the start's polygon
    primitives when the start was given as one, the robot radius R (m, the planned one: body plus
    margin), and a ``time.monotonic()`` deadline for kinds whose goals take long to make."""

    start: FloatArray
    start_formation: Formation | None
    robot_radius: float
    deadline: float | None = None


@dataclass(frozen=True)
class TargetPoints:
    """A kind's target points ``(N, 2)`` m in its own order (slot i for robot i when the
    assignment is ``keep``), what it reports (``details``), and what it made them from: method
    1's path, method 2's map (what undoes the goals exactly), warnings in words."""

    points: FloatArray
    details: dict[str, Any] = field(default_factory=dict)
    path: MacroscopicPath | None = None
    mobius: MobiusResult | None = None
    warnings: tuple[str, ...] = ()


K = TypeVar("K")


@dataclass(frozen=True)
class TargetKind:
    name: str
    cls: type
    points: Callable[[Any, TargetInput], TargetPoints]
    #: The assignment when the request names none.
    assignment: str = "keep"


TARGET_KINDS: dict[type, TargetKind] = {}


def target_kind(
    cls: type[K], name: str, assignment: str = "keep"
) -> Callable[[Callable[[K, TargetInput], TargetPoints]], Callable[[K, TargetInput], TargetPoints]]:
    """Decorator adding the function that makes ``cls`` targets' points to the registry, under
    ``name`` (the request's key for the kind), with its default ``assignment``."""

    def wrap(
        fn: Callable[[K, TargetInput], TargetPoints],
    ) -> Callable[[K, TargetInput], TargetPoints]:
        TARGET_KINDS[cls] = TargetKind(name, cls, fn, assignment)
        return fn

    return wrap


def kind_of(target: object) -> TargetKind:
    """The registered kind of ``target``; InvalidInputError (field ``target``) if none is."""
    kind = TARGET_KINDS.get(type(target))
    if kind is None:
        raise InvalidInputError("target", f"unknown target kind {type(target).__name__}")
    return kind


__all__ = ["TARGET_KINDS", "TargetInput", "TargetKind", "TargetPoints", "kind_of", "target_kind"]
