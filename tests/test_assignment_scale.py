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
from tests.assignment_instances import instance, longest, sum_sq

KINDS = ["uniform", "far", "clustered", "scaled", "circle_line"]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 40, 400])
def test_min_sum_reaches_the_dense_optimum(kind, n):
    s, g = instance(kind, n, seed=n)
    a = assign_min_sum(s, g)
    assert sorted(a) == list(range(n))
    rows, cols = linear_sum_assignment(cdist(s, g, "sqeuclidean"))
    best = float(cdist(s, g, "sqeuclidean")[rows, cols].sum())
    assert sum_sq(s, g, a) == pytest.approx(best, rel=1e-9, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(min_value=1, max_value=7), st.integers(min_value=0, max_value=10_000))
def test_min_sum_matches_brute_force(n, seed):
    rng = np.random.default_rng(seed)
    s, g = rng.random((n, 2)), rng.random((n, 2)) * 3.0 + 5.0
    best = min(sum_sq(s, g, np.array(p)) for p in permutations(range(n)))
    assert sum_sq(s, g, assign_min_sum(s, g)) == pytest.approx(best, rel=1e-9, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(min_value=1, max_value=7), st.integers(min_value=0, max_value=10_000))
def test_bottleneck_matches_brute_force_with_far_goals(n, seed):
    rng = np.random.default_rng(seed)
    s, g = rng.random((n, 2)), rng.random((n, 2)) + [40.0, 0.0]
    d = cdist(s, g)
    best = min(max(d[i, p[i]] for i in range(n)) for p in permutations(range(n)))
    assert longest(s, g, assign_bottleneck(s, g)) == pytest.approx(best, rel=1e-12)
