"""The conversion of each target kind's schema (:data:`api.contract.schemas.Target`) to its
planner target (:mod:`planner.targets`): one function per kind, registered by its schema's type
with :func:`converts`, so :func:`target_from_schema` knows no kind by name. The polygon's
primitives (a start or a target given as a polygon) are :func:`formation_from_schema`'s.

Adding a kind: its schema in :mod:`api.contract.schemas` (a ``<Kind>Spec`` in the ``Target``
union) and its conversion here, besides its planner module (``planner/targets/``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
from pydantic import BaseModel

from api.contract import schemas as s
from planner._types import FloatArray
from planner.errors import InvalidInputError
from planner.formation import Formation
from planner.mobius import MobiusMap
from planner.targets import (
    ElementaryTarget,
    MacroscopicTarget,
    MobiusTarget,
    PointsTarget,
    Target,
)

S = TypeVar("S", bound=BaseModel)
Converter = Callable[[Any], Target]

#: Schema type -> its conversion to a planner target.
CONVERTERS: dict[type[BaseModel], Converter] = {}


def converts(spec: type[S]) -> Callable[[Callable[[S], Target]], Callable[[S], Target]]:
    """Decorator registering the conversion of ``spec`` (a target schema) to a planner target."""

    def wrap(fn: Callable[[S], Target]) -> Callable[[S], Target]:
        CONVERTERS[spec] = fn
        return fn

    return wrap


def target_from_schema(spec: BaseModel) -> Target:
    """The planner target of a validated target schema; InvalidInputError for semantic errors."""
    convert = CONVERTERS.get(type(spec))
    if convert is None:
        raise InvalidInputError("target", "unknown target kind")
    return convert(spec)


def formation_from_schema(p: s.PolygonParams, field: str = "start.polygon") -> Formation:
    """The formation of polygon primitives (angles in degrees at the edge, radians inside);
    InvalidInputError names ``field``'s member."""
    try:
        return Formation(
            n=p.n,
            radius=p.radius,
            elongation=p.elongation,
            orientation=math.radians(p.orientation_deg),
            centroid=(p.centroid[0], p.centroid[1]),
            theta=None if p.theta_deg is None else math.radians(p.theta_deg),
        )
    except InvalidInputError as exc:
        raise InvalidInputError(exc.field.replace("start.polygon", field), exc.reason) from None


def points_array(rows: list[list[float]], field: str) -> FloatArray:
    """Rows of [x, y] or [x, y, z] as an (N, D) array; InvalidInputError names the first row
    whose dimension differs from row 0's."""
    width = len(rows[0]) if rows else 2
    for k, row in enumerate(rows):
        if len(row) != width:
            raise InvalidInputError(
                f"{field}[{k}]",
                f"has {len(row)} coordinates, row 0 has {width}: every point of a request has "
                "the same dimension",
            )
    return np.asarray(rows, dtype=float).reshape(len(rows), width)


@converts(s.PointsSpec)
def _points(t: s.PointsSpec) -> Target:
    return PointsTarget(points_array(t.points, "target.points"))


@converts(s.PolygonSpec)
def _polygon(t: s.PolygonSpec) -> Target:
    return PointsTarget(formation_from_schema(t.polygon, "target.polygon").positions())


@converts(s.ElementarySpec)
def _elementary(t: s.ElementarySpec) -> Target:
    e = t.elementary
    return ElementaryTarget(math.radians(e.rotate_deg), e.about, (e.translate[0], e.translate[1]))


@converts(s.MacroscopicSpec)
def _macroscopic(t: s.MacroscopicSpec) -> Target:
    m = t.macroscopic
    rot = "auto" if m.rotation_deg == "auto" else math.radians(m.rotation_deg)
    if m.corrective_rotation == "auto":
        corr: float | str | None = "auto"
    elif m.corrective_rotation == "none":
        corr = None
    else:
        corr = math.radians(m.corrective_rotation)
    return MacroscopicTarget((m.shaping_radii[0], m.shaping_radii[1]), rot, corr)  # type: ignore[arg-type]


def _complex(v: list[float]) -> complex:
    return complex(v[0], v[1])


@converts(s.MobiusSpec)
def _mobius(t: s.MobiusSpec) -> Target:
    mp = t.mobius
    coeffs = None
    if mp.coefficients is not None:
        c = mp.coefficients
        coeffs = MobiusMap(_complex(c.a), _complex(c.b), _complex(c.c), _complex(c.d))
    elif mp.map == "custom":
        raise InvalidInputError("target.mobius.coefficients", "required when map is 'custom'")
    angle = None if mp.line_angle_deg is None else math.radians(mp.line_angle_deg)
    return MobiusTarget(
        mp.map, mp.variant, mp.magnification, coeffs, mp.line_offset, mp.margin, angle
    )


__all__ = ["CONVERTERS", "converts", "formation_from_schema", "points_array", "target_from_schema"]
