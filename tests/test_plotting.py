"""Plots readable at any extent (sim/plotting.py): the axes fill the figure whatever the scene's
shape, tick labels never overlap, robots are at least MIN_ROBOT_PX across in the saved image, and
a plot whose robots had to be enlarged has an inset at true size."""

from __future__ import annotations

import json
import subprocess
import sys
from itertools import combinations
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.patches import Circle

from planner.problem import Plan
from sim.plotting import MIN_ROBOT_PX, animate_plan, draw_plan_frame, paths_figure

DPI = 110


def long_line(n: int = 200, length: float = 2000.0, radius: float = 4.0) -> np.ndarray:
    """(2, n, 2): a polygon of ``radius`` m flattened to a line ``length`` m long along x, its
    gaps growing towards the ends as on method 2's line."""
    angles = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    start = radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    u = np.linspace(-1.0, 1.0, n)
    end = np.stack([0.5 * length * np.sign(u) * u**4 + 0.12 * u * n / 2, np.zeros(n)], axis=1)
    return np.stack([start, end])


def discs_px(fig: plt.Figure, ax: plt.Axes) -> list[float]:
    """Widths (px) of the discs drawn on ``ax`` in an image saved at DPI."""
    fig.set_dpi(DPI)
    fig.canvas.draw()
    return [p.get_window_extent().width for p in ax.patches if isinstance(p, Circle)]


def overlapping(labels: list) -> list[tuple[str, str]]:
    shown = [t for t in labels if t.get_visible() and t.get_text()]
    boxes = [(t.get_text(), t.get_window_extent()) for t in shown]
    return [(a, b) for (a, p), (b, q) in combinations(boxes, 2) if p.overlaps(q)]


def test_a_2_km_line_of_200_robots_is_readable() -> None:
    positions = long_line()
    fig = paths_figure(positions, 0.05, title="n = 200 line", dpi=DPI)
    ax = fig.axes[0]
    widths = discs_px(fig, ax)
    assert len(widths) == 400  # a start ring and an end disc per robot
    assert min(widths) >= MIN_ROBOT_PX - 0.05
    # The axes fill the figure: not a strip (it was 2 % of the height before).
    assert ax.get_position().height > 0.6
    assert not overlapping(ax.get_yticklabels()) and not overlapping(ax.get_xticklabels())
    assert "robots drawn 4 px wide" in ax.get_title()
    # The inset shows the tightest goals at their true size, large enough to see.
    (inset,) = ax.child_axes
    inset_widths = discs_px(fig, inset)
    per_metre = inset.transData.transform([1, 0])[0] - inset.transData.transform([0, 0])[0]
    assert inset_widths and all(w == pytest.approx(0.1 * per_metre, rel=1e-6) for w in inset_widths)
    assert min(inset_widths) > 10
    plt.close(fig)


def test_a_scene_at_a_readable_scale_is_drawn_at_true_size_without_inset() -> None:
    positions = long_line(n=6, length=3.0, radius=1.0)
    fig = paths_figure(positions, 0.1, dpi=DPI)
    ax = fig.axes[0]
    widths = discs_px(fig, ax)
    per_metre = ax.transData.transform([1, 0])[0] - ax.transData.transform([0, 0])[0]
    assert widths and all(w == pytest.approx(0.2 * per_metre, rel=1e-6) for w in widths)
    assert not ax.child_axes and "px wide" not in ax.get_title()
    plt.close(fig)


def test_animation_frames_draw_robots_at_least_min_px(tmp_path: Path) -> None:
    positions = long_line()
    plan = Plan(np.array([0.0, 100.0]), positions)
    fig, ax = plt.subplots(figsize=(7, 5))
    discs = draw_plan_frame(ax, plan, 0.05, dpi=80)
    fig.set_dpi(80)
    fig.canvas.draw()
    assert min(d.get_window_extent().width for d in discs) >= MIN_ROBOT_PX - 0.05
    plt.close(fig)
    gif = animate_plan(plan, 0.05, tmp_path / "line.gif", frames=3)
    assert gif.stat().st_size > 0


def test_formation_plot_of_a_long_line_writes_a_readable_png(tmp_path: Path) -> None:
    """Through the CLI: the PNG has content over much of its height, not one strip."""
    from PIL import Image

    positions = long_line()
    plan = {"status": "ok", "times": [0.0, 100.0], "waypoints": positions.tolist()}
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    png = tmp_path / "plan.png"
    run = subprocess.run(
        [sys.executable, "-m", "api.cli", "plot", str(tmp_path / "plan.json"), "--radius", "0.05",
         "--out", str(png)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "Ignoring fixed" not in run.stderr
    pixels = np.asarray(Image.open(png).convert("L"), dtype=int)
    rows = np.flatnonzero((pixels < 200).any(axis=1))
    assert rows[-1] - rows[0] > 0.8 * pixels.shape[0]  # drawn from top to bottom, not a strip
