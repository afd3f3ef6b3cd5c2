"""Method 2, the Möbius transformation (docs/model.md section 4).

Global -> local frame (centroid to the origin, scale 1/r), a Möbius map ``(a z + b)/(c z + d)``,
then local -> global with a magnification. Points are complex numbers inside this module.

The paper prints the circle-to-line map in Euclidean form with denominator ``1 + x^2 + y^2``; that
is a different function which on the unit circle is the projection ``(y, 0)`` and gives two robots
one goal. It is offered as the labelled variant ``paper`` only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from planner._types import ComplexArray, FloatArray
from planner.errors import InfeasibleError, InvalidInputError
from planner.validation import closest_pair

#: A robot this close to a pole (local frame) is "on the pole".
POLE_TOL = 1e-9


@dataclass(frozen=True)
class MobiusMap:
    """``f(z) = (a z + b) / (c z + d)`` with ``a d - b c != 0``."""

    a: complex
    b: complex
    c: complex
    d: complex

    def __post_init__(self) -> None:
        coeffs = (self.a, self.b, self.c, self.d)
        if not all(math.isfinite(z.real) and math.isfinite(z.imag) for z in map(complex, coeffs)):
            raise InvalidInputError("target.mobius.coefficients", "coefficients must be finite")
        scale = max(abs(complex(z)) for z in coeffs)
        if scale == 0.0:
            raise InvalidInputError(
                "target.mobius.coefficients", "singular map: a*d - b*c = 0, so it is not invertible"
            )
        # The map does not change when all four are scaled, so judge a*d - b*c on the scaled
        # coefficients and against its own terms: cancellation, not size, makes a map singular.
        a, b, c, d = (complex(z) / scale for z in coeffs)
        det = a * d - b * c
        if abs(det) <= 1e-12 * (abs(a * d) + abs(b * c)) or abs(det) == 0.0:
            raise InvalidInputError(
                "target.mobius.coefficients", "singular map: a*d - b*c = 0, so it is not invertible"
            )

    @property
    def pole(self) -> complex | None:
        """The finite point sent to infinity, or None when c = 0."""
        return None if self.c == 0 else -complex(self.d) / complex(self.c)

    def inverse(self) -> MobiusMap:
        return MobiusMap(self.d, -self.b, -self.c, self.a)

    def compose(self, inner: MobiusMap) -> MobiusMap:
        """``self(inner(z))``."""
        m = np.array([[self.a, self.b], [self.c, self.d]]) @ np.array(
            [[inner.a, inner.b], [inner.c, inner.d]]
        )
        return MobiusMap(complex(m[0, 0]), complex(m[0, 1]), complex(m[1, 0]), complex(m[1, 1]))

    def check_poles(self, z: ComplexArray, field: str = "start") -> None:
        """Raise if any point is on, or within POLE_TOL of, the pole."""
        pole = self.pole
        if pole is None:
            return
        dist = np.abs(z - pole)
        i = int(np.argmin(dist))
        if dist[i] <= POLE_TOL:
            raise InvalidInputError(
                f"{field}[{i}]",
                f"robot {i} lies on the pole z = {pole:.6g} of the Möbius map (local frame); "
                "rotate the frame or choose another map",
            )

    def __call__(self, z: ComplexArray) -> ComplexArray:
        self.check_poles(z)
        w: ComplexArray = np.asarray((self.a * z + self.b) / (self.c * z + self.d), dtype=complex)
        return w


#: w = i (1 - z) / (1 + z): the unit circle onto the real axis, exp(i*alpha) -> tan(alpha/2).
CIRCLE_TO_LINE = MobiusMap(-1j, 1j, 1, 1)
#: z = (i - w) / (i + w): the exact inverse of CIRCLE_TO_LINE.
LINE_TO_CIRCLE = CIRCLE_TO_LINE.inverse()
#: w = 1 / z: the paper's line-to-circle map (inversion plus reflection).
RECIPROCAL = MobiusMap(0, 1, 1, 0)


def circle_to_line_paper(z: ComplexArray) -> ComplexArray:
    """The paper's printed Euclidean formula, ``(2y, 1 - x^2 - y^2) / (1 + x^2 + y^2)``."""
    x, y = z.real, z.imag
    den = 1.0 + x * x + y * y
    return np.asarray((2.0 * y + 1j * (1.0 - x * x - y * y)) / den, dtype=complex)


def circle_to_line_euclidean(x: FloatArray, y: FloatArray) -> FloatArray:
    """docs/model.md's Euclidean form of CIRCLE_TO_LINE, shape (M, 2), for cross-checking."""
    den = (1.0 + x) ** 2 + y**2
    return np.column_stack([2.0 * y / den, (1.0 - x**2 - y**2) / den])


def to_complex(points: FloatArray) -> ComplexArray:
    return points[:, 0] + 1j * points[:, 1]


def to_points(z: ComplexArray) -> FloatArray:
    return np.column_stack([z.real, z.imag])


@dataclass(frozen=True)
class LocalFrame:
    """Global point p maps to local ``z = exp(-i*rotation) * (p - centre) / scale``."""

    centre: complex
    scale: float
    rotation: float = 0.0

    def to_local(self, points: FloatArray) -> ComplexArray:
        return (to_complex(points) - self.centre) * np.exp(-1j * self.rotation) / self.scale

    def to_global(self, z: ComplexArray) -> FloatArray:
        return to_points(self.centre + z * np.exp(1j * self.rotation) * self.scale)


def circle_frame(points: FloatArray) -> LocalFrame:
    """Centroid to the origin, circumscribing radius to 1."""
    z = to_complex(points)
    centre = complex(z.mean())
    scale = float(np.abs(z - centre).max())
    if scale <= 0:
        raise InvalidInputError("start", "all robots at one point")
    return LocalFrame(centre, scale)


def pole_clearing_rotation(
    z: ComplexArray, pole: complex, prefer: float | None = None, wide: float = 1.0 - 1e-9
) -> float:
    """Rotation (rad) of the local frame that puts ``pole`` in the middle of a gap between robots
    (seen from the origin): the largest gap, or with ``prefer`` (an angle, rad, in the frame of
    ``z``) the gap, among those at least ``wide`` times as wide as the largest, whose middle is
    nearest ``prefer`` or ``prefer + pi`` (by default only ties with the largest compete)."""
    ang = np.sort(np.mod(np.angle(z), 2 * math.pi))
    gaps = np.diff(np.concatenate([ang, [ang[0] + 2 * math.pi]]))
    mids = ang + gaps / 2.0
    if prefer is None:
        k = int(np.argmax(gaps))
    else:
        wide_enough = gaps >= wide * gaps.max()
        # distance of each middle to the nearer of prefer and prefer + pi
        off = np.abs(np.angle(np.exp(2j * (mids - prefer)))) / 2.0
        k = int(np.argmin(np.where(wide_enough, off, np.inf)))
    # Rotating the frame by rho moves robot angles by -rho; we want mid - rho = angle(pole).
    rot = float(np.mod(mids[k] - np.angle(pole) + math.pi, 2 * math.pi) - math.pi)
    return 0.0 if abs(rot) < 1e-12 else rot


def line_frame(points: FloatArray) -> LocalFrame:
    """Centroid to the origin, the principal axis along x, and the geometric median distance from
    the centroid to 1: a line made by CIRCLE_TO_LINE from a regular polygon (``|w| = tan(a/2)``,
    symmetric in ``a -> pi - a``) then comes back to the unit circle."""
    z = to_complex(points)
    centre = complex(z.mean())
    rel = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(rel, full_matrices=False)
    rotation = math.atan2(vt[0][1], vt[0][0])
    dist = np.abs(z - centre)
    dist = dist[dist > 1e-12 * max(1.0, float(dist.max()))]
    if dist.size == 0:
        raise InvalidInputError("start", "all robots at one point")
    scale = float(np.exp(np.median(np.log(dist))))
    return LocalFrame(centre, scale, rotation)


Magnification = float | Literal["auto"]


def choose_magnification(
    w: ComplexArray,
    frame_scale: float,
    robot_radius: float,
    margin: float,
    policy: Magnification,
) -> float:
    """Magnification for local points ``w``: a number as given, or ``auto``: the smallest value
    >= 1 that keeps every pair at least ``2R * (1 + margin)`` apart in the global frame."""
    if policy != "auto":
        m = float(policy)
        if not math.isfinite(m) or m <= 0:
            raise InvalidInputError("target.mobius.magnification", "must be > 0 or 'auto'")
        return m
    d, i, j = closest_pair(to_points(w))
    if d <= 1e-12:
        raise InfeasibleError(
            "target.mobius",
            f"the map sends robots {i} and {j} to the same point; no magnification separates them",
        )
    need = 2.0 * robot_radius * (1.0 + margin) / (d * frame_scale)
    return max(1.0, need)


@dataclass(frozen=True)
class MobiusResult:
    """Goals (N, 2) m of robot i and everything needed to undo them exactly.

    Robot p goes to ``z = exp(-i*pre_rotation) * frame.to_local(p) + shift``, then ``w = map(z)``,
    then ``goal = out_frame.to_global(magnification * (w - offset))``.
    """

    goals: FloatArray
    frame: LocalFrame
    out_frame: LocalFrame
    map: MobiusMap | None  # None for the paper's formula, which is not a Möbius map
    pre_rotation: float
    shift: complex
    offset: complex
    magnification: float

    def invert(self, goals: FloatArray) -> FloatArray:
        """The exact inverse: positions (N, 2) that these ``goals`` (N, 2) came from."""
        if self.map is None:
            raise InvalidInputError("target.mobius.variant", "the 'paper' formula has no inverse")
        w = self.out_frame.to_local(goals) / self.magnification + self.offset
        z = self.map.inverse()(w)
        return self.frame.to_global((z - self.shift) * np.exp(1j * self.pre_rotation))


MapName = Literal["circle_to_line", "line_to_circle", "reciprocal", "custom"]


def mobius_goals(
    points: FloatArray,
    map_name: MapName,
    *,
    robot_radius: float,
    variant: Literal["exact", "paper"] = "exact",
    magnification: Magnification = "auto",
    margin: float = 0.25,
    custom: MobiusMap | None = None,
    line_offset: float = 1.0,
    rotate_off_pole: bool = True,
    line_angle: float | None = None,
) -> MobiusResult:
    """Goals for method 2 applied to the pattern ``points`` (N, 2); robot radius R in metres.

    - ``circle_to_line``: circle frame; when ``rotate_off_pole`` the frame is first rotated so the
      pole z = -1 sits mid-gap (among the widest gaps, or with ``line_angle`` (rad) any gap at
      least half the widest, the one nearest perpendicular to the line); the line comes out
      through the centroid along ``line_angle`` (default 0, horizontal), so the robots a quarter
      turn from the pole barely move.
    - ``line_to_circle``: the exact inverse, in the line's own frame.
    - ``reciprocal``: w = 1/z in the line frame shifted to ``y = line_offset`` (a line through the
      origin, the pole, would map to itself); gives the irregular circle the paper observed.
    - ``custom``: ``custom`` in the circle frame.
    The image is re-centred on the pattern's centroid and magnified (``auto``: smallest factor >= 1
    that keeps every gap at least ``2R(1 + margin)``).
    """
    if variant == "paper" and map_name != "circle_to_line":
        raise InvalidInputError("target.mobius.variant", "'paper' exists only for circle_to_line")
    pre_rotation = 0.0
    shift = 0j
    fmap: MobiusMap | None
    if map_name in ("circle_to_line", "custom"):
        frame = circle_frame(points)
        out_frame = frame
        if map_name == "custom":
            if custom is None:
                raise InvalidInputError("target.mobius.coefficients", "required for map 'custom'")
            fmap = custom
        else:
            fmap = CIRCLE_TO_LINE if variant == "exact" else None
            # The line goes along `angle` (horizontal by default) and the pole sits mid-gap as
            # nearly perpendicular to it as a wide gap allows (only the widest by default), so
            # the robots a quarter turn from the pole barely move.
            angle = 0.0 if line_angle is None else line_angle
            if rotate_off_pole:
                wide = 1.0 - 1e-9 if line_angle is None else 0.5
                local = frame.to_local(points)
                prefer = angle + math.pi / 2
                pre_rotation = pole_clearing_rotation(local, -1.0 + 0j, prefer, wide=wide)
            # The real axis turned a quarter turn from the pole (at pre_rotation + pi), then
            # snapped to `angle` or `angle + pi`, whichever is nearer.
            same_way = math.cos(pre_rotation + math.pi / 2 - angle) >= 0
            out_rotation = angle if same_way else angle + math.pi
            out_frame = LocalFrame(frame.centre, frame.scale, out_rotation)
    elif map_name in ("line_to_circle", "reciprocal"):
        frame = line_frame(points)
        out_frame = frame
        fmap = LINE_TO_CIRCLE
        if map_name == "reciprocal":
            if not math.isfinite(line_offset) or line_offset == 0:
                raise InvalidInputError("target.mobius.line_offset", "must be finite and non-zero")
            fmap = RECIPROCAL
            shift = 1j * line_offset
    else:
        raise InvalidInputError("target.mobius.map", f"unknown map {map_name!r}")
    z = frame.to_local(points) * np.exp(-1j * pre_rotation) + shift
    w = circle_to_line_paper(z) if fmap is None else fmap(z)
    if not np.isfinite(w).all():
        raise InvalidInputError("start", "a robot maps to infinity")
    offset = complex(w.mean())
    mag = choose_magnification(w, frame.scale, robot_radius, margin, magnification)
    goals = out_frame.to_global(mag * (w - offset))
    return MobiusResult(goals, frame, out_frame, fmap, pre_rotation, shift, offset, mag)
