"""The planners' shared initial guesses (SCP, the NLP, the altitude guess that builds on them):
straight synchronised lines, and a common turn about the centre."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.bounds import makespan_lower_bound
from planner.problem import Problem
from planner.trajectory.profile import trapezoid_progress


def straight_guess(problem: Problem, k_steps: int) -> NDArray[Any]:
    """Straight synchronised lines sampled at K+1 uniform times, shape (K+1, N, 2)."""
    delta = problem.goals - problem.starts
    longest = float(np.linalg.norm(delta, axis=1).max())
    v, a = problem.robot.max_speed, problem.robot.max_accel
    t_total = makespan_lower_bound(problem.starts, problem.goals, v, a)
    t = np.linspace(0.0, t_total, k_steps + 1)
    frac = trapezoid_progress(t, np.array(longest), v, a) / max(longest, 1e-12)
    x = problem.starts[None] + frac[:, None, None] * delta[None]
    x[-1] = problem.goals
    return x


def vortex_guess(problem: Problem, k_steps: int) -> NDArray[Any]:
    """Every robot turns counter-clockwise about the centre of starts and goals while its radius
    changes linearly, shape (K+1, N, D). A common turn keeps relative positions, which is what
    swaps through the centre need. In 3D the turn is horizontal and z moves with the radius."""
    centre = 0.5 * (problem.starts.mean(axis=0) + problem.goals.mean(axis=0))
    rs, rg = problem.starts - centre, problem.goals - centre
    phi_s = np.arctan2(rs[:, 1], rs[:, 0])
    phi_g = np.arctan2(rg[:, 1], rg[:, 0])
    dphi = np.mod(phi_g - phi_s, 2 * np.pi)
    rho_s, rho_g = np.linalg.norm(rs[:, :2], axis=1), np.linalg.norm(rg[:, :2], axis=1)
    tau = np.linspace(0.0, 1.0, k_steps + 1)
    sig = (3 * tau**2 - 2 * tau**3)[:, None]
    phi = phi_s[None] + sig * dphi[None]
    rho = (1 - sig) * rho_s[None] + sig * rho_g[None]
    x = centre[:2] + rho[..., None] * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    if problem.dim == 3:
        z = (1 - sig) * problem.starts[None, :, 2] + sig * problem.goals[None, :, 2]
        x = np.concatenate([x, z[..., None]], axis=-1)
    x[0], x[-1] = problem.starts, problem.goals
    return x


__all__ = ["straight_guess", "vortex_guess"]
