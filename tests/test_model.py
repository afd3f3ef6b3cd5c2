"""Known answers for the formation model, elementary transformations, cases and assignment."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import pdist

from planner.assignment import assign_goals
from planner.bounds import makespan_lower_bound, rest_to_rest_time
from planner.cases import Case, classify
from planner.errors import InvalidInputError
from planner.formation import Formation, neighbour_distances
from planner.transforms import rotate, rotate_about_robot, translate


def test_positions_from_primitives_known_answer():
    f = Formation(4, radius=2.0, elongation=1.0, orientation=0.0, centroid=(1.0, -1.0))
    expected = np.array([[3.0, -1.0], [1.0, 1.0], [-1.0, -1.0], [1.0, -3.0]])
    np.testing.assert_allclose(f.positions(), expected, atol=1e-12)


def test_shaping_radii_and_axis_ratio_follow_the_formulas_not_the_prose():
    f = Formation(5, radius=2.0, elongation=1.5)
    s_x, s_y = f.shaping_radii
    assert s_x == pytest.approx(3.0) and s_y == pytest.approx(2.0 / 1.5)
    # s_x / s_y = e**2, not e (docs/model.md section 1).
    assert f.axis_ratio == pytest.approx(1.5**2)
    assert not f.is_regular
    p = f.positions()
    assert np.max(np.abs(p[:, 0])) <= s_x + 1e-12 and np.max(np.abs(p[:, 1])) <= s_y + 1e-12


def test_regular_pattern_has_equal_neighbour_distances():
    f = Formation(7, radius=1.5)
    d = neighbour_distances(f.positions())
    np.testing.assert_allclose(d, 2 * 1.5 * math.sin(math.pi / 7))
    assert f.is_regular
    irregular = Formation(7, radius=1.5, elongation=2.0)
    assert np.ptp(neighbour_distances(irregular.positions())) > 0.1


def test_custom_angular_separation():
    f = Formation(3, radius=1.0, theta=math.radians(30))
    np.testing.assert_allclose(np.degrees(f.angles()), [0, 30, 60])


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"n": 1, "radius": 1.0}, "start.polygon.n"),
        ({"n": 4, "radius": 0.0}, "start.polygon.radius"),
        ({"n": 4, "radius": float("nan")}, "start.polygon.radius"),
        ({"n": 4, "radius": 1.0, "elongation": -2.0}, "start.polygon.elongation"),
        ({"n": 4, "radius": 1.0, "orientation": float("inf")}, "start.polygon.orientation_deg"),
        ({"n": 10**6, "radius": 1.0}, "start.polygon.n"),
    ],
)
def test_bad_primitives_name_the_field(kwargs, field):
    with pytest.raises(InvalidInputError) as exc:
        Formation(**kwargs)
    assert exc.value.field == field


def test_rotation_about_centroid_keeps_every_distance_and_is_case_1():
    p = Formation(6, radius=1.0, orientation=0.1).positions()
    q = rotate(p, math.radians(30))
    np.testing.assert_allclose(pdist(q), pdist(p), atol=1e-12)
    np.testing.assert_allclose(q.mean(axis=0), p.mean(axis=0), atol=1e-12)
    assert classify(p, q) is Case.ELEMENTARY_ALL


def test_translation_is_case_1():
    p = Formation(5, radius=1.0).positions()
    assert classify(p, translate(p, np.array([2.0, -1.0]))) is Case.ELEMENTARY_ALL


def test_rotation_about_robot_keeps_the_pivot_and_is_case_2():
    p = Formation(6, radius=1.0).positions()
    q = rotate_about_robot(p, math.radians(45), pivot=2)
    np.testing.assert_array_equal(q[2], p[2])
    np.testing.assert_allclose(pdist(q), pdist(p), atol=1e-12)
    assert classify(p, q) is Case.ELEMENTARY_PIVOT


def test_scaling_changes_geometry_case_3_and_fixed_robot_case_4():
    p = Formation(6, radius=1.0, orientation=0.2).positions()
    assert classify(p, 2 * p) is Case.GEOMETRIC_ALL
    q = 2 * p
    q[0] = p[0]
    assert classify(p, q) is Case.GEOMETRIC_FIXED
    assert classify(p, p) is Case.IDENTITY


def test_reflection_is_not_the_same_geometry():
    # An irregular triangle and its mirror image: same distances, but not a rigid motion.
    p = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 1.0]])
    q = p * np.array([-1.0, 1.0]) + np.array([5.0, 0.0])
    assert classify(p, q) is Case.GEOMETRIC_ALL


def test_case_tolerance():
    p = Formation(4, radius=1.0).positions()
    q = p + 1e-9
    assert classify(p, q) is Case.IDENTITY
    assert classify(p, q, tol=1e-12) is Case.ELEMENTARY_ALL


def test_min_sum_assignment_is_optimal_on_a_known_answer():
    starts = np.array([[0.0, 0.0], [10.0, 0.0]])
    goals = np.array([[10.0, 1.0], [0.0, 1.0]])
    np.testing.assert_array_equal(assign_goals(starts, goals, "min_sum"), [1, 0])
    np.testing.assert_array_equal(assign_goals(starts, goals, "keep"), [0, 1])


def test_bottleneck_minimises_the_longest_distance():
    # min_sum prefers 2 short + 1 long; bottleneck accepts a larger sum for a shorter maximum.
    starts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    goals = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    b = assign_goals(starts, goals, "bottleneck")
    m = assign_goals(starts, goals, "min_sum")
    longest = lambda a: np.linalg.norm(goals[a] - starts, axis=1).max()  # noqa: E731
    assert longest(b) <= longest(m) + 1e-12
    assert longest(b) == pytest.approx(1.0)


@settings(max_examples=40, deadline=None)
@given(st.integers(min_value=2, max_value=9), st.integers(min_value=0, max_value=10_000))
def test_bottleneck_matches_brute_force(n, seed):
    from itertools import permutations

    rng = np.random.default_rng(seed)
    s, g = rng.random((n, 2)), rng.random((n, 2))
    if n > 7:
        s, g = s[:7], g[:7]
    d = np.linalg.norm(s[:, None] - g[None], axis=2)
    best = min(max(d[i, p[i]] for i in range(len(s))) for p in permutations(range(len(s))))
    a = assign_goals(s, g, "bottleneck")
    assert sorted(a) == list(range(len(s)))
    assert d[np.arange(len(s)), a].max() == pytest.approx(best)


def test_unknown_assignment_names_the_field():
    with pytest.raises(InvalidInputError) as exc:
        assign_goals(np.zeros((2, 2)), np.ones((2, 2)), "greedy")
    assert exc.value.field == "planner.assignment"


def test_rest_to_rest_lower_bound_known_answers():
    # Long move: L/v + v/a; short move (never reaches v_max): 2*sqrt(L/a).
    assert float(rest_to_rest_time(10.0, 1.0, 2.0)) == pytest.approx(10.5)
    assert float(rest_to_rest_time(0.25, 1.0, 1.0)) == pytest.approx(1.0)
    s = np.zeros((2, 2))
    g = np.array([[10.0, 0.0], [0.25, 0.0]])
    assert makespan_lower_bound(s, g, 1.0, 2.0) == pytest.approx(10.5)


def test_planner_errors_survive_pickling_with_their_fields():
    import pickle

    from planner.errors import InfeasibleError, SolverError

    for err in (
        InvalidInputError("start[1]", "on the pole"),
        InfeasibleError("target", "too close"),
        SolverError("osqp", "primal infeasible", "QP failed"),
    ):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err)
        assert getattr(back, "field", None) == getattr(err, "field", None)
