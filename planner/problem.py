"""Value types shared by the planners: robot limits, obstacles, problems, plans and results.

Shapes: positions ``(N, D)`` metres, D = 2 (the plane) or 3 (space, z up); a plan is ``times``
``(K+1,)`` seconds and ``positions`` ``(K+1, N, D)`` metres, linear between waypoints.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from enum import StrEnum
from functools import cached_property
from typing import Any

import numpy as np

from planner._types import FloatArray
from planner.bounds import makespan_lower_bound
from planner.ellipsoid import SPATIAL, error_gain, metric_axes, metric_points
from planner.errors import InvalidInputError
from planner.geometry import points_polygon_distance
from planner.pattern_path import MacroscopicPath
from planner.polygon import convex_pieces, simple_polygon
from planner.prism import band, points_clearance
from planner.roundoff import clearance_floor, coordinate_scale
from planner.validation import as_points, check_separation, positive
from planner.workspace import Workspace

#: How far (m) a pattern's path may end from the starts or goals it was built for (round-off).
PATTERN_TOL = 1e-6


@dataclass(frozen=True)
class RobotLimits:
    """Robots are discs of ``radius`` (m) with ``max_speed`` (m/s) and ``max_accel`` (m/s^2).

    ``radius`` is what every plan keeps (2R between robots, R from obstacles). A request's safety
    ``margin`` (m, >= 0) is already in it: ``radius`` = the body's radius + ``margin``, so the
    planners, the certificate and the integrator keep the margin without knowing of it, and
    ``body_radius`` is what the answer reports next to it.

    In 3D a robot is an ellipsoid: ``height`` (m) is its vertical semi-axis H, with the margin in
    it as in ``radius`` (None: H = ``radius``); separations are measured in the ellipsoid metric,
    :meth:`metric` (:mod:`planner.ellipsoid`). Planar problems never use it.
    """

    radius: float
    max_speed: float
    max_accel: float
    margin: float = 0.0
    height: float | None = None

    def __post_init__(self) -> None:
        positive(self.radius, "robot.radius")
        if float(self.radius) ** 2 < sys.float_info.min:
            # The planners weigh by 1/R**2; a radius whose square underflows divides by zero.
            raise InvalidInputError(
                "robot.radius",
                f"too small: R**2 underflows (R must be at least "
                f"{math.sqrt(sys.float_info.min):.3g} m), got {self.radius!r}",
            )
        positive(self.max_speed, "robot.max_speed")
        positive(self.max_accel, "robot.max_accel")
        if not (math.isfinite(self.margin) and 0.0 <= self.margin < self.radius):
            raise InvalidInputError(
                "robot.margin",
                f"must be >= 0 and less than the planning radius, got {self.margin!r}",
            )
        if self.height is not None:
            positive(self.height, "robot.height")
            if not self.margin < self.height:
                raise InvalidInputError(
                    "robot.height",
                    f"must be more than the margin {self.margin!r}, got {self.height!r}",
                )

    @property
    def vertical(self) -> float:
        """The vertical semi-axis H (m) kept in 3D, margin included: ``height`` or ``radius``."""
        return float(self.radius if self.height is None else self.height)

    def metric(self, points: FloatArray) -> FloatArray:
        """Points (..., D) in the coordinates where separation is Euclidean: z times R / H in
        3D (a copy), planar points themselves (:func:`planner.ellipsoid.metric_points`)."""
        return metric_points(points, self.radius, self.vertical)

    def metric_coefficients(self, coefficients: FloatArray) -> FloatArray:
        """Polynomial coefficients (..., D, d+1) scaled as :meth:`metric` scales points."""
        return metric_axes(coefficients, self.radius, self.vertical)

    def error_gain(self, dim: int) -> float:
        """``max(1, R / H)`` in 3D, 1 in the plane: a true error's largest scaled length."""
        return error_gain(self.radius, self.vertical, dim)

    @property
    def body_radius(self) -> float:
        """The robot's own radius (m): ``radius`` without ``margin``."""
        return float(self.radius) - float(self.margin)

    @property
    def body_height(self) -> float:
        """The robot's own vertical semi-axis (m) in 3D: :attr:`vertical` without ``margin``."""
        return self.vertical - float(self.margin)


@dataclass(frozen=True)
class Obstacle:
    """A simple polygon, convex or not: ``vertices`` of shape (M, 2), M >= 3, counter-clockwise.

    ``pieces`` are convex CCW polygons (each (Mi, 2)) whose union is the polygon, for the
    planners that need convex sets (``scp``, ``nlp``); left empty, they are made when first
    asked for (:attr:`convex_parts`), so a request whose planners never need them never pays
    for them, and one that does pays inside its planner, under its deadline. The certificate
    measures ``vertices`` itself.
    """

    vertices: FloatArray
    pieces: tuple[FloatArray, ...] = ()
    #: In 3D, the prism's floor and top (m); infinite without (:mod:`planner.prism`).
    z_min: float = -math.inf
    z_max: float = math.inf

    @staticmethod
    def from_points(
        points: Any,
        field_name: str = "obstacles",
        z_min: float | None = None,
        z_max: float | None = None,
    ) -> Obstacle:
        """Validate (see :func:`planner.polygon.simple_polygon`; errors name ``field_name``);
        the convex pieces come later, when needed. ``z_min``, ``z_max``: a 3D prism's floor
        and top (None: unbounded)."""
        v = simple_polygon(points, field_name)
        v.setflags(write=False)
        lo = -math.inf if z_min is None else float(z_min)
        hi = math.inf if z_max is None else float(z_max)
        if not lo < hi:
            raise InvalidInputError(
                field_name.replace("polygon", "z_max"), f"must be above z_min, got {hi!r}"
            )
        return Obstacle(vertices=v, z_min=lo, z_max=hi)

    @property
    def tall(self) -> bool:
        """Whether the prism is infinitely tall (a planar obstacle, or no floor and no top)."""
        return self.z_min == -math.inf and self.z_max == math.inf

    @cached_property
    def convex_parts(self) -> tuple[FloatArray, ...]:
        """The convex pieces given, else :func:`planner.polygon.convex_pieces` of the polygon
        (the polygon itself when it is convex), made once."""
        pieces = self.pieces or convex_pieces(self.vertices)
        for p in pieces:
            p.setflags(write=False)
        return pieces


@dataclass(frozen=True)
class Problem:
    """Move robot i from ``starts[i]`` to ``goals[i]`` (both (N, D), D = 2 or 3) without
    collision.

    ``pattern`` is method 1's own path from the starts to the goals (robot i on slot i), when the
    request gave one; the ``formation`` planner follows it, the others ignore it. ``workspace``
    is the box every robot's centre stays in (:class:`planner.workspace.Workspace`), if any.
    """

    starts: FloatArray
    goals: FloatArray
    robot: RobotLimits
    obstacles: tuple[Obstacle, ...] = ()
    pattern: MacroscopicPath | None = None
    workspace: Workspace | None = None

    @staticmethod
    def build(
        starts: Any,
        goals: Any,
        robot: RobotLimits,
        obstacles: tuple[Obstacle, ...] = (),
        pattern: MacroscopicPath | None = None,
        *,
        separated: bool = False,
        workspace: Workspace | None = None,
    ) -> Problem:
        """Validate and freeze: finite (N, D) arrays, D = 2 or 3 and the same for both, equal
        N, both sets at least 2R apart (in 3D in the ellipsoid metric; ``separated``: the
        caller has just checked that, for these very points), every start at least R from every
        obstacle (in 3D a vertical prism, :mod:`planner.prism`), and ``pattern`` (if any) running
        from the starts to the goals (in 3D, a pattern placed in space)."""
        s = as_points(starts, "start", dims=(2, SPATIAL))
        g = as_points(goals, "target", dims=(2, SPATIAL))
        if s.shape[1] != g.shape[1]:
            raise InvalidInputError(
                "target",
                f"goals have {g.shape[1]} coordinates, the starts {s.shape[1]}: start and "
                "target need the same dimension",
            )
        if s.shape != g.shape:
            raise InvalidInputError("target", f"{g.shape[0]} goals for {s.shape[0]} robots")
        if not separated:
            check_separation(robot.metric(s), robot.radius, "start", robot.margin)
            check_separation(robot.metric(g), robot.radius, "target", robot.margin)
        obstacles = tuple(obstacles)
        if s.shape[1] != SPATIAL and not all(o.tall for o in obstacles):
            raise InvalidInputError("obstacles", "z_min and z_max are for 3D points only")
        check_starts_clear(s, robot, obstacles)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            bound = makespan_lower_bound(s, g, robot.max_speed, robot.max_accel)
        if not math.isfinite(bound):
            raise InvalidInputError(
                "robot.max_speed",
                "max_speed and max_accel are too small for these distances: the shortest "
                "travel time overflows",
            )
        if pattern is not None:
            _check_pattern(pattern, s, g)
        if workspace is not None:
            _check_workspace(workspace, s, g)
        s.setflags(write=False)
        g.setflags(write=False)
        return Problem(s, g, robot, obstacles, pattern, workspace)

    @property
    def n(self) -> int:
        return int(self.starts.shape[0])

    @property
    def dim(self) -> int:
        """Coordinates per point: 2 (planar) or 3 (space, z up)."""
        return int(self.starts.shape[1])


def obstacle_distances(points: FloatArray, obstacle: Obstacle, robot: RobotLimits) -> FloatArray:
    """Each point's (M, D) distance to ``obstacle`` as the certificate measures it: to the
    polygon in the plane; in 3D the horizontal distance while the point is in the prism's band,
    inf outside it (:mod:`planner.prism`)."""
    if points.shape[1] != SPATIAL:
        return points_polygon_distance(points, obstacle.vertices)
    z_range = band(obstacle.z_min, obstacle.z_max, robot.vertical)
    return points_clearance(points, obstacle.vertices, z_range)


def check_starts_clear(
    starts: FloatArray, robot: RobotLimits, obstacles: tuple[Obstacle, ...]
) -> None:
    """Raise unless every start keeps R from every obstacle (in 3D: clears its prism): no plan,
    not even standing still, is safe otherwise. (Goals near an obstacle are an infeasible
    *answer*, since goals may come from a formation the planner resolved; the planners report it
    as a status.)"""
    radius = robot.radius
    for k, o in enumerate(obstacles):
        # Only starts within R of the bounding box can be within R of the polygon.
        lo, hi = o.vertices.min(axis=0) - radius, o.vertices.max(axis=0) + radius
        xy = starts[:, :2]
        near = np.flatnonzero(np.all((xy >= lo) & (xy <= hi), axis=1))
        d = obstacle_distances(starts[near], o, robot)
        floor = clearance_floor(radius, coordinate_scale(starts, o.vertices, radius=radius))
        bad = np.flatnonzero(d < floor)
        if bad.size:
            i, dist = int(near[bad[0]]), float(d[bad[0]])
            where = "inside" if dist == 0.0 else f"{dist:.4g} m from"
            raise InvalidInputError(
                "start",
                f"robot {i}'s start is {where} obstacles[{k}] (closer than R = {radius:.4g} m)",
            )


def _check_workspace(workspace: Workspace, starts: FloatArray, goals: FloatArray) -> None:
    if workspace.dim != starts.shape[1]:
        raise InvalidInputError(
            "workspace",
            f"has {workspace.dim} coordinates, the points {starts.shape[1]}",
        )
    for name, points in (("start", starts), ("target", goals)):
        why = workspace.outside(points, "start" if name == "start" else "goal")
        if why is not None:
            raise InvalidInputError(name, why + " (its body, R and H from the walls)")


def _check_pattern(pattern: MacroscopicPath, starts: FloatArray, goals: FloatArray) -> None:
    if pattern.n != starts.shape[0]:
        raise InvalidInputError(
            "pattern", f"method 1's path has {pattern.n} slots for {starts.shape[0]} robots"
        )
    for name, points, state in (
        ("starts", starts, pattern.keyframes[0]),
        ("goals", goals, pattern.keyframes[-1]),
    ):
        error = float(np.linalg.norm(pattern.positions(state) - points, axis=1).max())
        if error > PATTERN_TOL * max(1.0, float(np.abs(points).max())):
            raise InvalidInputError(
                "pattern", f"method 1's path misses the {name} by {error:.3g} m (robot i, slot i)"
            )


@dataclass(frozen=True)
class Plan:
    """A waypoint sequence: ``times`` (K+1,) s, ``positions`` (K+1, N, D) m (D = 2 or 3),
    linear in between."""

    times: FloatArray
    positions: FloatArray

    def __post_init__(self) -> None:
        if (
            self.times.ndim != 1
            or self.positions.ndim != 3
            or self.positions.shape[2] not in (2, SPATIAL)
        ):
            raise InvalidInputError(
                "plan", "times must be (K+1,) and waypoints (K+1, N, 2) or (K+1, N, 3)"
            )
        if self.times.shape[0] != self.positions.shape[0] or self.times.shape[0] < 2:
            raise InvalidInputError("plan", "times and waypoints need the same K+1 >= 2 rows")
        if not (np.isfinite(self.times).all() and np.isfinite(self.positions).all()):
            raise InvalidInputError("plan", "times and waypoints must be finite")
        if np.any(np.diff(self.times) <= 0):
            raise InvalidInputError("plan.times", "must be strictly increasing")

    @property
    def makespan(self) -> float:
        return float(self.times[-1] - self.times[0])

    @property
    def path_lengths(self) -> FloatArray:
        """Length travelled by each robot, shape (N,)."""
        return np.linalg.norm(np.diff(self.positions, axis=0), axis=2).sum(axis=0)


class Status(StrEnum):
    """Outcome of planning; only ``OK`` plans are certified collision-free and within limits."""

    OK = "ok"
    INFEASIBLE = "infeasible"
    TIME_LIMIT = "time_limit"
    SOLVER_ERROR = "solver_error"
    NOT_CERTIFIED = "not_certified"
    #: Certified, but the caller's acceptance check (``PlanOptions.accept``) rejected it.
    NOT_VALIDATED = "not_validated"
    INVALID = "invalid"


@dataclass(frozen=True)
class SolverInfo:
    method: str
    iterations: int = 0
    solve_time_s: float = 0.0
    solver_status: str | None = None
    attempts: tuple[tuple[str, str], ...] = ()  # (method, outcome) of every planner tried


@dataclass(frozen=True)
class PlanResult:
    """A planner's answer: a status, a reason when not ok, and the plan if one was produced."""

    status: Status
    plan: Plan | None
    solver: SolverInfo
    reason: str | None = None
    certificate: Any = None  # planner.certificate.Certificate
    verdict: Any = None  # planner.trajectory.options.Verdict of the caller's acceptance check
    extra: dict[str, Any] = field(default_factory=dict)
