"""The paper's simulation study (section VI) on :mod:`sim.particles`, one scene kind per module.

* :mod:`sim.scenes.walls`: wall shapes, their repulsion, how close a run came to them;
* :mod:`sim.scenes.swarm`: the swarm (robots on springs to formation slots), its constants and
  :class:`SceneResult`;
* :mod:`sim.scenes.driven`: ``tunnel`` and ``funnel``, the pattern pushed past walls and deflated
  by the wall pressure (hysteresis);
* :mod:`sim.scenes.scripted`: slots that run the product's certified plans;
* :mod:`sim.scenes.macroscopic`: ``macroscopic``, method 1 (planner.macroscopic) and back;
* :mod:`sim.scenes.mobius`: ``mobius``, method 2 (planner.mobius) and its exact inverse.

This module is the registry: :func:`run_scene` runs a scene by name.
"""

from __future__ import annotations

from typing import Protocol

from sim.scenes.driven import run_funnel, run_tunnel
from sim.scenes.macroscopic import run_macroscopic
from sim.scenes.mobius import run_mobius
from sim.scenes.scripted import UncertifiedPlanError
from sim.scenes.swarm import Progress, SceneResult, SwarmParams


class SceneRunner(Protocol):
    def __call__(
        self,
        n: int = ...,
        *,
        params: SwarmParams | None = None,
        max_steps: int | None = None,
        progress: Progress | None = None,
    ) -> SceneResult: ...


#: Every scene by name, with its default number of robots (the paper's).
SCENE_RUNNERS: dict[str, SceneRunner] = {
    "tunnel": run_tunnel,
    "funnel": run_funnel,
    "macroscopic": run_macroscopic,
    "mobius": run_mobius,
}
DEFAULT_N: dict[str, int] = {"tunnel": 5, "funnel": 5, "macroscopic": 6, "mobius": 17}
SCENES = tuple(SCENE_RUNNERS)


def run_scene(
    name: str,
    n: int,
    *,
    max_steps: int | None = None,
    params: SwarmParams | None = None,
    progress: Progress | None = None,
) -> SceneResult:
    """Run the scene ``name`` (see :data:`SCENES`) with ``n`` robots; ``max_steps`` caps the
    simulation steps (scene default if None); ``progress`` is called with steps taken.
    Raises ValueError for an unknown scene and UncertifiedPlanError when the product finds no
    certified plan for a leg."""
    runner = SCENE_RUNNERS.get(name)
    if runner is None:
        raise ValueError(f"unknown scene {name!r}; choose one of {', '.join(SCENES)}")
    return runner(n, params=params, max_steps=max_steps, progress=progress)


__all__ = [
    "DEFAULT_N",
    "SCENES",
    "SCENE_RUNNERS",
    "SceneResult",
    "SwarmParams",
    "UncertifiedPlanError",
    "run_scene",
]
