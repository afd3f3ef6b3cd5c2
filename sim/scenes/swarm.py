"""The simulated swarm shared by every scene, its constants, and what a run returns.

A swarm is n robot particles (:mod:`sim.particles`), each tied by a zero-length spring to a
*formation slot*: a fixed particle that the scene moves kinematically. Robots repel each other at
short range and are repelled by the walls. The slots are where the product (or, in the driven
scenes, the pattern's primitives) says the robots should be; the springs, the drag and the
repulsions are the simulator's own, standing in for the paper's Traer Physics. Units: m, s, kg
(unit-mass robots), N.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner._types import FloatArray
from planner.problem import RobotLimits
from sim.particles import ParticleSystem
from sim.scenes.walls import Walls, wall_forces, wall_stats

#: Called with the number of simulation steps just taken (for a progress bar).
Progress = Callable[[int], None]
#: Steps between two progress calls.
PROGRESS_EVERY = 100


@dataclass(frozen=True)
class SwarmParams:
    """Robot and controller constants shared by every scene (m, s, kg, N)."""

    radius: float = 0.1
    formation_radius: float = 1.0
    #: Slots keep 2R(1 + margin) apart: the product plans them as discs of R(1 + margin).
    margin: float = 0.2
    #: Speed (m/s) and acceleration (m/s^2) limits the product plans the slots with.
    slot_speed: float = 0.25
    slot_accel: float = 0.5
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
    #: A transformation is done when every robot is this close to its final slot, in units of R.
    settle_tol: float = 0.2

    @property
    def need(self) -> float:
        """Smallest slot spacing the scenes allow, 2R(1 + margin), m."""
        return 2.0 * self.radius * (1.0 + self.margin)

    @property
    def planning_radius(self) -> float:
        """The disc radius R(1 + margin) (m) the product plans the slots for."""
        return self.radius * (1.0 + self.margin)

    def slot_limits(self) -> RobotLimits:
        """The product's robot limits for the slots: R(1 + margin), slot speed and acceleration."""
        return RobotLimits(self.planning_radius, self.slot_speed, self.slot_accel)


@dataclass(frozen=True)
class SceneResult:
    """A scene run. Arrays: ``times`` (T,) s, ``positions`` (T, n, 2) m, ``centroid`` (T, 2) m
    (of the slots), ``s_x``, ``s_y`` (T,) m, ``repulsion`` (T,) N, ``state`` (T,) strings.

    In the driven scenes ``s_x`` and ``s_y`` are the pattern's shaping radii; in the scenes that
    follow the product's plans they are the slots' half-extents along x and y about their
    centroid (the shaping radii whenever the pattern has robots on both axes)."""

    scene: str
    n: int
    radius: float
    times: FloatArray
    positions: FloatArray
    centroid: FloatArray
    s_x: FloatArray
    s_y: FloatArray
    state: tuple[str, ...]
    repulsion: FloatArray
    walls: Walls
    time_taken: float
    completed: bool
    min_separation: float
    min_wall_clearance: float  # smallest centre-to-wall distance minus R (m); inf without walls
    touched_wall: bool
    passed_through_wall: bool
    extra: dict[str, Any] = field(default_factory=dict)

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


class Swarm:
    """Robots (particles 0..n-1) on springs to fixed slot particles (n..2n-1), plus the
    robot-robot and robot-wall repulsions."""

    def __init__(self, slots: FloatArray, walls: Walls, p: SwarmParams) -> None:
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

    def _wall_push(self, x: FloatArray, v: FloatArray, t: float) -> FloatArray:
        f = np.zeros_like(x)
        f[self.robots] = wall_forces(
            x[self.robots],
            self.walls,
            self.p.wall_repulsion * self.p.radius**2,
            self.p.wall_reach * self.p.radius,
            self.p.radius,
        )
        return f

    def set_slots(self, slots: FloatArray, dt: float) -> None:
        """Move the slots to ``slots`` (n, 2) m, with the velocity that got them there in ``dt``
        s (spring damping acts on the relative velocity)."""
        self.sys.v[self.slots] = (slots - self.sys.x[self.slots]) / dt
        self.sys.x[self.slots] = slots

    @property
    def positions(self) -> FloatArray:
        """Robot positions (n, 2) m."""
        return self.sys.x[self.robots].copy()


def min_separation(traj: FloatArray) -> float:
    """Smallest pair distance over the samples of ``traj`` (T, n, 2) m (inf for one robot)."""
    n = traj.shape[1]
    if n < 2:
        return math.inf
    i, j = np.triu_indices(n, 1)
    return float(np.linalg.norm(traj[:, i] - traj[:, j], axis=2).min())


@dataclass
class Recorder:
    """Per-step records of a run, turned into a :class:`SceneResult` at the end."""

    times: list[float] = field(default_factory=list)
    positions: list[FloatArray] = field(default_factory=list)
    centroid: list[FloatArray] = field(default_factory=list)
    s_x: list[float] = field(default_factory=list)
    s_y: list[float] = field(default_factory=list)
    state: list[str] = field(default_factory=list)
    repulsion: list[float] = field(default_factory=list)

    def add(
        self,
        t: float,
        positions: FloatArray,
        centroid: FloatArray,
        s_x: float,
        s_y: float,
        state: str,
        repulsion: float = 0.0,
    ) -> None:
        self.times.append(t)
        self.positions.append(positions)
        self.centroid.append(centroid)
        self.s_x.append(s_x)
        self.s_y.append(s_y)
        self.state.append(state)
        self.repulsion.append(repulsion)

    def result(
        self,
        scene: str,
        p: SwarmParams,
        walls: Walls,
        completed: bool,
        extra: dict[str, Any],
    ) -> SceneResult:
        """The run with its separation and wall statistics; ``time_taken`` is the last time."""
        traj = np.array(self.positions)
        clearance, touched, through = wall_stats(traj, walls, p.radius)
        return SceneResult(
            scene=scene,
            n=traj.shape[1],
            radius=p.radius,
            times=np.array(self.times),
            positions=traj,
            centroid=np.array(self.centroid),
            s_x=np.array(self.s_x),
            s_y=np.array(self.s_y),
            state=tuple(self.state),
            repulsion=np.array(self.repulsion),
            walls=walls,
            time_taken=float(self.times[-1]),
            completed=completed,
            min_separation=min_separation(traj),
            min_wall_clearance=clearance,
            touched_wall=touched,
            passed_through_wall=through,
            extra=extra,
        )
