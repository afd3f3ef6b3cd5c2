"""Assignment instances shared by the assignment tests: random, adversarial and degenerate
start and goal sets, and the two costs the assignments are judged by."""

from __future__ import annotations

import numpy as np


def instance(kind: str, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Starts and goals (n, 2) of one ``kind``: uniform, far (goals 1e4 m away), clustered,
    scaled (goals 25 times as spread), grid (many exactly tied costs), duplicates (robots and
    goals stacked on a few points) or circle_line (a circle to a line, method 2's shape)."""
    rng = np.random.default_rng(seed)
    side = np.sqrt(n) + 1.0
    s = rng.uniform(0.0, side, (n, 2))
    if kind == "uniform":
        g = rng.uniform(0.0, side, (n, 2))
    elif kind == "far":
        g = rng.uniform(0.0, side, (n, 2)) + [1e4, -3e3]
    elif kind == "clustered":
        g = rng.normal(0.0, 0.05 * side, (n, 2)) + [3.0 * side, 0.0]
    elif kind == "scaled":
        g = 25.0 * rng.uniform(0.0, side, (n, 2))
    elif kind == "grid":
        k = int(np.ceil(np.sqrt(n)))
        cells = np.array([(i, j) for i in range(k) for j in range(k)], dtype=float)[:n]
        s, g = cells.copy(), cells[rng.permutation(n)] + [0.5, 0.0]
    elif kind == "duplicates":
        s = rng.integers(0, 3, (n, 2)).astype(float)
        g = rng.integers(0, 3, (n, 2)).astype(float) + [5.0, 0.0]
    elif kind == "circle_line":
        ang = 2 * np.pi * np.arange(n) / n
        s = side * np.column_stack([np.cos(ang), np.sin(ang)])
        g = np.column_stack([np.linspace(-2 * side, 2 * side, n), np.full(n, 1.5 * side)])
        g = g[rng.permutation(n)]
    else:
        raise ValueError(f"unknown instance kind {kind!r}")
    return s, g


def sum_sq(s: np.ndarray, g: np.ndarray, a: np.ndarray) -> float:
    """The min_sum cost of assignment ``a`` (robot i to goal a[i])."""
    return float(np.sum((s - g[a]) ** 2))


def longest(s: np.ndarray, g: np.ndarray, a: np.ndarray) -> float:
    """The bottleneck cost of assignment ``a``: its longest move."""
    return float(np.linalg.norm(s - g[a], axis=1).max())
