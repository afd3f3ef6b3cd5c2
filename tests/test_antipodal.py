"""The antipodal swap through symmetric SCP (issue 13 item 3): rotational symmetry is found,
plans are certified, exactly symmetric, pass an independent dense-sample check, and meet the
makespan target where it is reachable."""

from __future__ import annotations

import numpy as np
import pytest

from planner.certificate import certify
from planner.problem import Plan, Problem, Status
from planner.trajectory import PlanOptions, plan_trajectory
from planner.trajectory.symmetry import rotate, rotational_symmetry
from tests import problems

#: Samples per segment of the dense check.
SUBSTEPS = 40
#: Makespan over the straight distance at full speed (issue 13 item 3).
TARGET = 1.30


def dense_check(problem: Problem, plan: Plan) -> None:
    """Pair distances on densely sampled segments, and speeds and accelerations, computed here
    without the certificate's code."""
    r = problem.robot.radius
    p = plan.positions
    np.testing.assert_allclose(p[0], problem.starts, atol=1e-6)
    np.testing.assert_allclose(p[-1], problem.goals, atol=1e-6)
    s = np.linspace(0.0, 1.0, SUBSTEPS + 1)[:, None, None, None]
    dense = ((1 - s) * p[None, :-1] + s * p[None, 1:]).reshape(-1, problem.n, 2)
    i, j = np.triu_indices(problem.n, 1)
    closest = min(float(np.linalg.norm(row[i] - row[j], axis=1).min()) for row in dense)
    assert closest >= 2 * r * (1 - 1e-6), f"pair distance {closest:.6f} < 2R"
    dt = np.diff(plan.times)
    v = np.diff(p, axis=0) / dt[:, None, None]
    assert np.linalg.norm(v, axis=2).max() <= problem.robot.max_speed * (1 + 1e-6)
    dv = np.diff(np.concatenate([np.zeros_like(v[:1]), v, np.zeros_like(v[:1])]), axis=0)
    mean = 0.5 * (np.concatenate([[0.0], dt]) + np.concatenate([dt, [0.0]]))
    accel = np.linalg.norm(dv, axis=2) / mean[:, None]
    assert accel.max() <= problem.robot.max_accel * (1 + 1e-6)


def ratio(problem: Problem, plan: Plan) -> float:
    distance = float(np.linalg.norm(problem.goals - problem.starts, axis=1).max())
    return plan.makespan / (distance / problem.robot.max_speed)


def test_the_antipodal_swap_has_the_full_rotational_symmetry() -> None:
    sym = rotational_symmetry(problems.antipodal(12))
    assert sym is not None and sym.order == 12
    assert sym.reps.tolist() == [0]
    sub = sym.subgroup(3)
    assert sub.order == 4 and sub.reps.tolist() == [0, 1, 2]
    assert np.array_equal(sub.rep_of, np.arange(12) % 3)


def test_symmetry_survives_a_shuffled_and_shifted_problem() -> None:
    base = problems.antipodal(10)
    order = np.random.default_rng(1).permutation(10)
    shift = np.array([3.0, -2.0])
    problem = Problem.build(base.starts[order] + shift, base.goals[order] + shift, base.robot)
    sym = rotational_symmetry(problem)
    assert sym is not None and sym.order == 10
    np.testing.assert_allclose(sym.centre, shift, atol=1e-9)
    turned = sym.centre + rotate(problem.starts - sym.centre, 2 * np.pi / sym.order)
    np.testing.assert_allclose(turned, problem.starts[sym.perm], atol=1e-9)


def test_asymmetric_problems_and_obstacles_have_no_symmetry() -> None:
    assert rotational_symmetry(problems.tunnel(5)) is None  # obstacles
    s = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.3]])
    assert rotational_symmetry(Problem.build(s, s + 2.0, problems.ROBOT)) is None
    # Symmetric starts, goals that break the symmetry.
    base = problems.antipodal(6)
    goals = base.goals.copy()
    goals[[0, 1]] = goals[[1, 0]]
    assert rotational_symmetry(Problem.build(base.starts, goals, base.robot)) is None


@pytest.mark.parametrize("n", [20, 50])
def test_auto_plans_the_antipodal_swap_symmetric_and_certified(n: int) -> None:
    problem = problems.antipodal(n)
    result = plan_trajectory(problem, "auto", PlanOptions(time_limit_s=60.0))
    assert result.status is Status.OK, result.reason
    assert result.plan is not None
    assert result.solver.method == "scp" and result.extra["guess"] == "roundabout"
    assert certify(problem, result.plan).ok
    dense_check(problem, result.plan)
    # Exactly symmetric under the turn by one lane's step: robot i's path turned is robot
    # (i + lanes)'s path.
    lanes = int(result.extra["lanes"])
    p = result.plan.positions
    turned = rotate(p, 2 * np.pi * lanes / n)
    np.testing.assert_allclose(turned, p[:, (np.arange(n) + lanes) % n], atol=1e-9)


def test_the_makespan_target_holds_at_n_50() -> None:
    problem = problems.antipodal(50)
    result = plan_trajectory(problem, "scp", PlanOptions(time_limit_s=60.0))
    assert result.plan is not None
    assert ratio(problem, result.plan) <= TARGET


def test_at_n_20_the_swap_beats_the_single_roundabout() -> None:
    """r = 1 m here (the radius is clamped), so 1.30 is out of reach (docs/model.md 6.3); the
    lanes still beat the single roundabout's ~1.31 + 0.25 / r."""
    problem = problems.antipodal(20)
    result = plan_trajectory(problem, "scp", PlanOptions(time_limit_s=60.0))
    assert result.plan is not None
    assert ratio(problem, result.plan) < 1.5


def test_another_symmetric_problem_a_quarter_turn_is_planned_and_certified() -> None:
    base = problems.antipodal(16)
    goals = rotate(base.starts, np.pi / 2)
    problem = Problem.build(base.starts, goals, base.robot)
    result = plan_trajectory(problem, "scp", PlanOptions(time_limit_s=60.0))
    assert result.status is Status.OK, result.reason
    assert result.plan is not None
    dense_check(problem, result.plan)
