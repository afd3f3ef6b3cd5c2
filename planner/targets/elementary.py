"""Elementary transformations (docs/model.md section 2): rotate the start about its centroid or
about one robot, then translate it; every distance is kept, so the goals are as far apart as the
starts."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from planner.errors import InvalidInputError
from planner.targets.registry import TargetInput, TargetPoints, target_kind
from planner.transforms import rotate, rotate_about_robot, translate


@dataclass(frozen=True)
class ElementaryTarget:
    """Rotate by ``rotate`` (rad) about the centroid or robot ``about``, then translate (m)."""

    rotate: float = 0.0
    about: int | Literal["centroid"] = "centroid"
    translate: tuple[float, float] = (0.0, 0.0)


@target_kind(ElementaryTarget, "elementary")
def elementary_target(target: ElementaryTarget, given: TargetInput) -> TargetPoints:
    p = given.start
    if target.about == "centroid":
        q = rotate(p, target.rotate)
    else:
        q = rotate_about_robot(p, target.rotate, int(target.about))
    if target.about != "centroid" and any(target.translate):
        raise InvalidInputError(
            "target.elementary.translate", "a pivot robot stays fixed, so it cannot translate"
        )
    return TargetPoints(translate(q, np.asarray(target.translate)))


__all__ = ["ElementaryTarget", "elementary_target"]
