"""The driven scenes of the paper's section VI-B: a pattern pushed through a tunnel or a funnel.

The centroid is a free particle pushed toward a goal against drag and repelled by the walls; the
slots sit on the pattern around it (:func:`planner.formation.ellipse_positions`, docs/model.md
section 1). The "net repulsive force on the centroid" is the wall repulsion felt at the current
slots, transferred to the (rigid) virtual structure; we sum magnitudes, because in a symmetric
tunnel the vector sum cancels. Above ``force_high`` the pattern deflates (``s_y`` shrinks,
propulsion is reduced); below ``force_low`` it inflates back; in between it holds (hysteresis).

The deflation is method 1's macroscopic parameter operation stopped early (docs/model.md section 3):
with ``phi`` and ``s_x`` fixed every slot moves on a vertical line, and how far it may go is what
:func:`planner.macroscopic.macroscopic_transform` certifies for that straight deflation.
``tunnel`` uses a regular pattern, ``funnel`` an irregular one (``e != 1``) and converging walls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner._types import FloatArray
from planner.errors import InfeasibleError
from planner.formation import Formation, ellipse_positions
from planner.macroscopic import macroscopic_transform
from sim.particles import ParticleSystem
from sim.scenes.swarm import (
    PROGRESS_EVERY,
    Progress,
    Recorder,
    SceneResult,
    Swarm,
    SwarmParams,
)
from sim.scenes.walls import Walls, funnel_walls, tunnel_walls, wall_forces

#: Grid of the deflation floor: this many steps from the nominal s_y down to 0.
FLOOR_STEPS = 100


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


def deflation_floor(formation: Formation, robot_radius: float) -> float:
    """The smallest ``s_y`` (m), on a grid of :data:`FLOOR_STEPS` from the nominal one down to
    0, to which method 1 deflates ``formation`` without rotating and keeps every pair of discs of
    ``robot_radius`` apart all the way (past it ``macroscopic_transform`` raises
    InfeasibleError)."""
    s_x, s_y0 = formation.shaping_radii
    floor = s_y0
    for s_y in np.linspace(s_y0, 0.0, FLOOR_STEPS + 1)[1:]:
        try:
            macroscopic_transform(
                formation,
                (s_x, float(s_y)),
                robot_radius=robot_radius,
                rotation=0.0,
                corrective_rotation=None,
            )
        except InfeasibleError:
            break
        floor = float(s_y)
    return floor


def _pressure(slots: FloatArray, walls: Walls, d: DriveParams) -> float:
    """Sum of the wall repulsion magnitudes (N) the sensors feel at the slots."""
    f = wall_forces(slots, walls, d.sensor_strength, d.sensor_reach)
    return float(np.linalg.norm(f, axis=1).sum())


def run_driven(
    scene: str,
    n: int,
    e: float,
    walls: Walls,
    start: tuple[float, float],
    goal: tuple[float, float],
    *,
    phi: float = 0.0,
    params: SwarmParams | None = None,
    drive: DriveParams | None = None,
    max_steps: int = 6000,
    progress: Progress | None = None,
) -> SceneResult:
    """Drive a pattern (n robots, elongation ``e``, orientation ``phi`` rad) from ``start`` to
    ``goal`` (m) past ``walls``; done when the centroid is within ``goal_tol`` of the goal."""
    p = params or SwarmParams()
    d = drive or DriveParams()
    formation = Formation(n, p.formation_radius, elongation=e, orientation=phi)
    angles = formation.angles()
    sx0, sy0 = formation.shaping_radii
    floor = deflation_floor(formation, p.planning_radius)
    centre = np.array(start, dtype=float)
    goal_v = np.array(goal, dtype=float)
    swarm = Swarm(ellipse_positions(angles, sx0, sy0, (centre[0], centre[1])), walls, p)
    c_idx = int(swarm.sys.make_particles(centre[None], mass=1.0)[0])
    state = "cruise"
    s_y = sy0
    prop_scale = 1.0

    def drive_force(x: FloatArray, v: FloatArray, t: float) -> FloatArray:
        f = np.zeros_like(x)
        to_goal = goal_v - x[c_idx]
        dist = float(np.linalg.norm(to_goal))
        if dist > 0:
            f[c_idx] = d.propulsion * prop_scale * min(1.0, dist) * to_goal / dist
        f[c_idx] += (
            -d.centroid_drag * v[c_idx]
            + wall_forces(x[c_idx][None], walls, d.centroid_wall_strength, d.centroid_wall_reach)[0]
        )
        return f

    system: ParticleSystem = swarm.sys
    system.external.append(drive_force)
    rec = Recorder()
    completed = False
    for step in range(max_steps):
        c = system.x[c_idx].copy()
        pressure = _pressure(ellipse_positions(angles, sx0, s_y, (c[0], c[1])), walls, d)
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
        prop_scale = d.slow_factor if state == "deflating" else 1.0
        swarm.set_slots(ellipse_positions(angles, sx0, s_y, (c[0], c[1])), p.dt)
        rec.add(system.time, swarm.positions, c, sx0, s_y, state, pressure)
        if np.linalg.norm(c - goal_v) < d.goal_tol:
            completed = True
            break
        system.step(p.dt)
        if progress is not None and (step + 1) % PROGRESS_EVERY == 0:
            progress(PROGRESS_EVERY)
    extra = {"e": e, "s_x": sx0, "s_y_nominal": sy0, "s_y_floor": floor, "s_y_min": min(rec.s_y)}
    return rec.result(scene, p, walls, completed, extra)


def run_tunnel(
    n: int = 5,
    *,
    params: SwarmParams | None = None,
    max_steps: int | None = None,
    progress: Progress | None = None,
) -> SceneResult:
    """Regular pattern (e = 1) through a straight tunnel of half-gap 0.5 m (walls x in [2, 6])."""
    return run_driven(
        "tunnel",
        n,
        1.0,
        tunnel_walls(2.0, 6.0, 0.5),
        (-1.5, 0.0),
        (9.5, 0.0),
        params=params,
        max_steps=6000 if max_steps is None else max_steps,
        progress=progress,
    )


def run_funnel(
    n: int = 5,
    *,
    params: SwarmParams | None = None,
    max_steps: int | None = None,
    progress: Progress | None = None,
) -> SceneResult:
    """Irregular pattern (e = 1.25) through walls converging from half-gap 1.4 m to 0.5 m."""
    return run_driven(
        "funnel",
        n,
        1.25,
        funnel_walls(2.0, 6.0, 8.0, 1.4, 0.5),
        (-1.5, 0.0),
        (11.5, 0.0),
        params=params,
        max_steps=6000 if max_steps is None else max_steps,
        progress=progress,
    )
