"""Method 1, the macroscopic transformation (docs/model.md section 3).

The whole pattern moves through its primitives ``(phi, s_x, s_y)``; no robot is planned alone.
Robot i is always at ``(h + s_x*cos(phi + i*theta), k + s_y*sin(phi + i*theta))``. Three phases:
rotation by ``alpha``, deflation/inflation of the shaping radii (with ``phi`` fixed every robot then
moves on a straight line, so its closest approaches are exact), and a corrective rotation by
``beta`` that maximises the smallest gap of the deflated pattern.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from planner._types import FloatArray
from planner.certificate import pair_min_distances
from planner.errors import InfeasibleError, InvalidInputError, TimeLimitError
from planner.formation import Formation, ellipse_positions
from planner.geometry import closest_approach
from planner.pattern_path import MacroscopicPath, PatternState
from planner.problem import Plan
from planner.validation import closest_pair, finite

Angle = float | Literal["auto"]

#: Grid resolution of the automatic offsets (samples per angular separation theta).
OFFSET_SAMPLES = 360
#: Offsets tried between two looks at the deadline.
OFFSETS_PER_CHECK = 16
#: Whole deflation paths checked at most, best candidates first (see deflation_offset).
MAX_PATH_CHECKS = 24


def linear_min_separation(p0: FloatArray, p1: FloatArray, reach: float) -> float:
    """Smallest pair distance while every robot moves linearly from ``p0`` to ``p1`` ((N, 2))."""
    d, _ = pair_min_distances(Plan(np.array([0.0, 1.0]), np.stack([p0, p1])), reach)
    return d


def deflation_offset(
    formation: Formation,
    target: tuple[float, float],
    robot_radius: float,
    deadline: float | None = None,
) -> tuple[float, float]:
    """The offset alpha (rad) in [-theta/2, theta/2) that maximises the smallest pair distance
    during the deflation that follows it; returns (alpha, that distance in m). Ties go to the
    smallest |alpha|, so no rotation is made when none is needed. Raises TimeLimitError past
    ``deadline`` (``time.monotonic()``), looked at every :data:`OFFSETS_PER_CHECK` offsets (a
    few hundred robots cost about a millisecond an offset)."""
    theta = formation.angular_separation
    s0 = formation.shaping_radii
    offsets = np.linspace(-theta / 2, theta / 2, OFFSET_SAMPLES, endpoint=False)
    offsets = offsets[np.argsort(np.abs(offsets), kind="stable")]
    reach = 4.0 * robot_radius
    index = np.arange(formation.n) * theta

    def ends(alpha: float) -> tuple[FloatArray, FloatArray]:
        angles = formation.orientation + alpha + index
        return (
            ellipse_positions(angles, s0[0], s0[1], formation.centroid),
            ellipse_positions(angles, target[0], target[1], formation.centroid),
        )

    # The smallest distance along the path is at most the one at its end, which is cheap to
    # compute (one k-d tree per offset); so rank the offsets by it and check whole paths in that
    # order, stopping as soon as a path is as good as its own end (no later one can beat it).
    final = np.empty(len(offsets))

    def check_deadline() -> None:
        if deadline is not None and time.monotonic() > deadline:
            raise TimeLimitError(
                f"the time limit ran out while choosing method 1's rotation for {formation.n} "
                "robots; raise planner.time_limit_s or give rotation_deg"
            )

    for k, a in enumerate(offsets.tolist()):
        if k % OFFSETS_PER_CHECK == 0:
            check_deadline()
        final[k] = min(closest_pair(ends(a)[1])[0], reach)
    order = np.argsort(-final, kind="stable")  # stable: ties keep the smallest |alpha| first
    best_alpha, best_d = 0.0, -1.0
    for k in order[:MAX_PATH_CHECKS]:
        check_deadline()  # a whole path costs about as much as 16 ends
        alpha = float(offsets[k])
        d = min(linear_min_separation(*ends(alpha), reach), reach)
        if d > best_d + 1e-12:
            best_alpha, best_d = alpha, d
        if best_d >= final[k] - 1e-12:
            break
    return best_alpha, best_d


def corrective_offset(path_state: PatternState, formation: Formation, robot_radius: float) -> float:
    """The corrective rotation beta (rad) that maximises the smallest gap of the deflated pattern,
    searched only over rotations whose whole sweep keeps every pair at least 2R apart."""
    theta = formation.angular_separation
    n = formation.n
    step = theta / OFFSET_SAMPLES

    def gap(beta: float) -> float:
        angles = path_state.phi + beta + np.arange(n) * theta
        pts = ellipse_positions(angles, path_state.s_x, path_state.s_y, formation.centroid)
        return closest_pair(pts)[0]

    floor = 2.0 * robot_radius
    best_beta, best_gap = 0.0, gap(0.0)
    for direction in (1.0, -1.0):
        for k in range(1, OFFSET_SAMPLES + 1):
            beta = direction * k * step
            g = gap(beta)
            if g < floor:
                break
            if g > best_gap + 1e-12:
                best_beta, best_gap = beta, g
    return best_beta


#: Gap kept by an automatic inflation, as a fraction of 2R beyond 2R.
AUTO_MARGIN = 0.25
#: Largest automatic inflation, as a multiple of the current s_x.
MAX_INFLATION = 1000.0


def inflated_width(
    formation: Formation,
    s_y: float,
    robot_radius: float,
    rotation: Angle,
    deadline: float | None = None,
) -> float:
    """The s_x (m) for deflating to ``s_y`` that keeps ``2R * (1 + AUTO_MARGIN)`` between every
    pair (or at least 2R once more width stops helping), grown geometrically from the current
    s_x; raises InfeasibleError past MAX_INFLATION."""
    s_x0, s_y0 = formation.shaping_radii
    want = 2.0 * robot_radius * (1.0 + AUTO_MARGIN)
    s_x = s_x0
    previous = -1.0
    while s_x <= MAX_INFLATION * s_x0:
        if deadline is not None and time.monotonic() > deadline:
            raise TimeLimitError(
                f"the time limit ran out while choosing the inflation of s_x for {formation.n} "
                f"robots (reached s_x = {s_x:.4g} m); raise planner.time_limit_s or give s_x"
            )
        if rotation == "auto":
            _, d = deflation_offset(formation, (s_x, s_y), robot_radius, deadline)
        else:
            angles = formation.angles() + float(rotation)
            d = linear_min_separation(
                ellipse_positions(angles, s_x0, s_y0, formation.centroid),
                ellipse_positions(angles, s_x, s_y, formation.centroid),
                4.0 * robot_radius,
            )
        if d >= want:
            return s_x
        if d < 1.02 * previous:
            # More width buys almost nothing: the tightest moment is mid-deflation (a start
            # already spaced near 2R), not the line's ends. Stop: safe, or never will be.
            if d >= 2.0 * robot_radius:
                return s_x
            break
        previous = d
        # On the deflated line every gap grows in proportion to s_x; never grow by less than 10%.
        s_x *= float(np.clip(want / max(d, 1e-12), 1.1, 10.0))
    raise InfeasibleError(
        "target.macroscopic.shaping_radii",
        f"no inflation of s_x (tried up to {s_x:.4g} m) keeps 2R between {formation.n} robots "
        f"deflated to s_y = {s_y:g} m; space the start wider or deflate less",
    )


#: A target pattern wider than this many times the start's diameter is worth a warning: flattening
#: a regular n-gon squeezes the robots near the line's ends (their gaps shrink as 1/n^2 of s_x),
#: so keeping 2R there inflates s_x as n^2 (an 18.8 m line from a 2 m polygon at n = 17,
#: R = 0.1 m; 3.7 km from 16.6 m at n = 200), and the plan takes as long as the widest move.
LINE_WARNING_RATIO = 5.0


def length_text(metres: float) -> str:
    """``metres`` in words for a warning: ``18.8 m``, ``3.71 km``."""
    return f"{metres / 1000:.3g} km" if metres >= 1000 else f"{metres:.3g} m"


@dataclass(frozen=True)
class MacroscopicResult:
    path: MacroscopicPath
    rotation: float  # alpha (rad)
    corrective_rotation: float  # beta (rad)
    min_separation: float  # smallest pair distance along the deflation phase (m)
    #: What the user should know about this valid result, in words (see long_pattern_warning).
    warnings: tuple[str, ...] = ()

    @property
    def goals(self) -> FloatArray:
        return self.path.goals


def long_pattern_warning(
    formation: Formation, target: tuple[float, float], robot_radius: float
) -> str | None:
    """A warning when the target pattern (shaping radii ``target``, m) is wider than
    :data:`LINE_WARNING_RATIO` times the start's diameter, else None."""
    start = 2.0 * max(formation.shaping_radii)
    width = 2.0 * max(target)
    if start <= 0 or width <= LINE_WARNING_RATIO * start:
        return None
    n = formation.n
    shape = "line" if min(target) == 0.0 else "pattern"
    even = (n - 1) * 2.0 * robot_radius * (1.0 + AUTO_MARGIN)
    return (
        f"method 1's {shape} is {length_text(width)} long, {width / start:.1f} times the start's "
        f"diameter ({length_text(start)}), more than {LINE_WARNING_RATIO:g} times: flattening "
        f"a regular {n}-gon squeezes the robots at its ends, so the plan takes long; explicit "
        f"target points (an evenly spaced line of {n} robots {2 * (1 + AUTO_MARGIN):g}R apart "
        f"is {length_text(even)}) or a deflation short of a line (s_y > 0) give a shorter one"
    )


def macroscopic_transform(
    formation: Formation,
    shaping_radii: tuple[float | Literal["auto"], float],
    *,
    robot_radius: float,
    rotation: Angle = "auto",
    corrective_rotation: Angle | None = "auto",
    deadline: float | None = None,
) -> MacroscopicResult:
    """Plan method 1 on ``formation`` to the shaping radii ``(s_x, s_y)`` (m, >= 0, not both 0).

    ``s_x`` may be ``"auto"``: the smallest inflation of s_x (from the current one) that keeps
    every pair at least ``2R * (1 + AUTO_MARGIN)`` apart through the deflation, as the paper does
    for n = 10 and 20. ``rotation`` and ``corrective_rotation`` are angles in radians, ``"auto"``,
    or for the corrective rotation ``None`` (none). Raises InfeasibleError when no offset keeps 2R
    and TimeLimitError past ``deadline`` (a ``time.monotonic()`` instant) while inflating.
    """
    s_x0, s_y0 = formation.shaping_radii
    s_y1 = finite(shaping_radii[1], "target.macroscopic.shaping_radii[1]")
    if shaping_radii[0] == "auto":
        s_x1 = inflated_width(formation, s_y1, robot_radius, rotation, deadline)
    else:
        s_x1 = finite(shaping_radii[0], "target.macroscopic.shaping_radii[0]")
    if s_x1 < 0 or s_y1 < 0 or (s_x1 == 0 and s_y1 == 0):
        raise InvalidInputError("target.macroscopic.shaping_radii", "must be >= 0 and not both 0")
    theta = formation.angular_separation
    if rotation == "auto":
        alpha, _ = deflation_offset(formation, (s_x1, s_y1), robot_radius, deadline)
    else:
        alpha = finite(rotation, "target.macroscopic.rotation_deg")
    k0 = PatternState(formation.orientation, s_x0, s_y0)
    k1 = PatternState(formation.orientation + alpha, s_x0, s_y0)
    k2 = PatternState(k1.phi, s_x1, s_y1)
    path = MacroscopicPath(formation.n, theta, formation.centroid, (k0, k1, k2))
    d = linear_min_separation(path.positions(k1), path.positions(k2), 4.0 * robot_radius)
    if d < 2.0 * robot_radius:
        hint = ""
        if s_y1 == 0.0 and s_x1 > 0.0:
            need = s_x1 * 2.0 * robot_radius / max(d, 1e-12)
            hint = f" (with this offset, s_x >= {need:.4g} m would keep 2R)"
        raise InfeasibleError(
            "target.macroscopic.shaping_radii",
            f"deflating to shaping radii ({s_x1:g}, {s_y1:g}) brings two robots {d:.4g} m apart "
            f"(< 2R = {2 * robot_radius:g} m) at rotation {math.degrees(alpha):.3g} deg; "
            f"inflate s_x{hint} or choose another rotation",
        )
    if corrective_rotation == "auto":
        beta = corrective_offset(k2, formation, robot_radius)
    elif corrective_rotation is None:
        beta = 0.0
    else:
        beta = finite(corrective_rotation, "target.macroscopic.corrective_rotation")
    keyframes = (k0, k1, k2, PatternState(k2.phi + beta, s_x1, s_y1))
    path = MacroscopicPath(formation.n, theta, formation.centroid, keyframes)
    warning = long_pattern_warning(formation, (s_x1, s_y1), robot_radius)
    return MacroscopicResult(path, alpha, beta, d, () if warning is None else (warning,))


@dataclass(frozen=True)
class TableCell:
    n: int
    offset_deg: float
    ours: int
    paper: int

    @property
    def agrees(self) -> bool:
        return self.ours == self.paper


#: Table I of the paper: collisions caused by deflation along y after each offset.
PAPER_TABLE_I: dict[int, dict[int, int]] = {
    3: {15: 0, 30: 0, 45: 0, 60: 1},
    4: {15: 0, 30: 0, 45: 2, 60: 0},
    5: {15: 0, 30: 1, 45: 0, 60: 0},
    6: {15: 0, 30: 3, 45: 0, 60: 3},
}


def deflation_collisions(n: int, offset: float, robot_radius: float, radius: float) -> int:
    """Pairs that come closer than 2R while a regular n-gon of ``radius``, rotated by ``offset``
    (rad) from orientation 0, deflates fully along y (s_y -> 0)."""
    f = Formation(n, radius, orientation=offset)
    p0 = f.positions()
    p1 = p0 * np.array([1.0, 0.0]) + np.array([0.0, f.centroid[1]])
    i, j = np.triu_indices(n, 1)
    d = closest_approach(p0[i] - p0[j], (p1[i] - p0[i]) - (p1[j] - p0[j]))
    return int(np.count_nonzero(d < 2.0 * robot_radius))


def table_one(robot_radius: float = 0.075, radius: float = 1.0) -> list[TableCell]:
    """Table I reproduced: every cell with our count and the paper's."""
    return [
        TableCell(n, off, deflation_collisions(n, math.radians(off), robot_radius, radius), paper)
        for n, row in PAPER_TABLE_I.items()
        for off, paper in row.items()
    ]
