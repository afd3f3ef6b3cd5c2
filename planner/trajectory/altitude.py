"""An initial guess in 3D that uses altitude: streams that would cross pass above and below each
other (:func:`altitude_guess`), or the common horizontal turn of
:func:`planner.trajectory.scp.vortex_guess` where that collides less (:func:`spatial_guess`).

Every robot follows its straight synchronised line (:func:`planner.trajectory.scp.straight_guess`)
plus a vertical bump ``sign_i * BUMP * H * sin(pi * f)``, f the fraction of the line flown, so it
starts and ends where it should and is ``BUMP * H`` above or below its line half-way. The signs come
from the graph of the pairs whose straight lines come within 2R (in the ellipsoid metric): it is
coloured in two by breadth-first search, so two robots whose lines meet get opposite signs,
``2 BUMP H`` apart half-way (clear of each other's ellipsoid, ``2H``), as far as the graph allows
(an odd cycle keeps one conflict; the optimiser resolves it). A robot that conflicts with nobody
stays on its line.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.bounds import path_length_lower_bound
from planner.problem import Problem
from planner.trajectory._common import line_conflicts
from planner.trajectory._scpqp import close_pairs
from planner.trajectory.scp import straight_guess, vortex_guess

#: Half-way height of the bumps, in vertical semi-axes H: opposite bumps pass 2.5 H apart.
BUMP = 1.25
#: How far inside the workspace's floor and ceiling the bumps stay, in H, where it allows.
INSET = 0.1


def conflict_signs(problem: Problem) -> NDArray[Any]:
    """+1, -1 (the two colours of the conflict graph) or 0 (no conflict) per robot, (N,)."""
    n = problem.n
    pairs = line_conflicts(problem, 2.0 * problem.robot.radius)
    neighbours: list[list[int]] = [[] for _ in range(n)]
    for i, j in pairs.tolist():
        neighbours[i].append(j)
        neighbours[j].append(i)
    signs = np.zeros(n)
    for root in range(n):
        if signs[root] != 0 or not neighbours[root]:
            continue
        signs[root] = 1.0
        queue = deque([root])
        while queue:
            i = queue.popleft()
            for j in neighbours[i]:
                if signs[j] == 0:
                    signs[j] = -signs[i]
                    queue.append(j)
    return signs


def altitude_guess(problem: Problem, k_steps: int) -> NDArray[Any]:
    """Waypoints (K+1, N, 3) at K+1 uniform times: straight lines with vertical bumps of height
    ``BUMP * H`` (H the robots' vertical semi-axis), signed by :func:`conflict_signs`, all
    shifted alike to stay in the workspace when there is one."""
    x = straight_guess(problem, k_steps)
    delta = problem.goals - problem.starts
    lengths = np.linalg.norm(delta, axis=1)
    longest = max(float(lengths.max()), 1e-12)
    # The fraction flown at each waypoint (every robot's is the same: synchronised lines).
    along = np.linalg.norm(x - problem.starts[None], axis=2).max(axis=1) / longest
    bump = np.sin(np.pi * np.clip(along, 0.0, 1.0))  # (K+1,)
    x = x.copy()
    amplitude = BUMP * problem.robot.vertical * conflict_signs(problem)
    if problem.workspace is not None:
        # One common shift of every amplitude keeps the half-way heights (and so, the lines'
        # ends being inside, every height) in the box of centres where the box allows it.
        mid = 0.5 * (problem.starts[:, 2] + problem.goals[:, 2]) + amplitude
        inset = INSET * problem.robot.vertical  # strictly inside: IPOPT starts off the bounds
        low = float((problem.workspace.lo[2] + inset - mid).max())
        high = float((problem.workspace.hi[2] - inset - mid).min())
        amplitude = amplitude + min(max(0.0, low), high) if low <= high else amplitude
    x[:, :, 2] += bump[:, None] * amplitude[None, :]
    x[0], x[-1] = problem.starts, problem.goals
    return x


def spatial_guess(problem: Problem, k_steps: int) -> tuple[str, NDArray[Any]]:
    """``("altitude", altitude_guess)`` or ``("vortex", vortex_guess)``, whichever scores lower
    on the score SCP's planar choice uses: pair-segments closer than 2R (here in the ellipsoid
    metric) plus N times the relative extra path length."""
    lb = max(path_length_lower_bound(problem.starts, problem.goals), 1e-12)
    best: tuple[float, str, NDArray[Any]] | None = None
    for name, fn in (("altitude", altitude_guess), ("vortex", vortex_guess)):
        x = fn(problem, k_steps)
        collisions = close_pairs(problem.robot.metric(x), 2.0 * problem.robot.radius)[0].size
        length = float(np.linalg.norm(np.diff(x, axis=0), axis=2).sum())
        score = collisions + problem.n * (length / lb - 1.0)
        if best is None or score < best[0]:
            best = (score, name, x)
    assert best is not None
    return best[1], best[2]


__all__ = ["altitude_guess", "conflict_signs", "spatial_guess"]
