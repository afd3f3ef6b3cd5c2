"""Method 1 (macroscopic) and method 2 (Möbius): known answers, properties, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.cases import Case, classify
from planner.errors import InfeasibleError, InvalidInputError
from planner.formation import Formation
from planner.geometry import closest_approach
from planner.macroscopic import (
    PAPER_TABLE_I,
    macroscopic_transform,
    table_one,
)
from planner.mobius import (
    CIRCLE_TO_LINE,
    LINE_TO_CIRCLE,
    RECIPROCAL,
    MobiusMap,
    circle_to_line_euclidean,
    circle_to_line_paper,
    mobius_goals,
    to_complex,
)
from planner.validation import closest_pair

R = 0.1


# --- method 1 -------------------------------------------------------------------------------


def test_deflation_to_zero_puts_every_robot_on_one_line_case_3():
    f = Formation(6, radius=1.0)
    res = macroscopic_transform(f, (1.5, 0.0), robot_radius=R)
    q = res.goals
    np.testing.assert_allclose(q[:, 1], 0.0, atol=1e-12)
    assert classify(f.positions(), q) is Case.GEOMETRIC_ALL
    assert closest_pair(q)[0] >= 2 * R


def test_auto_rotation_keeps_2R_through_the_whole_deflation():
    for n in (3, 4, 5, 6, 10):
        f = Formation(n, radius=1.5)
        res = macroscopic_transform(f, (2.0, 0.0), robot_radius=R)
        k1, k2 = res.path.keyframes[1], res.path.keyframes[2]
        p0, p1 = res.path.positions(k1), res.path.positions(k2)
        i, j = np.triu_indices(n, 1)
        d = closest_approach(p0[i] - p0[j], (p1[i] - p0[i]) - (p1[j] - p0[j]))
        assert d.min() >= 2 * R, n
        assert abs(res.rotation) <= math.pi / n + 1e-12


def test_every_robot_stays_on_the_model_along_the_path():
    f = Formation(5, radius=1.0, centroid=(2.0, 3.0))
    res = macroscopic_transform(
        f, (1.2, 0.3), robot_radius=R, rotation=0.2, corrective_rotation=None
    )
    for phase in range(res.path.phases):
        for u in (0.0, 0.3, 1.0):
            st_ = res.path.state_at(phase, u)
            a = st_.phi + np.arange(5) * f.angular_separation
            expected = np.column_stack([2 + st_.s_x * np.cos(a), 3 + st_.s_y * np.sin(a)])
            np.testing.assert_allclose(res.path.sample_phase(phase, np.array([u]))[0], expected)
    assert res.rotation == pytest.approx(0.2) and res.corrective_rotation == 0.0


def test_corrective_rotation_does_not_shrink_the_smallest_gap():
    f = Formation(9, radius=2.0)
    a = macroscopic_transform(f, (3.0, 0.0), robot_radius=R, corrective_rotation=None)
    b = macroscopic_transform(f, (3.0, 0.0), robot_radius=R, corrective_rotation="auto")
    assert closest_pair(b.goals)[0] >= closest_pair(a.goals)[0] - 1e-12


def test_crowded_deflation_is_infeasible_with_a_hint():
    with pytest.raises(InfeasibleError) as exc:
        macroscopic_transform(Formation(25, radius=2.0), (2.0, 0.0), robot_radius=R)
    assert exc.value.field == "target.macroscopic.shaping_radii"
    assert "s_x >=" in exc.value.reason


def test_bad_shaping_radii():
    with pytest.raises(InvalidInputError):
        macroscopic_transform(Formation(4, radius=1.0), (0.0, 0.0), robot_radius=R)
    with pytest.raises(InvalidInputError):
        macroscopic_transform(Formation(4, radius=1.0), (-1.0, 0.0), robot_radius=R)


def test_method_one_path_travels_with_the_problem_to_the_formation_planner():
    from planner.problem import Problem, RobotLimits, Status
    from planner.trajectory import plan_trajectory

    robot = RobotLimits(R, 1.0, 2.0)
    f = Formation(6, radius=1.0)
    moving = macroscopic_transform(f, (1.5, 0.0), robot_radius=R)
    problem = Problem.build(f.positions(), moving.goals, robot, pattern=moving.path)
    result = plan_trajectory(problem, "auto")
    assert result.status is Status.OK and result.solver.method == "formation"
    assert result.plan is not None and result.plan.times.shape[0] > 2
    # A path along which nothing moves is the identity's case; formation named still answers.
    still = macroscopic_transform(
        f, f.shaping_radii, robot_radius=R, rotation=0.0, corrective_rotation=None
    )
    problem = Problem.build(f.positions(), still.goals, robot, pattern=still.path)
    assert classify(problem.starts, problem.goals) is Case.IDENTITY
    assert plan_trajectory(problem, "auto").solver.method == "identity"
    named = plan_trajectory(problem, "formation")
    assert named.status is Status.OK and named.certificate.ok
    assert named.solver.method == "formation" and named.plan.times.shape == (2,)


def test_table_one_reproduces_at_least_15_of_16_cells():
    cells = table_one(robot_radius=0.075, radius=1.0)
    assert len(cells) == 16
    assert {(c.n, c.offset_deg) for c in cells} == {
        (n, o) for n, row in PAPER_TABLE_I.items() for o in row
    }
    assert sum(c.agrees for c in cells) >= 15
    # Coincidences are geometry, independent of R: n = 6 at 30 degrees pairs up all six robots.
    six_30 = next(c for c in cells if c.n == 6 and c.offset_deg == 30)
    assert six_30.ours == 3


# --- method 2 -------------------------------------------------------------------------------


def test_circle_to_line_sends_the_unit_circle_to_tan_half_angle():
    alpha = np.linspace(-3.0, 3.0, 13)
    w = CIRCLE_TO_LINE(np.exp(1j * alpha))
    np.testing.assert_allclose(w.imag, 0.0, atol=1e-12)
    np.testing.assert_allclose(w.real, np.tan(alpha / 2))


def test_euclidean_form_matches_the_complex_map_off_the_circle():
    rng = np.random.default_rng(1)
    z = rng.normal(size=20) + 1j * rng.normal(size=20)
    w = CIRCLE_TO_LINE(z)
    e = circle_to_line_euclidean(z.real, z.imag)
    np.testing.assert_allclose(e[:, 0] + 1j * e[:, 1], w)


def test_the_papers_printed_formula_is_a_projection_that_merges_robots():
    alpha = np.array([0.4, math.pi - 0.4])
    w = circle_to_line_paper(np.exp(1j * alpha))
    np.testing.assert_allclose(w.real, np.sin(alpha))
    assert w[0] == pytest.approx(w[1])  # two robots, one goal
    with pytest.raises(InfeasibleError):
        mobius_goals(
            Formation(6, 1.0).positions(), "circle_to_line", robot_radius=R, variant="paper"
        )
    # Odd n has no such pairs once the pole is mid-gap, so the labelled variant still works.
    ok = mobius_goals(
        Formation(5, 1.0).positions(), "circle_to_line", robot_radius=R, variant="paper"
    )
    assert ok.map is None


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(min_value=3, max_value=40),
    radius=st.floats(min_value=0.5, max_value=20.0),
    e=st.floats(min_value=0.3, max_value=3.0),
    phi=st.floats(min_value=-math.pi, max_value=math.pi),
    cx=st.floats(min_value=-50, max_value=50),
    cy=st.floats(min_value=-50, max_value=50),
)
def test_exact_inverse_restores_p(n, radius, e, phi, cx, cy):
    p = Formation(n, radius, e, phi, (cx, cy)).positions()
    res = mobius_goals(p, "circle_to_line", robot_radius=1e-3, magnification=1.7)
    scale = max(1.0, abs(cx), abs(cy), radius)
    assert np.abs(res.invert(res.goals) - p).max() <= 1e-9 * scale
    z = to_complex(p - p.mean(axis=0)) / radius
    z = z[np.abs(z + 1) > 1e-3]
    np.testing.assert_allclose(LINE_TO_CIRCLE(CIRCLE_TO_LINE(z)), z, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    c=st.floats(min_value=0.05, max_value=10.0) | st.floats(min_value=-10.0, max_value=-0.05),
    xs=st.lists(st.floats(min_value=-100, max_value=100), min_size=1, max_size=20),
)
def test_reciprocal_sends_the_line_y_c_onto_its_circle(c, xs):
    w = RECIPROCAL(np.asarray(xs) + 1j * c)
    centre, radius = -1j / (2 * c), 1 / (2 * abs(c))
    np.testing.assert_allclose(np.abs(w - centre), radius, rtol=1e-9, atol=1e-12)


def test_reciprocal_maps_a_line_through_the_origin_to_a_line_through_the_origin():
    # The real axis maps to itself; any other line through the origin to its mirror image.
    x = np.array([0.5, 1.0, -2.0, 7.0])
    np.testing.assert_allclose(RECIPROCAL(x + 0j).imag, 0.0)
    w = RECIPROCAL(x * np.exp(0.3j))
    np.testing.assert_allclose(np.angle(w) % math.pi, -0.3 % math.pi)


def test_polygon_to_line_goals_are_collinear_and_safe():
    for n in (5, 6, 17, 25):
        res = mobius_goals(Formation(n, 1.0).positions(), "circle_to_line", robot_radius=R)
        np.testing.assert_allclose(res.goals[:, 1], 0.0, atol=1e-9)
        assert closest_pair(res.goals)[0] >= 2 * R * 1.25 - 1e-9
        assert res.magnification >= 1.0


def test_line_to_circle_returns_a_circle():
    line = mobius_goals(Formation(8, 2.0).positions(), "circle_to_line", robot_radius=R)
    back = mobius_goals(line.goals, "line_to_circle", robot_radius=R)
    radii = np.linalg.norm(back.goals - back.goals.mean(axis=0), axis=1)
    assert np.ptp(radii) < 1e-9


def test_reciprocal_on_a_line_gives_an_irregular_circle():
    line = np.column_stack([np.linspace(-3, 3, 7), np.zeros(7)])
    res = mobius_goals(line, "reciprocal", robot_radius=0.01, line_offset=1.0)
    z = to_complex(res.goals)
    # Concyclic: the image of y = c is the circle of centre -i/(2c), radius 1/(2c), scaled and
    # moved as a whole, so every cross-ratio of four image points is real.
    cr = (z[0] - z[2]) * (z[1] - z[3]) / ((z[0] - z[3]) * (z[1] - z[2]))
    assert abs(cr.imag) < 1e-9
    gaps = np.abs(np.diff(z))
    assert np.ptp(gaps) > 0.1 * gaps.mean()  # unevenly spaced: irregular, as the paper saw


def test_singular_map_is_rejected():
    with pytest.raises(InvalidInputError) as exc:
        MobiusMap(1, 2, 2, 4)
    assert "a*d - b*c" in exc.value.reason
    with pytest.raises(InvalidInputError):
        MobiusMap(0, 0, 0, 0)


def test_robot_on_the_pole_is_rejected_and_named():
    p = Formation(2, 1.0).positions()  # robot 1 at (-1, 0), the pole of (z)/(z + 1)
    with pytest.raises(InvalidInputError) as exc:
        mobius_goals(p, "custom", robot_radius=R, custom=MobiusMap(1, 0, 1, 1))
    assert exc.value.field == "start[1]" and "pole" in exc.value.reason
    # Within 1e-9 of the pole counts too.
    with pytest.raises(InvalidInputError):
        MobiusMap(1, 0, 1, 1)(np.array([-1 + 5e-10j]))


def test_circle_to_line_moves_the_pole_off_robots_automatically():
    p = Formation(6, 1.0).positions()  # robot 3 sits on z = -1
    res = mobius_goals(p, "circle_to_line", robot_radius=R)
    assert np.isfinite(res.goals).all()
    # The pole (global direction pre_rotation + pi) sits mid-gap: half a gap from every robot.
    pole = res.pre_rotation + math.pi
    robots = np.arctan2(p[:, 1], p[:, 0])
    clearance = np.abs(np.angle(np.exp(1j * (robots - pole)))).min()
    assert clearance == pytest.approx(math.pi / 6)
    np.testing.assert_allclose(res.goals[:, 1], 0.0, atol=1e-12)  # the line is horizontal
    with pytest.raises(InvalidInputError):
        mobius_goals(p, "circle_to_line", robot_radius=R, rotate_off_pole=False)


def test_auto_magnification_separates_crowded_goals():
    res = mobius_goals(Formation(40, 1.0).positions(), "circle_to_line", robot_radius=R)
    assert res.magnification > 1.0
    assert closest_pair(res.goals)[0] == pytest.approx(2 * R * 1.25)


def test_automatic_inflation_finds_a_width_that_keeps_the_robots_apart():
    f = Formation(25, radius=2.0)
    res = macroscopic_transform(f, ("auto", 0.0), robot_radius=R)
    s_x = res.path.keyframes[-1].s_x
    assert s_x > 2.0  # it had to inflate: s_x = r is infeasible for 25 robots
    assert res.min_separation >= 2 * R * 1.25 - 1e-9
    assert closest_pair(res.goals)[0] >= 2 * R
    # and it is not wasteful: a line half as wide would not even keep 2R
    with pytest.raises(InfeasibleError):
        macroscopic_transform(f, (0.5 * s_x, 0.0), robot_radius=R)


def test_automatic_inflation_keeps_the_width_when_no_inflation_is_needed():
    f = Formation(4, radius=2.0)
    res = macroscopic_transform(f, ("auto", 0.0), robot_radius=R)
    assert res.path.keyframes[-1].s_x == pytest.approx(2.0)


def test_automatic_inflation_gives_up_with_a_reason():
    # Neighbours start just 2R apart: the deflation always squeezes them below 2R mid-way,
    # however wide the line is made.
    n = 60
    radius = 2 * R * 1.0001 / (2 * math.sin(math.pi / n))
    with pytest.raises(InfeasibleError) as exc:
        macroscopic_transform(Formation(n, radius), ("auto", 0.0), robot_radius=R)
    assert "no inflation of s_x" in exc.value.reason


def test_automatic_inflation_accepts_2R_when_more_width_stops_helping():
    # Starts spaced 2.5R: the margin 2.5R cannot be kept mid-deflation, but 2R can.
    res = macroscopic_transform(Formation(25, 1.0), ("auto", 0.0), robot_radius=R)
    assert 2 * R <= res.min_separation < 2 * R * 1.25


def test_singularity_is_judged_by_cancellation_not_by_size():
    # a*d - b*c = 1 exactly, however unequal the coefficients: a perfectly good map.
    m = MobiusMap(1e150, 0, 0, 1e-150)
    np.testing.assert_allclose(m(np.array([2.0 + 0j])), [2e300])
    # huge but proportional rows: singular however they are scaled
    with pytest.raises(InvalidInputError):
        MobiusMap(1e300, 2e300, 1e300, 2e300)
    with pytest.raises(InvalidInputError):
        MobiusMap(1 + 1e-14, 1, 1, 1)  # cancels to round-off


def test_the_line_runs_along_line_angle_and_the_quarter_turn_robots_stay():
    p = Formation(6, 1.0).positions()
    for angle in (0.0, math.pi / 2, math.pi / 3):
        res = mobius_goals(p, "circle_to_line", robot_radius=R, line_angle=angle)
        d = res.goals - res.goals.mean(axis=0)
        direction = np.array([math.cos(angle), math.sin(angle)])
        np.testing.assert_allclose(d @ np.array([-direction[1], direction[0]]), 0.0, atol=1e-9)
        # when a gap's middle is perpendicular to the line (0 and 60 degrees here, not 90 where
        # robots sit), the two robots a quarter turn from the pole are on the line: they stay
        fixed = np.sum(np.linalg.norm(res.goals - p, axis=1) < 1e-9)
        assert fixed == (0 if angle == math.pi / 2 else 2)
        np.testing.assert_allclose(res.invert(res.goals), p, atol=1e-12)
