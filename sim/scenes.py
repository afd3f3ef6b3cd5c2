"""The paper's simulation study (section VI) rebuilt on :mod:`sim.particles`.

A swarm is n robot particles, each tied by a zero-length spring to a *formation slot*: a fixed
(kinematically moved) particle at ``centre + (s_x cos(phi + i*theta), s_y sin(phi + i*theta))``
(MODEL.md section 1; the few lines of formation maths are local here so that the simulator does
not depend on ``planner.formation``). Robots repel each other at short range and are repelled by
the walls (convex polygons, :class:`planner.problem.Obstacle`).

Scenes:

* ``tunnel`` / ``funnel`` (paper, section VI-B): the centroid is a free particle pushed toward a
  goal against drag and repelled by walls. The "net repulsive force on the centroid" is the wall
  repulsion felt at the current formation slots, transferred to the (rigid) virtual structure; we
  sum magnitudes, because in a symmetric tunnel the vector sum cancels. Above ``force_high`` the
  pattern deflates (``s_y`` shrinks, propulsion is reduced); below ``force_low`` it inflates back;
  in between it holds (hysteresis). ``tunnel`` uses a regular pattern, ``funnel`` an irregular one
  (``e != 1``) and converging walls.
* ``macroscopic`` (method 1, section IV, Figure 3): rotate by an offset, deflate ``s_y`` to 0
  (inflating ``s_x`` if the line would be too crowded), corrective rotation, then the inverse.
* ``mobius`` (method 2, section V, Figure 4): circle to line by ``w = i(1-z)/(1+z)`` with the pole
  ``z = -1`` placed mid-gap, magnification, straight-line motion with alternate robots slowed where
  needed; then line to circle by the exact inverse ``z = (i-w)/(i+w)``.

Units: m, s, kg (unit-mass robots). Every run returns a :class:`SceneResult`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.distance import pdist

from planner.formation import ellipse_positions
from planner.geometry import (
    point_segment_distance,
    points_in_convex,
    segment_polygon_distance,
    segments_intersect,
)
from planner.mobius import CIRCLE_TO_LINE, LINE_TO_CIRCLE
from planner.problem import Obstacle
from sim.particles import ParticleSystem

logger = logging.getLogger(__name__)

SCENES = ("tunnel", "funnel", "macroscopic", "mobius")


# --------------------------------------------------------------------------------------------
# Formation maths (MODEL.md sections 1, 3 and 4), from the planner core.

#: The Mobius map ``w = i(1 - z)/(1 + z)`` (pole at -1) and its exact inverse.
circle_to_line = CIRCLE_TO_LINE
line_to_circle = LINE_TO_CIRCLE


def ellipse_slots(
    n: int, s_x: float, s_y: float, phi: float, centre: NDArray[np.float64] | tuple = (0.0, 0.0)
) -> NDArray[np.float64]:
    """Slot positions (n, 2) m: ``centre + (s_x cos a_i, s_y sin a_i)``, a_i = phi + 2 pi i/n."""
    c = np.asarray(centre, dtype=float)
    angles = phi + 2.0 * np.pi * np.arange(n) / n
    return ellipse_positions(angles, s_x, s_y, (float(c[0]), float(c[1])))


def min_distance(points: NDArray[np.float64]) -> float:
    """Smallest pairwise distance of (M, 2) points (inf for fewer than two)."""
    return float(pdist(points).min()) if len(points) > 1 else math.inf


# --------------------------------------------------------------------------------------------
# Walls.


def _closest_on_polygon(
    p: NDArray[np.float64], vertices: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Closest boundary points (M, 2), distances (M,) and inside flags (M,) for a convex polygon."""
    v0 = vertices[None]
    v1 = np.roll(vertices, -1, axis=0)[None]
    ab = v1 - v0
    ap = p[:, None, :] - v0
    s = np.clip(np.sum(ap * ab, axis=2) / np.sum(ab * ab, axis=2), 0.0, 1.0)
    q = v0 + s[..., None] * ab  # (M, V, 2)
    d = np.linalg.norm(p[:, None, :] - q, axis=2)
    k = np.argmin(d, axis=1)
    rows = np.arange(len(p))
    return q[rows, k], d[rows, k], points_in_convex(p, vertices)


def wall_forces(
    p: NDArray[np.float64],
    walls: tuple[Obstacle, ...],
    strength: float,
    reach: float,
    offset: float = 0.0,
    floor: float = 0.02,
) -> NDArray[np.float64]:
    """Repulsion (M, 2) on points ``p`` (M, 2) from every wall.

    With gap ``g = distance - offset`` (clamped at ``floor``), the magnitude is
    ``strength * (1/g**2 - 1/reach**2)`` for ``g < reach`` and zero beyond, directed away from the
    closest wall point (continuous at ``reach``). Inside a wall it pushes out at full strength.
    """
    f = np.zeros_like(p)
    for wall in walls:
        # Only points inside the wall's bounding box grown by the reach can feel it.
        lo = wall.vertices.min(axis=0) - (reach + offset)
        hi = wall.vertices.max(axis=0) + (reach + offset)
        near = np.flatnonzero(np.all((p >= lo) & (p <= hi), axis=1))
        if len(near) == 0:
            continue
        pn = p[near]
        q, d, inside = _closest_on_polygon(pn, wall.vertices)
        g = np.maximum(d - offset, floor)
        mag = np.where(g < reach, strength * (1.0 / g**2 - 1.0 / reach**2), 0.0)
        mag = np.where(inside, strength * (1.0 / floor**2 - 1.0 / reach**2), mag)
        u = pn - q
        norm = np.linalg.norm(u, axis=1)
        u = np.divide(u, norm[:, None], out=np.zeros_like(u), where=norm[:, None] > 0)
        u[inside] = -u[inside]
        f[near] += mag[:, None] * u
    return f


def _tunnel_walls(x0: float, x1: float, half_gap: float, depth: float = 2.5) -> tuple:
    top = Obstacle.from_points([[x0, half_gap], [x1, half_gap], [x1, depth], [x0, depth]])
    bottom = Obstacle.from_points([[x0, -depth], [x1, -depth], [x1, -half_gap], [x0, -half_gap]])
    return (top, bottom)


def _funnel_walls(
    x0: float, x1: float, x2: float, mouth: float, throat: float, depth: float = 3.0
) -> tuple:
    """Walls converging from half-gap ``mouth`` at x0 to ``throat`` at x1, straight to x2.

    Each wall is one convex polygon: its inner boundary (descending line, then flat) is convex.
    """
    top = Obstacle.from_points([[x0, mouth], [x1, throat], [x2, throat], [x2, depth], [x0, depth]])
    bottom = Obstacle.from_points(
        [[x0, -depth], [x2, -depth], [x2, -throat], [x1, -throat], [x0, -mouth]]
    )
    return (top, bottom)


# --------------------------------------------------------------------------------------------
# Results and the common swarm.


@dataclass(frozen=True)
class SwarmParams:
    """Robot and controller constants shared by every scene (m, s, kg, N)."""

    radius: float = 0.1
    formation_radius: float = 1.0
    margin: float = 0.2  # slots keep 2R*(1 + margin) apart
    slot_speed: float = 0.25  # scripted slot speed (m/s) in the transformation scenes
    spring_strength: float = 20.0
    spring_damping: float = 8.9  # ~critical for unit mass
    drag: float = 0.5
    # Safety forces scale with R so that a scene behaves the same at any robot size: the
    # robot-robot repulsion has strength robot_repulsion * R**2 (N m^2) and acts only closer than
    # 2R(1 + margin/2), i.e. never between slots that keep the planned spacing; the wall
    # repulsion has strength wall_repulsion * R**2 and acts within a gap of wall_reach * R.
    robot_repulsion: float = 8.0
    wall_repulsion: float = 0.2
    wall_reach: float = 1.2
    dt: float = 0.01
    integrator: str = "euler"
    settle_tol: float = (
        0.2  # in units of R: a transformation is done when every robot is this close
    )

    @property
    def need(self) -> float:
        """Smallest slot spacing the planners allow, 2R(1 + margin), m."""
        return 2.0 * self.radius * (1.0 + self.margin)


@dataclass(frozen=True)
class SceneResult:
    """A scene run. Arrays: ``times`` (T,) s, ``positions`` (T, n, 2) m, ``centroid`` (T, 2) m,
    ``s_x``, ``s_y`` (T,) m, ``repulsion`` (T,) N, ``state`` (T,) strings."""

    scene: str
    n: int
    radius: float
    times: NDArray[np.float64]
    positions: NDArray[np.float64]
    centroid: NDArray[np.float64]
    s_x: NDArray[np.float64]
    s_y: NDArray[np.float64]
    state: tuple[str, ...]
    repulsion: NDArray[np.float64]
    walls: tuple[Obstacle, ...]
    time_taken: float
    completed: bool
    min_separation: float
    min_wall_clearance: float  # smallest centre-to-wall distance minus R (m); inf without walls
    touched_wall: bool
    passed_through_wall: bool
    extra: dict = field(default_factory=dict)

    def to_dict(self, every: int = 10) -> dict[str, object]:
        """JSON-ready summary plus the trajectory sampled every ``every`` steps."""

        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        sl = slice(None, None, max(1, every))
        return {
            "scene": self.scene,
            "n": self.n,
            "radius": self.radius,
            "time_taken": self.time_taken,
            "completed": self.completed,
            "min_separation": num(self.min_separation),
            "collision_free": bool(self.min_separation >= 2.0 * self.radius),
            "min_wall_clearance": num(self.min_wall_clearance),
            "touched_wall": self.touched_wall,
            "passed_through_wall": self.passed_through_wall,
            "states_visited": sorted(set(self.state)),
            "extra": self.extra,
            "walls": [w.vertices.tolist() for w in self.walls],
            "trajectory": {
                "times": self.times[sl].tolist(),
                "positions": self.positions[sl].tolist(),
                "centroid": self.centroid[sl].tolist(),
                "s_x": self.s_x[sl].tolist(),
                "s_y": self.s_y[sl].tolist(),
                "state": list(self.state[sl]),
                "repulsion": self.repulsion[sl].tolist(),
            },
        }


class _Swarm:
    """Robots (indices 0..n-1) on springs to fixed slot particles (n..2n-1) plus wall safety."""

    def __init__(self, slots: NDArray[np.float64], walls: tuple[Obstacle, ...], p: SwarmParams):
        self.n = len(slots)
        self.p = p
        self.walls = walls
        self.sys = ParticleSystem(drag=p.drag, integrator=p.integrator)
        self.robots = self.sys.make_particles(slots, mass=1.0)
        self.slots = self.sys.make_particles(slots, mass=1.0, fixed=True)
        self.sys.make_springs(self.robots, self.slots, p.spring_strength, p.spring_damping)
        if self.n > 1:
            i, j = np.triu_indices(self.n, 1)
            self.sys.make_attractions(
                self.robots[i],
                self.robots[j],
                -p.robot_repulsion * p.radius**2,
                p.radius,
                2.0 * p.radius * (1.0 + 0.5 * p.margin),
            )
        if walls:
            self.sys.external.append(self._wall_push)

    def _wall_push(self, x: NDArray, v: NDArray, t: float) -> NDArray:
        f = np.zeros_like(x)
        f[self.robots] = wall_forces(
            x[self.robots],
            self.walls,
            self.p.wall_repulsion * self.p.radius**2,
            self.p.wall_reach * self.p.radius,
            self.p.radius,
        )
        return f

    def set_slots(self, slots: NDArray[np.float64], dt: float) -> None:
        self.sys.v[self.slots] = (slots - self.sys.x[self.slots]) / dt
        self.sys.x[self.slots] = slots

    @property
    def positions(self) -> NDArray[np.float64]:
        return self.sys.x[self.robots].copy()


def _wall_stats(
    traj: NDArray[np.float64], walls: tuple[Obstacle, ...], radius: float
) -> tuple[float, bool, bool]:
    """(min clearance minus R, touched, passed through) over a trajectory (T, n, 2)."""
    if not walls:
        return math.inf, False, False
    a = traj[:-1].reshape(-1, 2)
    b = traj[1:].reshape(-1, 2)
    clearance = math.inf
    through = False
    for w in walls:
        # The distance between bounding boxes bounds the exact distance from below: evaluate
        # segments in order of that bound and stop once the bound exceeds the best so far.
        lo, hi = w.vertices.min(axis=0), w.vertices.max(axis=0)
        box = np.maximum(np.maximum(lo - np.maximum(a, b), np.minimum(a, b) - hi), 0.0)
        box_d = np.linalg.norm(box, axis=1)
        order = np.argsort(box_d)
        for k in range(0, len(order), 4096):
            idx = order[k : k + 4096]
            if box_d[idx[0]] >= clearance:
                break
            d = segment_polygon_distance(a[idx], b[idx], w.vertices)
            clearance = min(clearance, float(d.min()))
            through |= bool(np.any(d == 0.0))
    return clearance - radius, clearance < radius, through


def _min_separation(traj: NDArray[np.float64]) -> float:
    n = traj.shape[1]
    if n < 2:
        return math.inf
    i, j = np.triu_indices(n, 1)
    return float(np.linalg.norm(traj[:, i] - traj[:, j], axis=2).min())


# --------------------------------------------------------------------------------------------
# Tunnel and funnel: force-driven deflation with hysteresis.


@dataclass(frozen=True)
class DriveParams:
    """Centroid drive and the deflation state machine (forces in N, rates in m/s)."""

    propulsion: float = 1.0
    centroid_drag: float = 2.0  # cruise speed = propulsion / centroid_drag
    slow_factor: float = 0.25  # propulsion scale while deflating
    centroid_wall_strength: float = 0.05
    centroid_wall_reach: float = 0.3
    sensor_strength: float = 1.0
    sensor_reach: float = 0.6
    force_high: float = 1.0 / 0.35**2 - 1.0 / 0.6**2  # one slot 0.35 m from a wall
    force_low: float = 1.0 / 0.5**2 - 1.0 / 0.6**2  # one slot 0.5 m from a wall
    rate: float = 0.5
    goal_tol: float = 0.05


def _scene_result(
    scene: str,
    n: int,
    p: SwarmParams,
    walls: tuple,
    completed: bool,
    rec_t: list,
    rec_x: list,
    rec_c: list,
    rec_sx: list,
    rec_sy: list,
    rec_state: list,
    rec_f: list,
    extra: dict,
) -> SceneResult:
    """A SceneResult from a run's per-step records, with its separation and wall statistics."""
    traj = np.array(rec_x)
    clearance, touched, through = _wall_stats(traj, walls, p.radius)
    return SceneResult(
        scene=scene,
        n=n,
        radius=p.radius,
        times=np.array(rec_t),
        positions=traj,
        centroid=np.array(rec_c),
        s_x=np.array(rec_sx),
        s_y=np.array(rec_sy),
        state=tuple(rec_state),
        repulsion=np.array(rec_f, dtype=float),
        walls=walls,
        time_taken=float(rec_t[-1]),
        completed=completed,
        min_separation=_min_separation(traj),
        min_wall_clearance=clearance,
        touched_wall=touched,
        passed_through_wall=through,
        extra=extra,
    )


def run_driven(
    scene: str,
    n: int,
    e: float,
    walls: tuple[Obstacle, ...],
    start: tuple[float, float],
    goal: tuple[float, float],
    *,
    phi: float = 0.0,
    params: SwarmParams | None = None,
    drive: DriveParams | None = None,
    max_steps: int = 6000,
) -> SceneResult:
    """Drive a pattern (n robots, elongation ``e``) from ``start`` to ``goal`` past ``walls``."""
    p = params or SwarmParams()
    d = drive or DriveParams()
    sx0 = p.formation_radius * e
    sy0 = p.formation_radius / e
    floor = sy0
    for s in np.linspace(sy0, 0.0, 101):
        if min_distance(ellipse_slots(n, sx0, s, phi)) < p.need:
            break
        floor = float(s)
    centre = np.array(start, dtype=float)
    goal_v = np.array(goal, dtype=float)
    swarm = _Swarm(ellipse_slots(n, sx0, sy0, phi, centre), walls, p)
    c_idx = swarm.sys.make_particles(centre[None], mass=1.0)[0]
    state = "cruise"
    s_y = sy0
    prop_scale = [1.0]

    def drive_force(x: NDArray, v: NDArray, t: float) -> NDArray:
        f = np.zeros_like(x)
        to_goal = goal_v - x[c_idx]
        dist = float(np.linalg.norm(to_goal))
        if dist > 0:
            f[c_idx] = d.propulsion * prop_scale[0] * min(1.0, dist) * to_goal / dist
        f[c_idx] += (
            -d.centroid_drag * v[c_idx]
            + wall_forces(x[c_idx][None], walls, d.centroid_wall_strength, d.centroid_wall_reach)[0]
        )
        return f

    swarm.sys.external.append(drive_force)
    rec_t, rec_x, rec_c, rec_sx, rec_sy, rec_state, rec_f = [], [], [], [], [], [], []
    completed = False
    for _ in range(max_steps):
        c = swarm.sys.x[c_idx].copy()
        slots = ellipse_slots(n, sx0, s_y, phi, c)
        pressure = float(
            np.linalg.norm(
                wall_forces(slots, walls, d.sensor_strength, d.sensor_reach), axis=1
            ).sum()
        )
        # Hysteresis: deflate above force_high, inflate below force_low, hold in between.
        if pressure > d.force_high and s_y > floor:
            state = "deflating"
        elif pressure < d.force_low and s_y < sy0:
            state = "inflating"
        elif state in ("deflating", "inflating") or s_y < sy0:
            state = "deflated" if s_y < sy0 else "cruise"
        if state == "deflating":
            s_y = max(floor, s_y - d.rate * p.dt)
        elif state == "inflating":
            s_y = min(sy0, s_y + d.rate * p.dt)
            if s_y >= sy0:
                state = "cruise"
        prop_scale[0] = d.slow_factor if state == "deflating" else 1.0
        swarm.set_slots(ellipse_slots(n, sx0, s_y, phi, c), p.dt)
        rec_t.append(swarm.sys.time)
        rec_x.append(swarm.positions)
        rec_c.append(c)
        rec_sx.append(sx0)
        rec_sy.append(s_y)
        rec_state.append(state)
        rec_f.append(pressure)
        if np.linalg.norm(c - goal_v) < d.goal_tol:
            completed = True
            break
        swarm.sys.step(p.dt)
    extra = {"e": e, "s_x": sx0, "s_y_nominal": sy0, "s_y_floor": floor, "s_y_min": min(rec_sy)}
    return _scene_result(
        scene, n, p, walls, completed, rec_t, rec_x, rec_c, rec_sx, rec_sy, rec_state, rec_f, extra
    )


def run_tunnel(n: int = 5, *, params: SwarmParams | None = None, max_steps: int = 6000):
    """Regular pattern (e = 1) through a straight tunnel of half-gap 0.5 m (walls x in [2, 6])."""
    walls = _tunnel_walls(2.0, 6.0, 0.5)
    return run_driven(
        "tunnel", n, 1.0, walls, (-1.5, 0.0), (9.5, 0.0), params=params, max_steps=max_steps
    )


def run_funnel(n: int = 5, *, params: SwarmParams | None = None, max_steps: int = 6000):
    """Irregular pattern (e = 1.25) through walls converging from half-gap 1.4 m to 0.5 m."""
    walls = _funnel_walls(2.0, 6.0, 8.0, 1.4, 0.5)
    return run_driven(
        "funnel", n, 1.25, walls, (-1.5, 0.0), (11.5, 0.0), params=params, max_steps=max_steps
    )


# --------------------------------------------------------------------------------------------
# Scripted transformations (methods 1 and 2).


@dataclass(frozen=True)
class Phase:
    """A scripted stretch of slot motion: ``slots(tau)`` (n, 2) for ``tau`` in [0, 1]."""

    name: str
    duration: float
    slots: Callable[[float], NDArray[np.float64]]
    s_x: Callable[[float], float]
    s_y: Callable[[float], float]


def _primitive_phase(
    name: str,
    n: int,
    a: tuple[float, float, float],
    b: tuple[float, float, float],
    centre: NDArray[np.float64],
    speed: float,
) -> Phase:
    """Linear path through (phi, s_x, s_y) from ``a`` to ``b``, timed so no slot beats ``speed``."""
    taus = np.linspace(0.0, 1.0, 201)

    def prim(tau: float) -> tuple[float, float, float]:
        return tuple(float(x + tau * (y - x)) for x, y in zip(a, b, strict=True))  # type: ignore

    pts = np.array([ellipse_slots(n, prim(t)[1], prim(t)[2], prim(t)[0], centre) for t in taus])
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=2).sum(axis=0).max())
    return Phase(
        name,
        length / speed,
        lambda tau: ellipse_slots(n, prim(tau)[1], prim(tau)[2], prim(tau)[0], centre),
        lambda tau: prim(tau)[1],
        lambda tau: prim(tau)[2],
    )


def line_gap(n: int, phi: float) -> float:
    """Smallest gap of the deflated pattern (s_y = 0, unit s_x) at orientation ``phi``."""
    x = np.sort(np.cos(phi + 2.0 * np.pi * np.arange(n) / n))
    return float(np.diff(x).min())


def macroscopic_plan(
    n: int, p: SwarmParams, centre: NDArray[np.float64] | tuple = (0.0, 0.0), phi0: float = 0.0
) -> tuple[list[Phase], dict]:
    """Method 1 as phases: rotate by an offset, deflate (inflating s_x if needed), correct.

    The line ``x_i = s_x cos(phi + i theta)`` has coincidences exactly at ``phi = k pi/n``, so
    every rotation stays inside one interval ``(k pi/n, (k+1) pi/n)`` (the order along the line
    never changes, so no two robots cross). The corrective rotation goes to ``phi*``, the angle of
    that interval that maximises the smallest gap (0.01 degree grid). The offset is the smallest
    whole degree past ``phi0`` whose line already keeps ``2R(1 + margin)`` at ``s_x = r``, all the
    way along the corrective rotation; if there is none, the first rotation goes straight to
    ``phi*``, ``s_x`` is inflated just enough (during the deflation), and the corrective rotation
    is not needed.
    """
    r = p.formation_radius
    c = np.asarray(centre, dtype=float)
    width = math.pi / n
    k = math.floor(phi0 / width + 1e-9)
    grid = np.linspace(k * width, (k + 1) * width, int(math.degrees(width) * 100) + 1)[1:-1]
    gaps = np.array([line_gap(n, g) for g in grid])
    best = float(grid[int(np.argmax(gaps))])

    def path_gap(a: float, b: float) -> float:
        return min(line_gap(n, g) for g in np.linspace(a, b, 60))

    offset = None
    for deg in range(1, int(math.degrees(width)) + 1):
        phi = phi0 + math.radians(deg)
        if phi >= (k + 1) * width:
            break
        if r * path_gap(phi, best) >= p.need:
            offset = phi - phi0
            break
    if offset is None:
        phi1, s_x = best, max(r, p.need / line_gap(n, best))
    else:
        phi1, s_x = phi0 + offset, r
    phases = [
        _primitive_phase("rotate", n, (phi0, r, r), (phi1, r, r), c, p.slot_speed),
        _primitive_phase("deflate", n, (phi1, r, r), (phi1, s_x, 0.0), c, p.slot_speed),
    ]
    if abs(best - phi1) > 1e-9:
        phases.append(
            _primitive_phase(
                "corrective_rotation", n, (phi1, s_x, 0.0), (best, s_x, 0.0), c, p.slot_speed
            )
        )
    info = {
        "method": "macroscopic",
        "offset_deg": math.degrees(phi1 - phi0),
        "corrective_rotation_deg": math.degrees(best - phi1),
        "s_x_line": s_x,
        "inflated": s_x > r,
        "line_min_gap": s_x * line_gap(n, best),
    }
    return phases, info


@dataclass(frozen=True)
class LineSchedule:
    """Timing of straight-line motion: robot i is at ``start_i + progress[k, i] * (goal_i -
    start_i)`` at ``times[k]`` (uniform grid, s); linear in between. ``progress`` (K+1, n) is
    non-decreasing in [0, 1]. ``min_separation`` (m) is the smallest planned distance at the
    samples; ``waits`` counts robots that were delayed, slowed or made to pause."""

    times: NDArray[np.float64]
    progress: NDArray[np.float64]
    min_separation: float
    waits: int

    @property
    def duration(self) -> float:
        done = np.all(self.progress >= 1.0 - 1e-12, axis=1)
        return float(self.times[int(np.argmax(done))]) if done.any() else float(self.times[-1])

    def positions(self, starts: NDArray, goals: NDArray, t: float) -> NDArray[np.float64]:
        """Positions (n, 2) at time ``t`` (s)."""
        frac = np.array([np.interp(t, self.times, self.progress[:, i]) for i in range(len(starts))])
        return starts + frac[:, None] * (goals - starts)

    def reversed(self) -> LineSchedule:
        """The same motion played backwards (goals to starts): identical separations."""
        k = int(np.searchsorted(self.times, self.duration - 1e-12))
        prog = 1.0 - self.progress[: k + 1][::-1]
        return LineSchedule(self.times[: k + 1], prog, self.min_separation, self.waits)


def schedule_straight_lines(
    starts: NDArray[np.float64],
    goals: NDArray[np.float64],
    speed: float,
    need: float,
    *,
    check_dt: float = 0.05,
    max_delay: float = 30.0,
    delay_step: float = 0.25,
    repairs: int = 3,
) -> LineSchedule:
    """Time straight lines so that robots keep ``need`` m apart (checked every ``check_dt`` s).

    The paper's rule, "alternate robots decelerated": even robots are scheduled first, then odd
    ones; each takes the earliest-finishing option that keeps ``need`` from every robot already
    scheduled: a start delay (steps of ``delay_step``) with a speed factor of 1, 0.8, 0.6 or 0.4.
    Robots that find nothing move to the front of the order and the schedule is rebuilt (up to
    ``repairs`` times). Orders tried: alternate; then the precedence order of the static
    conflicts (if i's path passes near j's start, j goes first; near j's goal, i goes first);
    then longest path first. The best schedule is kept. Between samples the separation can be
    lower than planned by at most ``speed * check_dt`` (0.0125 m at the defaults).
    """
    n = len(starts)
    delta = goals - starts
    lengths = np.maximum(np.linalg.norm(delta, axis=1), 1e-12)
    factors = (1.0, 0.8, 0.6, 0.4)
    horizon = (
        max_delay
        + 3.0 * float(lengths.max()) / (factors[-1] * speed)
        + float(lengths.sum()) / speed
    )
    times = np.arange(0.0, horizon + check_dt, check_dt)
    step = int(round(delay_step / check_dt))
    # Distance between every two straight paths (segments): pairs farther than need never meet.
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    a, b, c, d = starts[ii], goals[ii], starts[jj], goals[jj]
    path_gap = np.minimum.reduce(
        [
            point_segment_distance(a, c, d),
            point_segment_distance(b, c, d),
            point_segment_distance(c, a, b),
            point_segment_distance(d, a, b),
        ]
    )
    path_gap = np.where(segments_intersect(a, b, c, d), 0.0, path_gap).reshape(n, n)

    def finish_index(prog: NDArray) -> NDArray:
        done = prog >= 1.0 - 1e-12
        return np.where(done.any(axis=0), np.argmax(done, axis=0), len(times))

    def constant_options(i: int, others: NDArray, k_busy: int) -> tuple | None:
        """Best (finish index, sep, progress) among delay x speed-factor options, or None."""
        best = None
        fallback = None
        k_delays = np.arange(0, min(k_busy, int(max_delay / check_dt)) + step + 1, step)
        for f in factors:
            v = f * speed
            k_run = int(math.ceil(lengths[i] / (v * check_dt)))
            if best is not None and k_run >= best[0]:
                break
            k_end = min(len(times), max(k_busy, int(k_delays[-1]) + k_run) + 2)
            t = times[:k_end]
            frac = np.clip((t[None] - times[k_delays][:, None]) * v / lengths[i], 0.0, 1.0)
            mine = starts[i] + frac[..., None] * delta[i]  # (D, T, 2)
            oth = others[:k_end]  # (T, m, 2)
            dx = oth[None, :, :, 0] - mine[:, :, None, 0]
            dy = oth[None, :, :, 1] - mine[:, :, None, 1]
            sep = np.sqrt((dx * dx + dy * dy).min(axis=(1, 2)))
            ok = np.flatnonzero(sep >= need)
            if len(ok):
                kk = int(ok[0])
                fin = int(k_delays[kk]) + k_run
                if best is None or fin < best[0]:
                    prog = np.clip((times - times[k_delays[kk]]) * v / lengths[i], 0.0, 1.0)
                    best = (fin, float(sep[kk]), prog)
            kk = int(np.argmax(sep))
            if fallback is None or sep[kk] > fallback[1]:
                prog = np.clip((times - times[k_delays[kk]]) * v / lengths[i], 0.0, 1.0)
                fallback = (len(times), float(sep[kk]), prog)
        return best, fallback

    def run(order: list[int]) -> tuple[NDArray, float, list[int], int]:
        prog = np.zeros((len(times), n))
        done: list[int] = []
        failed: list[int] = []
        worst = math.inf
        waits = 0
        for i in order:
            near = [j for j in done if path_gap[i, j] < need]
            if not near:  # the two straight paths never come within need: timing is free
                prog[:, i] = np.clip(times * speed / lengths[i], 0.0, 1.0)
                if done:
                    worst = min(worst, float(path_gap[i, done].min()))
                done.append(i)
                continue
            others = starts[near][None] + prog[:, near][..., None] * delta[near][None]
            k_busy = int(finish_index(prog[:, near]).max())
            best, fallback = constant_options(i, others, k_busy)
            if best is None:
                best = fallback
                failed.append(i)
            prog[:, i] = best[2]
            worst = min(worst, best[1])
            waits += int(np.any(best[2][1:] < np.clip(times[1:] * speed / lengths[i], 0, 1) - 1e-9))
            done.append(i)
        return prog, worst, failed, waits

    alternate = list(range(0, n, 2)) + list(range(1, n, 2))
    result = None
    orders = (
        alternate,
        _precedence_order(starts, goals, need, alternate),
        [int(i) for i in np.argsort(-lengths, kind="stable")],
    )
    for order in orders:
        for _ in range(repairs + 1):
            attempt = run(order)
            if result is None or attempt[1] > result[1]:
                result = attempt
            if not attempt[2]:
                break
            order = attempt[2] + [i for i in order if i not in attempt[2]]
        if result[1] >= need:
            break
    prog, worst, _, waits = result
    if worst < need:
        logger.info("straight lines keep only %.3g m (< %.3g m)", worst, need)
    sched = LineSchedule(times, prog, worst, waits)
    k = int(np.searchsorted(times, sched.duration - 1e-12))
    return LineSchedule(times[: k + 1], prog[: k + 1], worst, waits)


def _precedence_order(
    starts: NDArray, goals: NDArray, need: float, tie_order: list[int]
) -> list[int]:
    """Robot order from static conflicts (Kahn's algorithm, ties and cycles by ``tie_order``).

    If robot i's straight path passes within ``need`` of robot j's start, j must leave first;
    if it passes within ``need`` of j's goal, i must pass before j arrives.
    """
    n = len(starts)
    before = [set() for _ in range(n)]  # before[i]: robots that must be scheduled before i
    for i in range(n):
        near_start = point_segment_distance(starts, starts[i][None], goals[i][None]) < need
        near_goal = point_segment_distance(goals, starts[i][None], goals[i][None]) < need
        for j in range(n):
            if j == i:
                continue
            if near_start[j]:
                before[i].add(j)
            if near_goal[j]:
                before[j].add(i)
    order: list[int] = []
    left = list(tie_order)
    while left:
        ready = [i for i in left if not (before[i] - set(order))]
        pick = ready[0] if ready else left[0]  # a cycle: break it in tie order
        order.append(pick)
        left.remove(pick)
    return order


def _straight_phase(
    name: str, starts: NDArray, goals: NDArray, schedule: LineSchedule, sx: float, sy: float
) -> Phase:
    duration = schedule.duration

    def slots(tau: float) -> NDArray[np.float64]:
        return schedule.positions(starts, goals, tau * duration)

    return Phase(name, duration, slots, lambda tau: sx, lambda tau: sy)


@dataclass(frozen=True)
class MobiusPlan:
    """Method 2's circle-to-line step: slot ``phases``, the polygon ``starts`` (n, 2) m, the
    line ``goals`` (n, 2) m, ``magnification``, local rotation ``rho`` (rad) and the straight-line
    ``schedule``; ``info`` is JSON-ready."""

    phases: list[Phase]
    info: dict
    starts: NDArray[np.float64]
    goals: NDArray[np.float64]
    magnification: float
    rho: float
    schedule: LineSchedule


def mobius_plan(
    n: int, p: SwarmParams, centre: NDArray[np.float64] | tuple = (0.0, 0.0), phi0: float = 0.0
) -> MobiusPlan:
    """Method 2, circle to line (see :class:`MobiusPlan`).

    Local frame: centroid at 0, unit radius, rotated by ``rho`` so that the pole ``z = -1`` sits
    mid-gap between robots n-1 and 0. The line ``w = tan(alpha/2)`` is laid along global x, scaled
    by ``M r`` with ``M = max(1/max|w|, need/(r * smallest gap of w))``: the line spans at least
    the formation's diameter and every gap is at least ``2R(1 + margin)``.
    """
    r = p.formation_radius
    c = np.asarray(centre, dtype=float)
    starts = ellipse_slots(n, r, r, phi0, c)
    # Any gap may hold the pole: rho_j sends the gap between robots j-1 and j to pi. Mapping back
    # to the global frame turns the real axis into the line through the centroid at angle -rho;
    # pick the gap that makes this line closest to the x axis (exactly, for odd n).
    rhos = math.pi + math.pi / n + 2.0 * math.pi * np.arange(n) / n - phi0
    tilts = np.angle(np.exp(-2j * rhos)) / 2.0  # line angle wrapped to (-pi/2, pi/2]
    j = int(np.argmin(np.abs(tilts)))
    rho, tilt = float(rhos[j]), float(tilts[j])
    z = np.exp(1j * rho) * ((starts[:, 0] - c[0]) + 1j * (starts[:, 1] - c[1])) / r
    w = circle_to_line(z).real
    gaps = np.diff(np.sort(w))
    mag = max(1.0 / float(np.abs(w).max()), p.need / (r * float(gaps.min())))
    q = mag * r * w * np.exp(-1j * rho)
    goals = c[None] + np.stack([q.real, q.imag], axis=1)
    schedule = schedule_straight_lines(starts, goals, p.slot_speed, p.need)
    # If the margin cannot be kept everywhere, settle for 2R plus the sampling allowance, which
    # still guarantees 2R in continuous time for the slots.
    floor = 2.0 * p.radius + p.slot_speed * 0.05
    if schedule.min_separation < floor:
        retry = schedule_straight_lines(starts, goals, p.slot_speed, floor)
        if retry.min_separation > schedule.min_separation:
            schedule = retry
    if schedule.min_separation < floor:
        logger.warning(
            "method 2, n = %d: slot paths keep only %.3g m (< 2R + allowance = %.3g m)",
            n,
            schedule.min_separation,
            floor,
        )
    phase = _straight_phase("circle_to_line", starts, goals, schedule, r, 0.0)
    info = {
        "method": "mobius",
        "rho_deg": math.degrees(rho),
        "line_angle_deg": math.degrees(tilt),
        "magnification": mag,
        "line_half_length": float(mag * r * np.abs(w).max()),
        "line_min_gap": float(mag * r * gaps.min()),
        "robots_slowed_or_delayed": schedule.waits,
        "planned_min_separation": schedule.min_separation,
    }
    return MobiusPlan([phase], info, starts, goals, mag, rho, schedule)


def mobius_inverse(
    line: NDArray[np.float64], centre: NDArray[np.float64], r: float, mag: float, rho: float
) -> NDArray[np.float64]:
    """Line back to circle with the exact inverse: positions (n, 2) on the original polygon.

    ``line`` (n, 2) lies on the line through ``centre`` at angle ``-rho`` (see :func:`mobius_plan`).
    """
    q = (line[:, 0] - centre[0]) + 1j * (line[:, 1] - centre[1])
    w = (q * np.exp(1j * rho)).real / (mag * r) + 0j
    z = line_to_circle(w) * np.exp(-1j * rho)
    return centre[None] + r * np.stack([z.real, z.imag], axis=1)


def run_scripted(
    scene: str,
    phases: list[Phase],
    walls: tuple[Obstacle, ...],
    p: SwarmParams,
    *,
    max_steps: int = 20_000,
    extra: dict | None = None,
) -> SceneResult:
    """Move the slots through ``phases``; robots follow on springs. Done when, after the script,
    every robot is within ``settle_tol * R`` of its final slot (that time is ``time_taken``)."""
    first = phases[0].slots(0.0)
    n = len(first)
    swarm = _Swarm(first, walls, p)
    bounds = np.cumsum([0.0] + [ph.duration for ph in phases])
    script_end = float(bounds[-1])
    final = phases[-1].slots(1.0)
    rec_t, rec_x, rec_c, rec_sx, rec_sy, rec_state = [], [], [], [], [], []
    completed = False
    phase_times = {}
    for _ in range(max_steps):
        t = swarm.sys.time
        k = int(np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(phases) - 1))
        ph = phases[k]
        tau = 1.0 if ph.duration <= 0 else min(1.0, (t - bounds[k]) / ph.duration)
        name = ph.name if t < script_end else "settle"
        phase_times.setdefault(name, t)
        slots = ph.slots(tau)
        swarm.set_slots(slots, p.dt)
        x = swarm.positions
        rec_t.append(t)
        rec_x.append(x)
        rec_c.append(slots.mean(axis=0))
        rec_sx.append(ph.s_x(tau))
        rec_sy.append(ph.s_y(tau))
        rec_state.append(name)
        if t >= script_end and np.linalg.norm(x - final, axis=1).max() <= p.settle_tol * p.radius:
            completed = True
            break
        swarm.sys.step(p.dt)
    info = dict(extra or {})
    info.update({"script_time": script_end, "phase_start_times": phase_times})
    rec_f = [0.0] * len(rec_t)  # scripted: no wall forces drive it
    return _scene_result(
        scene, n, p, walls, completed, rec_t, rec_x, rec_c, rec_sx, rec_sy, rec_state, rec_f, info
    )


def _rotate_points(points: NDArray, centre: NDArray, angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    rel = points - centre[None]
    return centre[None] + rel @ np.array([[c, s], [-s, c]])


def _rigid_rotation_phase(
    name: str, points: NDArray, centre: NDArray, angle: float, speed: float
) -> Phase:
    """Rotate slots rigidly about ``centre`` by ``angle`` (rad); no slot faster than ``speed``."""
    reach = float(np.linalg.norm(points - centre[None], axis=1).max())
    return Phase(
        name,
        reach * abs(angle) / speed,
        lambda tau: _rotate_points(points, centre, tau * angle),
        lambda tau: math.nan,
        lambda tau: 0.0,
    )


def _translate_phase(name: str, slots: NDArray, shift: NDArray, speed: float, sx, sy) -> Phase:
    dist = float(np.linalg.norm(shift))
    return Phase(
        name, dist / speed, lambda tau: slots + tau * shift[None], lambda t: sx, lambda t: sy
    )


def run_macroscopic(n: int = 5, *, params: SwarmParams | None = None, max_steps: int = 20_000):
    """Method 1 (Figure 3): rotate, deflate, correct; pass a tunnel as a line; inflate back."""
    p = params or SwarmParams(radius=0.05)
    c0 = np.zeros(2)
    phases, info = macroscopic_plan(n, p, c0)
    line = phases[-1].slots(1.0)
    s_x = info["s_x_line"]
    shift = np.array([2.0 * s_x + 4.0, 0.0])
    walls = _tunnel_walls(s_x + 0.5, s_x + 3.5, 3 * p.radius + 0.05)
    phases.append(_translate_phase("translate", line, shift, p.slot_speed, s_x, 0.0))
    c1 = c0 + shift
    r = p.formation_radius
    phi_line = math.radians(info["offset_deg"] + info["corrective_rotation_deg"])
    phases.append(
        _primitive_phase("inflate", n, (phi_line, s_x, 0.0), (phi_line, r, r), c1, p.slot_speed)
    )
    return run_scripted("macroscopic", phases, walls, p, max_steps=max_steps, extra=info)


def run_mobius(n: int = 17, *, params: SwarmParams | None = None, max_steps: int = 20_000):
    """Method 2 (Figure 4): circle to line, pass a tunnel as a line, line to circle (exact)."""
    p = params or SwarmParams(radius=0.05)
    c0 = np.zeros(2)
    plan = mobius_plan(n, p, c0)
    phases, info, starts, line, mag = (
        list(plan.phases),
        dict(plan.info),
        plan.starts,
        plan.goals,
        plan.magnification,
    )
    half = info["line_half_length"]
    shift = np.array([2.0 * half + 4.0, 0.0])
    walls = _tunnel_walls(half + 0.5, half + 3.5, 3 * p.radius + 0.05)
    tilt = math.radians(info["line_angle_deg"])
    flat = _rotate_points(line, c0, -tilt)
    if abs(tilt) > 1e-12:  # even n: the line comes out tilted by pi/n; turn it rigidly to x
        phases.append(_rigid_rotation_phase("rotate_line", line, c0, -tilt, p.slot_speed))
    phases.append(_translate_phase("translate", flat, shift, p.slot_speed, p.formation_radius, 0))
    c1 = c0 + shift
    if abs(tilt) > 1e-12:
        phases.append(
            _rigid_rotation_phase("rotate_line_back", flat + shift[None], c1, tilt, p.slot_speed)
        )
    back = mobius_inverse(line + shift[None], c1, p.formation_radius, mag, plan.rho)
    # Line to circle is circle to line played backwards (same lines), so reuse its timing.
    phases.append(
        _straight_phase(
            "line_to_circle",
            line + shift[None],
            back,
            plan.schedule.reversed(),
            p.formation_radius,
            p.formation_radius,
        )
    )
    info["inverse_restores_polygon_error"] = float(np.abs(back - (starts + shift[None])).max())
    return run_scripted("mobius", phases, walls, p, max_steps=max_steps, extra=info)


def run_scene(name: str, n: int, *, max_steps: int | None = None) -> SceneResult:
    """Run one named scene (see :data:`SCENES`) with ``n`` robots."""
    runners = {
        "tunnel": run_tunnel,
        "funnel": run_funnel,
        "macroscopic": run_macroscopic,
        "mobius": run_mobius,
    }
    if name not in runners:
        raise ValueError(f"unknown scene {name!r}; choose one of {', '.join(SCENES)}")
    kwargs = {} if max_steps is None else {"max_steps": max_steps}
    return runners[name](n, **kwargs)
