"""Figures for the simulator: path PNGs, animated GIFs and plan plots (matplotlib, Agg backend).

This is the only module of the project that imports matplotlib; everything else stays headless.
Robots are drawn as discs of their true radius, walls as filled polygons, axes in metres with an
equal aspect ratio that fills the figure (the limits grow, never the box shrinks, so a 2 km line
is not squashed into a strip). Readable at any extent: a disc is never drawn smaller than
:data:`MIN_ROBOT_PX` across in the saved image; when that enlarges the robots, the title says so
and a still plot gets an inset at true size around the tightest pair of goals.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402
from matplotlib.artist import Artist  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from planner._types import FloatArray  # noqa: E402
from planner.problem import Obstacle, Plan, Problem  # noqa: E402

if TYPE_CHECKING:
    from sim.scenes.swarm import SceneResult

logger = logging.getLogger(__name__)

WALL_STYLE = {"facecolor": "0.55", "edgecolor": "0.25", "alpha": 0.9}
#: Smallest disc in a saved image (px across): a 0.1 m robot in a 2 km scene is still seen.
MIN_ROBOT_PX = 4.0
#: The inset of a plot whose robots were enlarged spans this many robot diameters.
INSET_DIAMETERS = 12.0


def _draw_walls(ax: Axes, walls: Sequence[Obstacle]) -> None:
    for w in walls:
        ax.add_patch(Polygon(np.asarray(w.vertices), closed=True, **WALL_STYLE))


def _draw_discs(ax: Axes, points: FloatArray, radius: float, **style: Any) -> None:
    for x, y in points:
        ax.add_patch(Circle((x, y), radius, **style))


def _frame(ax: Axes, points: FloatArray, pad: float) -> None:
    """Equal-aspect limits around the trajectory ``points`` (..., 2), ``pad`` m beyond it
    (walls are drawn only where they come into this window). The limits, not the box, adjust
    to the aspect ratio: the axes fill the figure whatever the extent's shape."""
    lo = points.reshape(-1, 2).min(axis=0) - pad
    hi = points.reshape(-1, 2).max(axis=0) + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    _fill(ax)


def _fill(ax: Axes) -> None:
    """Widen the shorter of ``ax``'s limits (about their centre) to the shape of its box, so the
    equal aspect ratio never shrinks the box; call again after the layout changes."""
    fig = ax.get_figure()
    assert isinstance(fig, Figure)
    box = ax.get_position(original=True)
    shape = (box.width * fig.get_figwidth()) / (box.height * fig.get_figheight())
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    w, h = x1 - x0, y1 - y0
    if w / h > shape:
        grow = 0.5 * (w / shape - h)
        ax.set_ylim(y0 - grow, y1 + grow)
    else:
        grow = 0.5 * (h * shape - w)
        ax.set_xlim(x0 - grow, x1 + grow)


def pixels_per_metre(ax: Axes, dpi: float | None = None) -> float:
    """Pixels per metre of ``ax`` in an image saved at ``dpi`` (default the figure's), once its
    layout and aspect are final."""
    fig = ax.get_figure()
    assert isinstance(fig, Figure)
    ax.apply_aspect()
    width = ax.get_position().width * fig.get_figwidth() * (dpi or fig.dpi)
    x0, x1 = ax.get_xlim()
    return float(width / abs(x1 - x0))


def drawn_radius(ax: Axes, radius: float, dpi: float | None = None) -> float:
    """The radius (m) to draw a robot of ``radius`` m with on ``ax``: the true one, or one
    :data:`MIN_ROBOT_PX` across at ``dpi`` when the true one is smaller."""
    return max(radius, 0.5 * MIN_ROBOT_PX / pixels_per_metre(ax, dpi))


def _enlarged_note(ax: Axes, radius: float, dpi: float | None) -> str:
    true_px = 2 * radius * pixels_per_metre(ax, dpi)
    return f"robots drawn {MIN_ROBOT_PX:g} px wide (true size {true_px:.2g} px)"


def _inset_corner(ax: Axes, points: FloatArray) -> tuple[float, float, float, float]:
    """Axes-fraction bounds [x, y, w, h] of the corner of ``ax`` with the fewest ``points``."""
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    p = points.reshape(-1, 2)
    u = (p[:, 0] - x0) / (x1 - x0)
    v = (p[:, 1] - y0) / (y1 - y0)
    w, h = 0.36, 0.36
    corners = [[0.02, 0.62], [0.62, 0.62], [0.02, 0.02], [0.62, 0.02]]  # TL, TR, BL, BR
    counts = [
        int(np.count_nonzero((u >= cx) & (u <= cx + w) & (v >= cy) & (v <= cy + h)))
        for cx, cy in corners
    ]
    cx, cy = corners[int(np.argmin(counts))]
    return (cx, cy, w, h)


def _add_inset(
    ax: Axes,
    positions: FloatArray,
    radius: float,
    walls: tuple[Obstacle, ...],
    colours: Any,
) -> Axes:
    """An inset at true size, :data:`INSET_DIAMETERS` robot diameters wide, around the
    closest pair of final positions, with the paths, start rings and end discs there."""
    from planner.validation import closest_pair

    end = positions[-1]
    if end.shape[0] >= 2:
        _, i, j = closest_pair(end)
        centre = 0.5 * (end[i] + end[j])
    else:
        centre = end[0]
    half = 0.5 * INSET_DIAMETERS * 2 * radius
    inset = ax.inset_axes(_inset_corner(ax, positions))
    _draw_walls(inset, walls)
    for k in range(positions.shape[1]):
        inset.plot(positions[:, k, 0], positions[:, k, 1], lw=0.8, color=colours[k])
    _draw_discs(inset, positions[0], radius, facecolor="none", edgecolor="tab:blue", lw=1.0)
    _draw_discs(inset, end, radius, facecolor="tab:red", edgecolor="k", lw=0.5, alpha=0.7)
    inset.set_xlim(centre[0] - half, centre[0] + half)
    inset.set_ylim(centre[1] - half, centre[1] + half)
    inset.set_aspect("equal")
    inset.tick_params(labelsize=6)
    inset.set_title(f"true size, {2 * half:.3g} m wide", fontsize=7)
    inset.grid(True, alpha=0.3)
    ax.indicate_inset_zoom(inset, edgecolor="0.3")
    return inset


def plot_paths(
    positions: FloatArray,
    radius: float,
    path: str | Path,
    *,
    walls: tuple[Obstacle, ...] = (),
    title: str = "",
    dpi: int = 110,
) -> Path:
    """PNG of robot paths: ``positions`` (T, n, 2) m, discs of ``radius`` m at start and end
    (see :func:`paths_figure`)."""
    path = Path(path)
    fig = paths_figure(positions, radius, walls=walls, title=title, dpi=dpi)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    logger.info("wrote %s", path)
    return path


def paths_figure(
    positions: FloatArray,
    radius: float,
    *,
    walls: tuple[Obstacle, ...] = (),
    title: str = "",
    dpi: int = 110,
) -> Figure:
    """The figure of :func:`plot_paths`, for an image saved at ``dpi``: discs of the true
    ``radius`` m, or :data:`MIN_ROBOT_PX` across with a note and a true-size inset when the
    true ones would be smaller."""
    fig, ax = plt.subplots(figsize=(9, 5))
    _draw_walls(ax, walls)
    colours = plt.cm.viridis(np.linspace(0, 1, positions.shape[1]))
    for i in range(positions.shape[1]):
        ax.plot(positions[:, i, 0], positions[:, i, 1], lw=0.8, color=colours[i])
    _frame(ax, positions, pad=3 * radius + 0.3)
    ax.set_title(title or " ")
    fig.tight_layout()
    _fill(ax)
    enlarged = drawn_radius(ax, radius, dpi) > radius
    if enlarged:  # the note's line first, so the layout is final before the discs are sized
        ax.set_title(f"{title}\n{_enlarged_note(ax, radius, dpi)}" if title else " ", fontsize=10)
        fig.tight_layout()
        _fill(ax)
        note = _enlarged_note(ax, radius, dpi)
        ax.set_title(f"{title}\n{note}" if title else note, fontsize=10)
    shown = drawn_radius(ax, radius, dpi)
    _draw_discs(ax, positions[0], shown, facecolor="none", edgecolor="tab:blue", lw=1.0)
    _draw_discs(ax, positions[-1], shown, facecolor="tab:red", edgecolor="k", lw=0.5, alpha=0.7)
    ax.plot([], [], "o", mfc="none", mec="tab:blue", label="start")
    ax.plot([], [], "o", color="tab:red", label="end")
    ax.legend(loc="best", fontsize=8)
    if enlarged:
        _add_inset(ax, positions, radius, walls, colours)
    return fig


def plot_scene(result: SceneResult, path: str | Path) -> Path:
    """PNG of a :class:`sim.scenes.SceneResult`: paths, walls, title with scene, n and time."""
    title = (
        f"{result.scene}, n = {result.n}, t = {result.time_taken:.2f} s"
        f"{'' if result.completed else ' (step cap)'}; min sep {result.min_separation:.3f} m"
    )
    return plot_paths(result.positions, result.radius, path, walls=result.walls, title=title)


def animate_scene(
    result: SceneResult, path: str | Path, *, frames: int = 60, dpi: int = 80
) -> Path:
    """Animated GIF (at most ``frames`` <= 80 frames) of a scene run."""
    path = Path(path)
    frames = int(min(max(frames, 2), 80))
    idx = np.unique(np.linspace(0, len(result.times) - 1, frames).astype(int))
    pos = result.positions
    fig, ax = plt.subplots(figsize=(7, 4))
    _draw_walls(ax, result.walls)
    _frame(ax, pos, pad=3 * result.radius + 0.3)
    ax.set_title(" ")
    fig.tight_layout()
    _fill(ax)
    shown = drawn_radius(ax, result.radius, dpi)
    discs = [
        Circle((float(p[0]), float(p[1])), shown, facecolor="tab:red", edgecolor="k", lw=0.4)
        for p in pos[0]
    ]
    for disc in discs:
        ax.add_patch(disc)
    title = ax.set_title("")

    def update(k: int) -> list[Artist]:
        f = idx[k]
        for disc, p in zip(discs, pos[f], strict=True):
            disc.center = (float(p[0]), float(p[1]))
        title.set_text(
            f"{result.scene}, n = {result.n}, t = {result.times[f]:.1f} s, {result.state[f]}"
        )
        return [*discs, title]

    anim = FuncAnimation(fig, update, frames=len(idx), blit=False)
    anim.save(str(path), writer=PillowWriter(fps=12), dpi=dpi)
    plt.close(fig)
    logger.info("wrote %s (%d frames)", path, len(idx))
    return path


def plot_plan(problem: Problem, plan: Plan, path: str | Path, *, title: str | None = None) -> Path:
    """PNG of a planner plan: waypoints (K+1, N, 2) as paths, starts and goals as true discs."""
    t = title or f"plan, n = {problem.n}, makespan = {plan.makespan:.2f} s"
    return plot_paths(plan.positions, problem.robot.radius, path, walls=problem.obstacles, title=t)


def positions_at(plan: Plan, t: float) -> FloatArray:
    """Positions (N, 2) m of ``plan`` at time ``t`` s (clamped to the plan), linear between
    waypoints as the contract says."""
    times = plan.times
    t = float(np.clip(t, times[0], times[-1]))
    k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
    a = (t - times[k]) / (times[k + 1] - times[k])
    return plan.positions[k] + a * (plan.positions[k + 1] - plan.positions[k])


def plot_plan_paths(
    plan: Plan,
    radius: float,
    path: str | Path,
    *,
    walls: tuple[Obstacle, ...] = (),
    title: str = "",
) -> Path:
    """PNG of a plan without its Problem (``formation plot``): waypoints (K+1, N, 2) m as paths,
    starts and goals as discs of the true ``radius`` m, ``walls`` filled."""
    return plot_paths(plan.positions, radius, path, walls=walls, title=title)


def draw_plan_frame(
    ax: Axes,
    plan: Plan,
    radius: float,
    *,
    walls: tuple[Obstacle, ...] = (),
    dpi: float | None = None,
) -> list[Circle]:
    """Draw the still parts of a plan on ``ax`` (walls, faint paths, start rings, goal crosses,
    equal-aspect metres) and return one disc per robot at the start, of the true ``radius`` in
    data units or :data:`MIN_ROBOT_PX` across at ``dpi`` (default the figure's) when that is
    larger; move them with ``disc.center``."""
    pos = plan.positions
    _draw_walls(ax, walls)
    colours = plt.cm.viridis(np.linspace(0, 1, pos.shape[1]))
    for i in range(pos.shape[1]):
        ax.plot(pos[:, i, 0], pos[:, i, 1], lw=0.6, color=colours[i], alpha=0.5)
    ax.plot(pos[-1, :, 0], pos[-1, :, 1], "x", color="0.2", ms=4, mew=0.8)
    _frame(ax, pos, pad=3 * radius + 0.3)
    shown = drawn_radius(ax, radius, dpi)
    _draw_discs(ax, pos[0], shown, facecolor="none", edgecolor="tab:blue", lw=0.6, alpha=0.6)
    discs = [
        Circle((float(x), float(y)), shown, facecolor=colours[i], edgecolor="k", lw=0.4)
        for i, (x, y) in enumerate(pos[0])
    ]
    for disc in discs:
        ax.add_patch(disc)
    return discs


def animate_plan(
    plan: Plan,
    radius: float,
    path: str | Path,
    *,
    walls: tuple[Obstacle, ...] = (),
    title: str = "",
    frames: int = 60,
    dpi: int = 80,
) -> Path:
    """Animated GIF of a plan (``formation plot --gif``): ``frames`` (2 to 200) moments evenly
    spaced in time over the makespan, robots as discs of the true ``radius`` m."""
    path = Path(path)
    frames = int(min(max(frames, 2), 200))
    moments = np.linspace(plan.times[0], plan.times[-1], frames)
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.set_title("t = 0 s" if not title else f"{title}\nt = 0 s")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.tight_layout()
    discs = draw_plan_frame(ax, plan, radius, walls=walls, dpi=dpi)
    if discs and discs[0].radius > radius:
        title = f"{title}, " if title else ""
        title += _enlarged_note(ax, radius, dpi)
    label = ax.set_title("")

    def update(f: int) -> list[Artist]:
        for disc, p in zip(discs, positions_at(plan, float(moments[f])), strict=True):
            disc.center = (float(p[0]), float(p[1]))
        label.set_text(f"{title}\nt = {moments[f]:.2f} s" if title else f"t = {moments[f]:.2f} s")
        return [*discs, label]

    anim = FuncAnimation(fig, update, frames=frames, blit=False)
    fps = max(1, min(25, round(frames / max(plan.makespan, 1e-9))))
    anim.save(str(path), writer=PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)
    logger.info("wrote %s (%d frames)", path, frames)
    return path


def plot_fig5(
    ns: Sequence[int],
    sim_times: tuple[Sequence[float], Sequence[float]],
    makespans: tuple[Sequence[float], Sequence[float]],
    path: str | Path,
    *,
    paper: tuple[float, float] = (20.35, 21.40),
) -> Path:
    """Figure 5: time to transform vs n for both methods (two labelled panels), each with the
    simulated time and the product's plan makespan (s), and the paper's mean."""
    path = Path(path)
    x = np.asarray(ns)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for k, (ax, name) in enumerate(
        ((axes[0], "method 1 (macroscopic)"), (axes[1], "method 2 (Möbius)"))
    ):
        sim = np.asarray(sim_times[k], dtype=float)
        plan = np.asarray(makespans[k], dtype=float)
        ax.plot(x, sim, "o-", label=f"simulated (mean {np.nanmean(sim):.2f} s)")
        ax.plot(x, plan, "s--", ms=4, label=f"plan makespan (mean {np.nanmean(plan):.2f} s)")
        ax.axhline(paper[k], color="tab:red", ls=":", lw=1, label=f"paper's mean {paper[k]:.2f} s")
        ax.set_xlabel("number of robots n")
        ax.set_title(name)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("time to transform polygon to line [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    logger.info("wrote %s", path)
    return path
