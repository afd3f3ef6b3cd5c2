"""The smooth plan: every robot on piecewise polynomials of degree at most 7, all robots sharing
the piece breakpoints (docs/model.md section 6, "Smooth plans").

Piece p lasts ``durations[p]`` seconds; on it robot i is at
``sum_k coefficients[p, i, :, k] * tau**k`` for local time tau in [0, durations[p]]. That is
exactly one row of Crazyswarm's ``uav_trajectory`` CSV per piece and robot (duration, x^0..x^7,
y^0..y^7, ascending; :meth:`Trajectory.padded_coefficients` pads lower degrees with zeros).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np

from planner._types import FloatArray
from planner.errors import InvalidInputError
from planner.problem import Plan
from planner.smooth.bezier import control_points, monomial_coefficients

#: Highest degree a piece may have (Crazyswarm's format holds x^0..x^7).
MAX_DEGREE = 7
#: Two pieces merge when the later one is the earlier one continued to within this fraction of
#: the plan's size (max(1 m, largest coordinate)), coefficient by coefficient (see
#: :func:`merge_pieces`).
MERGE_TOL = 1e-12


@dataclass(frozen=True)
class Trajectory:
    """Piecewise polynomial motion of N robots in the plane or in space.

    ``durations`` (P,) s, each > 0; ``coefficients`` (P, N, D, d+1), D = 2 or 3 axes, monomial in
    each piece's local time, ascending, d <= 7; ``start_time`` s is when piece 0 begins. Before the
    start and after the end every robot rests where its first piece starts or last piece ends.
    """

    durations: FloatArray
    coefficients: FloatArray
    start_time: float = 0.0

    def __post_init__(self) -> None:
        t = np.array(self.durations, dtype=float)
        c = np.array(self.coefficients, dtype=float)
        if t.ndim != 1 or t.shape[0] < 1:
            raise InvalidInputError("trajectory.durations", "must be (P,) with P >= 1")
        if c.ndim != 4 or c.shape[0] != t.shape[0] or c.shape[2] not in (2, 3):
            raise InvalidInputError(
                "trajectory.coefficients", "must be (P, N, 2, d+1) or, in 3D, (P, N, 3, d+1)"
            )
        if not 1 <= c.shape[3] <= MAX_DEGREE + 1:
            raise InvalidInputError(
                "trajectory.coefficients", f"degree must be 0..{MAX_DEGREE}, got {c.shape[3] - 1}"
            )
        if not (np.isfinite(t).all() and np.isfinite(c).all() and np.isfinite(self.start_time)):
            raise InvalidInputError("trajectory", "durations and coefficients must be finite")
        if np.any(t <= 0):
            raise InvalidInputError("trajectory.durations", "every piece must last > 0 s")
        t.setflags(write=False)
        c.setflags(write=False)
        object.__setattr__(self, "durations", t)
        object.__setattr__(self, "coefficients", c)
        object.__setattr__(self, "start_time", float(self.start_time))

    # --- shape -------------------------------------------------------------------------------

    @property
    def n(self) -> int:
        return int(self.coefficients.shape[1])

    @property
    def dim(self) -> int:
        """Axes per robot: 2 (planar) or 3 (space)."""
        return int(self.coefficients.shape[2])

    @property
    def degree(self) -> int:
        return int(self.coefficients.shape[3] - 1)

    @property
    def pieces(self) -> int:
        return int(self.durations.shape[0])

    @property
    def times(self) -> FloatArray:
        """Breakpoints (P+1,) s, from ``start_time`` to the end."""
        return self.start_time + np.concatenate([[0.0], np.cumsum(self.durations)])

    @property
    def makespan(self) -> float:
        return float(self.durations.sum())

    # --- evaluation --------------------------------------------------------------------------

    def derivative_coefficients(self, order: int = 1) -> FloatArray:
        """Monomial coefficients (P, N, 2, d+1) of the ``order``-th time derivative (padded)."""
        c = np.array(self.coefficients)
        for _ in range(order):
            k = np.arange(1, c.shape[3])
            c = np.concatenate([c[..., 1:] * k, np.zeros_like(c[..., :1])], axis=3)
        return c

    def _evaluate(self, t: FloatArray, order: int) -> FloatArray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.ndim != 1:
            raise InvalidInputError("times", "must be (M,)")
        edges = self.times
        clipped = np.clip(t, edges[0], edges[-1])
        idx = np.clip(np.searchsorted(edges, clipped, side="right") - 1, 0, self.pieces - 1)
        tau = clipped - edges[idx]
        c = self.derivative_coefficients(order)[idx]  # (M, N, 2, d+1)
        out = np.zeros(c.shape[:3])
        for k in range(c.shape[3] - 1, -1, -1):  # Horner
            out = out * tau[:, None, None] + c[..., k]
        if order > 0:
            # At rest outside the plan.
            out[(t < edges[0]) | (t > edges[-1])] = 0.0
        return out

    def evaluate(self, t: FloatArray) -> FloatArray:
        """Positions (M, N, 2) m at times ``t`` (M,) s; a breakpoint belongs to the later piece."""
        return self._evaluate(t, 0)

    def velocity(self, t: FloatArray) -> FloatArray:
        """Velocities (M, N, 2) m/s at times ``t`` (M,) s."""
        return self._evaluate(t, 1)

    def acceleration(self, t: FloatArray) -> FloatArray:
        """Accelerations (M, N, 2) m/s^2 at times ``t`` (M,) s."""
        return self._evaluate(t, 2)

    def derivative(self, t: FloatArray, order: int) -> FloatArray:
        """The ``order``-th time derivative (M, N, 2) at times ``t`` (M,) s: 0 positions, 1
        velocities, 2 accelerations, 3 jerk (m/s^3), 4 snap (m/s^4); zero outside the plan."""
        return self._evaluate(t, order)

    def sample_times(self, max_step: float) -> FloatArray:
        """Strictly increasing times (s): every breakpoint, and inside each piece the fewest
        uniform times that keep consecutive ones at most ``max_step`` s apart."""
        if not max_step > 0:
            raise InvalidInputError("max_step", f"must be > 0, got {max_step}")
        edges = self.times
        parts = [
            edges[p] + np.arange(m) / m * self.durations[p]
            for p, m in enumerate(np.ceil(self.durations / max_step).astype(int))
        ]
        return np.concatenate([*parts, edges[-1:]])

    def sample(self, times: FloatArray) -> Plan:
        """The waypoint plan through the curve at ``times`` (K+1,) s, strictly increasing.

        Include the breakpoints (:attr:`times`) to keep every piece's ends: for a trajectory
        from :func:`planner.smooth.smooth_plan` the chords then lie on the linear plan's own
        joint path, and from rest to rest the discrete accelerations of *any* such sampling stay
        within the curve's acceleration bound (neighbouring chord velocities are averages)."""
        t = np.asarray(times, dtype=float)
        return Plan(times=t, positions=self.evaluate(t))

    # --- Bézier form -------------------------------------------------------------------------

    def control_points(self) -> FloatArray:
        """Bézier control points (P, N, d+1, 2) m of every piece and robot."""
        return control_points(self.coefficients, self.durations)

    @staticmethod
    def from_control_points(
        durations: FloatArray, points: FloatArray, start_time: float = 0.0
    ) -> Trajectory:
        """Build from Bézier control points (P, N, d+1, 2) m and durations (P,) s."""
        t = np.asarray(durations, dtype=float)
        return Trajectory(t, monomial_coefficients(np.asarray(points, dtype=float), t), start_time)

    def padded_coefficients(self, degree: int = MAX_DEGREE) -> FloatArray:
        """Coefficients (P, N, 2, degree+1), zero-padded above this trajectory's degree: per
        piece and robot, x^0..x^7 then y^0..y^7 as Crazyswarm's CSV wants them."""
        if degree < self.degree:
            raise InvalidInputError("degree", f"must be at least {self.degree}")
        pad = degree - self.degree
        return np.pad(self.coefficients, ((0, 0), (0, 0), (0, 0), (0, pad)))


def _shifted(coefficients: FloatArray, shift: FloatArray) -> FloatArray:
    """Monomial coefficients (..., d+1) of ``q(tau) = p(tau + shift)`` (Taylor shift);
    ``shift`` broadcasts against ``coefficients[..., 0]``."""
    d = coefficients.shape[-1] - 1
    out = np.zeros_like(coefficients)
    for m in range(d + 1):
        for k in range(m, d + 1):
            out[..., m] += comb(k, m) * coefficients[..., k] * shift ** (k - m)
    return out


def merge_pieces(trajectory: Trajectory, tol: float = MERGE_TOL) -> Trajectory:
    """``trajectory`` with every run of pieces that continue each other merged into one piece.

    Piece p+1 continues piece p when, for every robot, piece p's polynomial shifted to start
    at piece p's end (Taylor shift by its duration) has piece p+1's coefficients: compared as
    ``|a_k - b_k| T**k`` (the k-th term's size over the later piece, T its duration) within
    ``tol`` times the plan's size. A merged piece is the first piece's polynomial over the
    summed duration, so the curve moves by at most about ``(d + 1) tol`` times the size per
    merged joint (lossless to round-off); the breakpoints stay shared by all robots."""
    c = trajectory.coefficients
    if trajectory.pieces < 2:
        return trajectory
    scale = max(1.0, float(np.abs(c[:, :, :, 0]).max()))
    powers = np.arange(trajectory.degree + 1)
    keep_c = [c[0]]
    keep_t = [float(trajectory.durations[0])]
    for p in range(1, trajectory.pieces):
        cont = _shifted(keep_c[-1], np.asarray(keep_t[-1]))
        size = np.abs(cont - c[p]) * float(trajectory.durations[p]) ** powers
        if float(size.max()) <= tol * scale:
            keep_t[-1] += float(trajectory.durations[p])
        else:
            keep_c.append(c[p])
            keep_t.append(float(trajectory.durations[p]))
    if len(keep_t) == trajectory.pieces:
        return trajectory
    return Trajectory(np.array(keep_t), np.stack(keep_c), trajectory.start_time)
