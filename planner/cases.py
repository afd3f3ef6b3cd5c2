"""Classification of a transformation P -> Q into the four cases of docs/model.md section 2.

Same geometry means Q is P moved rigidly (a proper rotation and a translation, no reflection, no
scaling), found by the Kabsch fit. A robot is repositioned when it moves more than ``tol``.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from planner._types import FloatArray

DEFAULT_TOL = 1e-6


class Case(IntEnum):
    IDENTITY = 0  # nothing moves: not a transformation
    ELEMENTARY_ALL = 1
    ELEMENTARY_PIVOT = 2
    GEOMETRIC_ALL = 3
    GEOMETRIC_FIXED = 4


def rigid_residual(p: FloatArray, q: FloatArray) -> float:
    """Largest point error of the best proper rigid motion taking (N, D) ``p`` onto ``q`` (m)."""
    pc = p - p.mean(axis=0)
    qc = q - q.mean(axis=0)
    u, _, vt = np.linalg.svd(pc.T @ qc)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    rot = u @ np.diag([1.0] * (p.shape[1] - 1) + [d]) @ vt
    return float(np.linalg.norm(pc @ rot - qc, axis=1).max())


def same_geometry(p: FloatArray, q: FloatArray, tol: float = DEFAULT_TOL) -> bool:
    """Whether Q is a rigid motion of P, to ``tol`` metres."""
    return rigid_residual(p, q) <= tol


def classify(p: FloatArray, q: FloatArray, tol: float = DEFAULT_TOL) -> Case:
    """Case of robot i moving from ``p[i]`` to ``q[i]`` (both (N, D), D = 2 or 3)."""
    moved = np.linalg.norm(q - p, axis=1) > tol
    if not moved.any():
        return Case.IDENTITY
    same = same_geometry(p, q, tol)
    if moved.all():
        return Case.ELEMENTARY_ALL if same else Case.GEOMETRIC_ALL
    return Case.ELEMENTARY_PIVOT if same else Case.GEOMETRIC_FIXED
