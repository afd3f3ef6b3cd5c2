"""A small particle-physics engine in the spirit of Traer Physics (the paper's simulator).

Particles have mass, position, velocity, age and a fixed flag; springs join two particles with a
rest length, strength and damping (damping acts along the spring, as in Traer, except for
zero-rest-length springs, which damp the whole relative velocity); attractions (negative
strength: repulsions) pull two particles together with
``strength * m_a * m_b / max(d, min_distance)**2`` and, as an extension, act only within
``max_distance``. The system adds drag ``-drag * v`` and gravity, plus any external force
callable ``f(x, v, t) -> (P, 2)``. Everything is stored in numpy arrays; a step is vectorised.

Integrators: ``"euler"`` (semi-implicit / symplectic Euler, the default: cheap and it does not
gain energy on stiff springs) and ``"rk4"``. Fixed particles are not integrated; their position
and velocity may be set from outside between steps (that is how the scenes move formation slots
kinematically; the velocity matters because spring damping acts on relative velocity).
Units are whatever the caller uses; the scenes use m, s and kg.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray, IndexArray

ExternalForce = Callable[[FloatArray, FloatArray, float], FloatArray]


@dataclass
class ParticleSystem:
    """Mutable state of the particle system (arrays grow as particles and forces are added).

    Attributes: ``x``, ``v`` (P, 2) positions and velocities; ``mass`` (P,); ``fixed`` (P,) bool;
    ``age`` (P,) s since each particle was made; springs ``spring_ij`` (S, 2) with ``spring_rest``,
    ``spring_strength``, ``spring_damping`` (S,); attractions ``attr_ij`` (A, 2) with
    ``attr_strength``, ``attr_min``, ``attr_max`` (A,).
    """

    drag: float = 0.0
    gravity: tuple[float, float] = (0.0, 0.0)
    integrator: str = "euler"
    time: float = 0.0
    x: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    v: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    mass: FloatArray = field(default_factory=lambda: np.zeros(0))
    fixed: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    age: FloatArray = field(default_factory=lambda: np.zeros(0))
    spring_ij: IndexArray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.intp))
    spring_rest: FloatArray = field(default_factory=lambda: np.zeros(0))
    spring_strength: FloatArray = field(default_factory=lambda: np.zeros(0))
    spring_damping: FloatArray = field(default_factory=lambda: np.zeros(0))
    attr_ij: IndexArray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.intp))
    attr_strength: FloatArray = field(default_factory=lambda: np.zeros(0))
    attr_min: FloatArray = field(default_factory=lambda: np.zeros(0))
    attr_max: FloatArray = field(default_factory=lambda: np.zeros(0))
    external: list[ExternalForce] = field(default_factory=list)

    def make_particles(
        self, positions: FloatArray, mass: float = 1.0, fixed: bool = False
    ) -> IndexArray:
        """Add particles at ``positions`` (M, 2), at rest; returns their indices (M,)."""
        p = np.atleast_2d(np.asarray(positions, dtype=float))
        start = len(self.mass)
        self.x = np.vstack([self.x, p])
        self.v = np.vstack([self.v, np.zeros_like(p)])
        self.mass = np.concatenate([self.mass, np.full(len(p), float(mass))])
        self.fixed = np.concatenate([self.fixed, np.full(len(p), bool(fixed))])
        self.age = np.concatenate([self.age, np.zeros(len(p))])
        return np.arange(start, start + len(p))

    def make_springs(
        self,
        a: IndexArray,
        b: IndexArray,
        strength: float,
        damping: float,
        rest: float | FloatArray = 0.0,
    ) -> None:
        """Springs between particles ``a[k]`` and ``b[k]`` (index arrays of equal length)."""
        a, b = np.atleast_1d(a), np.atleast_1d(b)
        self.spring_ij = np.vstack([self.spring_ij, np.stack([a, b], axis=1)])
        self.spring_rest = np.concatenate([self.spring_rest, np.broadcast_to(rest, a.shape)])
        self.spring_strength = np.concatenate([self.spring_strength, np.full(len(a), strength)])
        self.spring_damping = np.concatenate([self.spring_damping, np.full(len(a), damping)])

    def make_attractions(
        self,
        a: IndexArray,
        b: IndexArray,
        strength: float,
        min_distance: float,
        max_distance: float = np.inf,
    ) -> None:
        """Attractions (``strength`` > 0) or repulsions (< 0) between ``a[k]`` and ``b[k]``."""
        a, b = np.atleast_1d(a), np.atleast_1d(b)
        self.attr_ij = np.vstack([self.attr_ij, np.stack([a, b], axis=1)])
        self.attr_strength = np.concatenate([self.attr_strength, np.full(len(a), strength)])
        self.attr_min = np.concatenate([self.attr_min, np.full(len(a), min_distance)])
        self.attr_max = np.concatenate([self.attr_max, np.full(len(a), max_distance)])

    def forces(self, x: FloatArray, v: FloatArray, t: float) -> FloatArray:
        """Total force on every particle (P, 2) for state (``x``, ``v``) at time ``t``."""
        f = -self.drag * v + self.mass[:, None] * np.asarray(self.gravity)[None]
        if len(self.spring_ij):
            i, j = self.spring_ij[:, 0], self.spring_ij[:, 1]
            d = x[j] - x[i]
            length = np.linalg.norm(d, axis=1)
            u = np.divide(d, length[:, None], out=np.zeros_like(d), where=length[:, None] > 0)
            stretch = self.spring_strength * (length - self.spring_rest)
            damp = self.spring_damping * np.einsum("ij,ij->i", v[j] - v[i], u)
            fs = (stretch + damp)[:, None] * u
            # A zero-rest-length spring is isotropic: it damps the whole relative velocity, not
            # only its component along the (ill-defined, spinning) spring direction, which would
            # leave sideways motion undamped and the particle orbiting its anchor.
            zero = self.spring_rest == 0
            if zero.any():
                fs[zero] = self.spring_strength[zero, None] * d[zero] + self.spring_damping[
                    zero, None
                ] * (v[j][zero] - v[i][zero])
            np.add.at(f, i, fs)
            np.add.at(f, j, -fs)
        if len(self.attr_ij):
            i, j = self.attr_ij[:, 0], self.attr_ij[:, 1]
            d = x[j] - x[i]
            dist = np.linalg.norm(d, axis=1)
            active = dist < self.attr_max
            u = np.divide(d, dist[:, None], out=np.zeros_like(d), where=dist[:, None] > 0)
            eff = np.maximum(dist, self.attr_min)
            mag = np.where(active, self.attr_strength * self.mass[i] * self.mass[j] / eff**2, 0.0)
            fa = mag[:, None] * u
            np.add.at(f, i, fa)
            np.add.at(f, j, -fa)
        for ext in self.external:
            f = f + ext(x, v, t)
        f[self.fixed] = 0.0
        return f

    def _accel(self, x: FloatArray, v: FloatArray, t: float) -> FloatArray:
        return self.forces(x, v, t) / self.mass[:, None]

    def step(self, dt: float) -> None:
        """Advance the system by ``dt``; fixed particles keep their (externally set) state."""
        free = ~self.fixed
        if self.integrator == "rk4":
            x0, v0, t = self.x, self.v, self.time
            k1x, k1v = v0, self._accel(x0, v0, t)
            k2x, k2v = (
                v0 + 0.5 * dt * k1v,
                self._accel(x0 + 0.5 * dt * k1x, v0 + 0.5 * dt * k1v, t + 0.5 * dt),
            )
            k3x, k3v = (
                v0 + 0.5 * dt * k2v,
                self._accel(x0 + 0.5 * dt * k2x, v0 + 0.5 * dt * k2v, t + 0.5 * dt),
            )
            k4x, k4v = v0 + dt * k3v, self._accel(x0 + dt * k3x, v0 + dt * k3v, t + dt)
            nx = x0 + dt / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
            nv = v0 + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
            self.x = np.where(free[:, None], nx, x0)
            self.v = np.where(free[:, None], nv, v0)
        elif self.integrator == "euler":
            a = self._accel(self.x, self.v, self.time)
            self.v = np.where(free[:, None], self.v + dt * a, self.v)
            self.x = np.where(free[:, None], self.x + dt * self.v, self.x)
        else:
            raise ValueError(f"unknown integrator {self.integrator!r} (use 'euler' or 'rk4')")
        self.age = self.age + dt
        self.time += dt
