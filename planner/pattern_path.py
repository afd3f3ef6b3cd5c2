"""The path of method 1's pattern through its primitives (docs/model.md section 3): a value type
that the macroscopic transformation makes (:mod:`planner.macroscopic`), a :class:`Problem` may
carry (``Problem.pattern``) and method 1's own planner runs (:mod:`planner.trajectory.pattern`).

Robot i is at ``(h + s_x*cos(phi + i*theta), k + s_y*sin(phi + i*theta))`` in the pattern's
plane; a pattern placed in space (:mod:`planner.placement`) moves in its plane, placed: the
placement is rigid, so the path keeps its shape, its speeds and its accelerations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner._types import FloatArray
from planner.formation import ellipse_positions
from planner.placement import Placement


@dataclass(frozen=True)
class PatternState:
    """Primitives of the pattern at one instant: phi (rad), s_x, s_y (m)."""

    phi: float
    s_x: float
    s_y: float


@dataclass(frozen=True)
class MacroscopicPath:
    """A continuous path through the primitives: linear in ``(phi, s_x, s_y)`` between keyframes.

    ``keyframes`` are the states at the phase boundaries (start, rotated, deflated, corrected).
    ``placement``: where the pattern's plane is in space (None: the plane itself).
    """

    n: int
    theta: float
    centroid: tuple[float, float]
    keyframes: tuple[PatternState, ...]
    placement: Placement | None = None

    @property
    def phases(self) -> int:
        return len(self.keyframes) - 1

    def state_at(self, phase: int, u: float) -> PatternState:
        a, b = self.keyframes[phase], self.keyframes[phase + 1]
        return PatternState(
            a.phi + u * (b.phi - a.phi), a.s_x + u * (b.s_x - a.s_x), a.s_y + u * (b.s_y - a.s_y)
        )

    def positions(self, state: PatternState) -> FloatArray:
        """Robot positions (n, 2) m in ``state``, or (n, 3) placed in space."""
        angles = state.phi + np.arange(self.n) * self.theta
        flat = ellipse_positions(angles, state.s_x, state.s_y, self.centroid)
        return flat if self.placement is None else self.placement.lift(flat)

    def sample_phase(self, phase: int, u: FloatArray) -> FloatArray:
        """Positions (len(u), n, D) at parameters ``u`` in [0, 1] of ``phase``."""
        return np.stack([self.positions(self.state_at(phase, float(x))) for x in u])

    @property
    def goals(self) -> FloatArray:
        return self.positions(self.keyframes[-1])


__all__ = ["MacroscopicPath", "PatternState"]
