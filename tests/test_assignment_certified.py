"""The sparse certified assignments: they reach the dense optimum on random, structured and
degenerate instances, their proofs reject what they must, and a failed proof falls back to the
dense solvers with the same answer."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

import planner.assignment.bottleneck as bottleneck_mod
import planner.assignment.min_sum as min_sum_mod
from planner.assignment import assign_bottleneck, assign_min_sum
from planner.assignment.augment import maximise_matching
from planner.assignment.bottleneck import _Budget, augment_full, sparse_bottleneck
from planner.assignment.dense import _has_perfect_matching, bottleneck_dense, min_sum_dense
from planner.assignment.graph import graph_of, pair_keys
from planner.assignment.lifted import cheapest_goals
from planner.assignment.min_sum import certified_min_sum
from planner.assignment.normalise import normalise
from planner.assignment.potentials import goal_prices
from tests.assignment_instances import instance, longest, sum_sq

KINDS = ["uniform", "far", "clustered", "grid", "duplicates", "circle_line"]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", [1, 2, 7, 60, 250])
def test_certified_min_sum_is_the_dense_optimum(kind, n):
    s, g = instance(kind, n, seed=n)
    a = certified_min_sum(normalise(s), normalise(g))
    assert a is not None, "the certificate should hold on these instances"
    assert sorted(a) == list(range(n))
    best = sum_sq(s, g, min_sum_dense(s, g))
    assert sum_sq(s, g, a) == pytest.approx(best, rel=1e-9, abs=1e-9)


@settings(max_examples=25, deadline=None)
@given(st.integers(min_value=1, max_value=40), st.integers(min_value=0, max_value=10_000))
def test_certified_min_sum_matches_dense_on_random_instances(n, seed):
    rng = np.random.default_rng(seed)
    s, g = rng.random((n, 2)), rng.random((n, 2)) * rng.uniform(0.1, 10.0)
    a = certified_min_sum(normalise(s), normalise(g))
    assert a is not None
    assert sum_sq(s, g, a) == pytest.approx(sum_sq(s, g, min_sum_dense(s, g)), rel=1e-9)


def test_a_failed_min_sum_certificate_falls_back_to_dense(monkeypatch):
    s, g = instance("uniform", 150, seed=3)
    real = min_sum_mod.certify
    calls = {"dense": 0}

    def broken(*args, **kwargs):
        ok, values, idx = real(*args, **kwargs)
        return np.ones_like(ok), values, idx

    def dense(*args):
        calls["dense"] += 1
        return min_sum_dense(*args)

    monkeypatch.setattr(min_sum_mod, "certify", broken)
    monkeypatch.setattr(min_sum_mod, "min_sum_dense", dense)
    assert certified_min_sum(normalise(s), normalise(g)) is None
    a = assign_min_sum(s, g)
    assert calls["dense"] == 1
    assert sum_sq(s, g, a) == pytest.approx(sum_sq(s, g, min_sum_dense(s, g)), rel=1e-9)


def test_prices_reject_a_matching_that_is_not_optimal():
    # Two robots, two goals, all four pairs; the crossing matching has a negative cycle.
    s = np.array([[0.0, 0.0], [1.0, 0.0]])
    g = np.array([[0.0, 1.0], [1.0, 1.0]])
    keys = np.sort(pair_keys(2, np.array([0, 0, 1, 1]), np.array([0, 1, 0, 1])))
    graph = graph_of(2, keys, np.sum((s[keys // 2] - g[keys % 2]) ** 2, axis=1))
    assert goal_prices(graph, np.array([1, 0]), np.zeros(2), 1e-12) is None
    assert goal_prices(graph, np.array([0, 1]), np.zeros(2), 1e-12) is not None


def test_cheapest_goals_after_prices_match_brute_force():
    rng = np.random.default_rng(5)
    s, g, v = rng.random((30, 2)), rng.random((40, 2)), rng.normal(0.0, 0.3, 40)
    values, idx = cheapest_goals(s, g, v, 3)
    brute = cdist(s, g, "sqeuclidean") - v
    np.testing.assert_allclose(values, np.sort(brute, axis=1)[:, :3], atol=1e-12)
    np.testing.assert_allclose(np.take_along_axis(brute, idx, axis=1), values, atol=1e-12)


def test_augmenting_paths_find_a_perfect_matching_or_prove_none():
    rows, cols = np.array([0, 0, 1, 2, 2]), np.array([0, 1, 0, 1, 2])
    goal_of = np.full(3, -1)
    assert maximise_matching(3, rows, cols, goal_of)
    assert sorted(goal_of) == [0, 1, 2] and goal_of[1] == 0
    # Robots 0 and 1 both only reach goal 0 (Hall's condition fails).
    goal_of = np.full(3, -1)
    assert not maximise_matching(3, np.array([0, 1, 2]), np.array([0, 0, 2]), goal_of)


def assert_dense_bottleneck(s: np.ndarray, g: np.ndarray, a: np.ndarray | None) -> None:
    """``a`` is an assignment with the dense search's longest move and, among those, its sum of
    squares."""
    assert a is not None
    assert sorted(a) == list(range(len(s)))
    b = bottleneck_dense(s, g)
    assert longest(s, g, a) == pytest.approx(longest(s, g, b), rel=1e-12)
    assert sum_sq(s, g, a) == pytest.approx(sum_sq(s, g, b), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("kind", [*KINDS, "scaled"])
@pytest.mark.parametrize("n", [1, 2, 7, 60, 150])
def test_sparse_bottleneck_keeps_the_dense_semantics(kind, n):
    s, g = instance(kind, n, seed=n + 1)
    assert_dense_bottleneck(s, g, sparse_bottleneck(s, g))


def test_bottleneck_trades_sum_for_a_shorter_longest_line():
    s = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    g = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    a = sparse_bottleneck(s, g)
    assert a is not None and longest(s, g, a) == pytest.approx(1.0)


def test_a_failed_bottleneck_proof_falls_back_to_dense(monkeypatch):
    s, g = instance("uniform", 120, seed=9)
    monkeypatch.setattr(bottleneck_mod, "goal_prices", lambda *args: None)
    assert sparse_bottleneck(s, g) is None
    a, b = assign_bottleneck(s, g), bottleneck_dense(s, g)
    assert longest(s, g, a) == pytest.approx(longest(s, g, b), rel=1e-12)
    assert sum_sq(s, g, a) == pytest.approx(sum_sq(s, g, b), rel=1e-9)


@pytest.mark.parametrize("kind", [*KINDS, "scaled"])
@pytest.mark.parametrize("n", [7, 60, 150, 300])
def test_bottleneck_proved_on_the_complete_graph_keeps_the_dense_semantics(kind, n, monkeypatch):
    # No pair list: the longest distance is proved by complete-graph augmenting searches (or
    # the lower bound), the sum of squares by the lifted check over the allowed pairs.
    monkeypatch.setattr(bottleneck_mod, "MAX_PAIRS_PER_ROBOT", 0)
    s, g = instance(kind, n, seed=n + 2)
    assert_dense_bottleneck(s, g, sparse_bottleneck(s, g))


@settings(max_examples=30, deadline=None)
@given(
    st.integers(min_value=1, max_value=30),
    st.integers(min_value=0, max_value=10_000),
    st.floats(min_value=0.05, max_value=1.5),
)
def test_complete_graph_augmenting_decides_perfect_matchings(n, seed, t):
    rng = np.random.default_rng(seed)
    s, g = rng.random((n, 2)), rng.random((n, 2))
    goal_of = rng.permutation(n).astype(np.intp)  # a partial matching to repair
    goal_of[np.linalg.norm(s - g[goal_of], axis=1) >= t] = -1
    found = augment_full(s, g, (cKDTree(s), cKDTree(g)), t, goal_of, _Budget(10**9))
    assert found is (bool(_has_perfect_matching(cdist(s, g) < t)))
    held = goal_of[goal_of >= 0]
    assert len(np.unique(held)) == len(held)
    assert (np.linalg.norm(s - g[np.maximum(goal_of, 0)], axis=1)[goal_of >= 0] < t).all()
    if found:
        assert sorted(goal_of) == list(range(n))


def test_an_exhausted_search_budget_falls_back_to_dense(monkeypatch):
    s, g = instance("uniform", 200, seed=4)
    monkeypatch.setattr(bottleneck_mod, "MAX_PAIRS_PER_ROBOT", 0)
    monkeypatch.setattr(bottleneck_mod, "MAX_WORK_PER_ROBOT", 0)
    assert sparse_bottleneck(s, g) is None
    a, b = assign_bottleneck(s, g), bottleneck_dense(s, g)
    assert longest(s, g, a) == pytest.approx(longest(s, g, b), rel=1e-12)
    assert sum_sq(s, g, a) == pytest.approx(sum_sq(s, g, b), rel=1e-9)
