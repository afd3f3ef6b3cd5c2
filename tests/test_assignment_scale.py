"""The assignments on random and adversarial instances (clustered goals, goals far from the
starts, rescaled goals, a circle to a line, one to five robots): min_sum on normalised
coordinates reaches the raw dense optimum and brute force; bottleneck matches brute force."""

from __future__ import annotations

from itertools import permutations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from planner.assignment import assign_bottleneck, assign_min_sum


def _instance(kind: str, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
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
    else:  # a circle to a line, method 2's shape
        ang = 2 * np.pi * np.arange(n) / n
        s = side * np.column_stack([np.cos(ang), np.sin(ang)])
        g = np.column_stack([np.linspace(-2 * side, 2 * side, n), np.full(n, 1.5 * side)])
        g = g[rng.permutation(n)]
    return s, g


def _sum_sq(s: np.ndarray, g: np.ndarray, a: np.ndarray) -> float:
    return float(np.sum((s - g[a]) ** 2))


def _longest(s: np.ndarray, g: np.ndarray, a: np.ndarray) -> float:
    return float(np.linalg.norm(s - g[a], axis=1).max())


KINDS = ["uniform", "far", "clustered", "scaled", "circle_line"]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 40, 400])
def test_min_sum_reaches_the_dense_optimum(kind, n):
    s, g = _instance(kind, n, seed=n)
    a = assign_min_sum(s, g)
    assert sorted(a) == list(range(n))
    rows, cols = linear_sum_assignment(cdist(s, g, "sqeuclidean"))
    best = float(cdist(s, g, "sqeuclidean")[rows, cols].sum())
    assert _sum_sq(s, g, a) == pytest.approx(best, rel=1e-9, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(min_value=1, max_value=7), st.integers(min_value=0, max_value=10_000))
def test_min_sum_matches_brute_force(n, seed):
    rng = np.random.default_rng(seed)
    s, g = rng.random((n, 2)), rng.random((n, 2)) * 3.0 + 5.0
    best = min(_sum_sq(s, g, np.array(p)) for p in permutations(range(n)))
    assert _sum_sq(s, g, assign_min_sum(s, g)) == pytest.approx(best, rel=1e-9, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(min_value=1, max_value=7), st.integers(min_value=0, max_value=10_000))
def test_bottleneck_matches_brute_force_with_far_goals(n, seed):
    rng = np.random.default_rng(seed)
    s, g = rng.random((n, 2)), rng.random((n, 2)) + [40.0, 0.0]
    d = cdist(s, g)
    best = min(max(d[i, p[i]] for i in range(n)) for p in permutations(range(n)))
    assert _longest(s, g, assign_bottleneck(s, g)) == pytest.approx(best, rel=1e-12)
