"""Walls of the paper's scenes: their shapes, the repulsion they exert, and how close a run came.

Walls are convex polygons (:class:`planner.problem.Obstacle`), the same type the planner avoids,
so a scene's walls can be handed to the product's planners unchanged. Distances in m, forces in N.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray
from planner.geometry import points_in_convex, segment_polygon_distance
from planner.problem import Obstacle

Walls = tuple[Obstacle, ...]


def closest_on_polygon(
    p: FloatArray, vertices: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """For points ``p`` (M, 2) and a convex polygon ``vertices`` (V, 2): the closest boundary
    points (M, 2), their distances (M,) and whether each point is inside (M,)."""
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
    p: FloatArray,
    walls: Walls,
    strength: float,
    reach: float,
    offset: float = 0.0,
    floor: float = 0.02,
) -> FloatArray:
    """Repulsion (M, 2) N on points ``p`` (M, 2) m from every wall.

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
        q, d, inside = closest_on_polygon(pn, wall.vertices)
        g = np.maximum(d - offset, floor)
        mag = np.where(g < reach, strength * (1.0 / g**2 - 1.0 / reach**2), 0.0)
        mag = np.where(inside, strength * (1.0 / floor**2 - 1.0 / reach**2), mag)
        u = pn - q
        norm = np.linalg.norm(u, axis=1)
        u = np.divide(u, norm[:, None], out=np.zeros_like(u), where=norm[:, None] > 0)
        u[inside] = -u[inside]
        f[near] += mag[:, None] * u
    return f


def tunnel_walls(x0: float, x1: float, half_gap: float, depth: float = 2.5) -> Walls:
    """Two rectangles from x0 to x1 (m) leaving a straight corridor of half-width ``half_gap``."""
    top = Obstacle.from_points([[x0, half_gap], [x1, half_gap], [x1, depth], [x0, depth]])
    bottom = Obstacle.from_points([[x0, -depth], [x1, -depth], [x1, -half_gap], [x0, -half_gap]])
    return (top, bottom)


def funnel_walls(
    x0: float, x1: float, x2: float, mouth: float, throat: float, depth: float = 3.0
) -> Walls:
    """Walls converging from half-gap ``mouth`` at x0 to ``throat`` at x1, straight to x2 (m).

    Each wall is one convex polygon: its inner boundary (descending line, then flat) is convex.
    """
    top = Obstacle.from_points([[x0, mouth], [x1, throat], [x2, throat], [x2, depth], [x0, depth]])
    bottom = Obstacle.from_points(
        [[x0, -depth], [x2, -depth], [x2, -throat], [x1, -throat], [x0, -mouth]]
    )
    return (top, bottom)


def wall_stats(traj: FloatArray, walls: Walls, radius: float) -> tuple[float, bool, bool]:
    """Over a trajectory ``traj`` (T, n, 2), linear between samples: the smallest centre-to-wall
    distance minus ``radius`` (m; inf without walls), whether a robot touched a wall (came
    closer than ``radius``) and whether one passed through a wall (distance 0)."""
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
