"""An independent check of a plan, separate from :mod:`planner.certificate`: dense sampling of
the linear interpolation (a necessary condition: sampled distances can only over-estimate the
continuous minimum), speeds and accelerations recomputed from docs/model.md section 6."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from planner.problem import Plan, Problem

TOL = 1e-6


def independent_violations(problem: Problem, plan: Plan, substeps: int = 8) -> list[str]:
    """Reasons the plan fails the dense check (empty if it passes)."""
    out: list[str] = []
    r = problem.robot.radius
    p, t = plan.positions, plan.times
    if np.abs(p[0] - problem.starts).max() > 1e-6 or np.abs(p[-1] - problem.goals).max() > 1e-6:
        out.append("does not start at the starts or end at the goals")
    dt = np.diff(t)
    v = np.diff(p, axis=0) / dt[:, None, None]
    if np.linalg.norm(v, axis=2).max() > problem.robot.max_speed * (1 + TOL):
        out.append("speed limit")
    vp = np.concatenate([np.zeros_like(v[:1]), v, np.zeros_like(v[:1])])
    dp = np.concatenate([[0.0], dt, [0.0]])
    acc = np.linalg.norm(np.diff(vp, axis=0), axis=2) / (0.5 * (dp[:-1] + dp[1:]))[:, None]
    if acc.max() > problem.robot.max_accel * (1 + TOL):
        out.append("acceleration limit")
    for k in range(len(t) - 1):
        for s in np.linspace(0.0, 1.0, substeps + 1):
            q = (1 - s) * p[k] + s * p[k + 1]
            if cKDTree(q).query_pairs(2 * r * (1 - TOL) - 1e-12):
                out.append(f"pair closer than 2R on segment {k}")
                return out
            for o in problem.obstacles:
                e0, e1 = o.vertices, np.roll(o.vertices, -1, axis=0)
                ab = e1 - e0
                ap = q[:, None, :] - e0[None]
                w = np.clip((ap * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
                d = np.linalg.norm(ap - w[..., None] * ab, axis=-1).min(axis=1)
                cross = ab[None, :, 0] * ap[..., 1] - ab[None, :, 1] * ap[..., 0]
                inside = (cross >= 0).all(axis=1)
                if (inside | (d < r * (1 - TOL) - 1e-12)).any():
                    out.append(f"obstacle closer than R on segment {k}")
                    return out
    return out
