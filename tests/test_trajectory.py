"""Every trajectory planner on small named problems, each plan checked by the certificate and by
an independent dense-sampling check written here."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

from planner.certificate import certify
from planner.problem import Plan, Problem, Status
from planner.trajectory import PlanOptions, available_methods, load_planners, plan_trajectory
from tests import problems

warnings.filterwarnings("ignore", message="OSQP exited")

TOL = 1e-9
SUBSTEPS = 50


def independent_check(problem: Problem, plan: Plan) -> None:
    """Dense sampling of the linear interpolation: pair distances, obstacle clearance, limits."""
    r = problem.robot.radius
    p, t = plan.positions, plan.times
    np.testing.assert_allclose(p[0], problem.starts, atol=1e-6)
    np.testing.assert_allclose(p[-1], problem.goals, atol=1e-6)
    s = np.linspace(0.0, 1.0, SUBSTEPS + 1)[:, None, None, None]
    dense = ((1 - s) * p[None, :-1] + s * p[None, 1:]).reshape(-1, problem.n, 2)
    diff = dense[:, :, None, :] - dense[:, None, :, :]
    dist = np.linalg.norm(diff, axis=-1)
    dist[:, np.arange(problem.n), np.arange(problem.n)] = np.inf
    assert dist.min() >= 2 * r * (1 - 1e-6) - TOL, f"pair distance {dist.min():.6f} < 2R"
    for o in problem.obstacles:
        v0, v1 = o.vertices, np.roll(o.vertices, -1, axis=0)
        e = v1 - v0
        rel = dense.reshape(-1, 2)[:, None, :] - v0[None]
        w = np.clip((rel * e).sum(-1) / (e * e).sum(-1), 0.0, 1.0)
        d = np.linalg.norm(rel - w[..., None] * e, axis=-1).min(axis=1)
        inside = (e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0] >= 0).all(axis=1)
        assert not inside.any(), "a robot centre enters an obstacle"
        assert d.min() >= r * (1 - 1e-6) - TOL, f"obstacle clearance {d.min():.6f} < R"
    dt = np.diff(t)
    v = np.diff(p, axis=0) / dt[:, None, None]
    assert np.linalg.norm(v, axis=2).max() <= problem.robot.max_speed * (1 + 1e-6)
    dv = np.diff(np.concatenate([np.zeros_like(v[:1]), v, np.zeros_like(v[:1])]), axis=0)
    mean = 0.5 * (np.concatenate([[0.0], dt]) + np.concatenate([dt, [0.0]]))
    assert (np.linalg.norm(dv, axis=2) / mean[:, None]).max() <= problem.robot.max_accel * (
        1 + 1e-6
    )


def check_ok(problem: Problem, method: str) -> Plan:
    result = plan_trajectory(problem, method, PlanOptions(time_limit_s=30.0))
    assert result.status is Status.OK, result.reason
    assert result.plan is not None
    assert certify(problem, result.plan).ok
    independent_check(problem, result.plan)
    return result.plan


def test_registry_order() -> None:
    load_planners()
    methods = available_methods()
    assert methods == [
        "identity",
        "formation",
        "straight",
        "altitude",
        "lanes",
        "timing",
        "scp",
        "nlp",
    ]


def still_problem() -> Problem:
    """Four robots whose goals are their starts: only the identity's case."""
    s = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]
    return Problem.build(s, s, problems.ROBOT)


def pattern_problem() -> Problem:
    """A hexagon deflated onto a line by method 1, its own path attached (``formation``)."""
    from planner.formation import Formation
    from planner.macroscopic import macroscopic_transform

    f = Formation(6, radius=1.0)
    res = macroscopic_transform(f, (1.5, 0.0), robot_radius=problems.ROBOT.radius)
    return Problem.build(f.positions(), res.goals, problems.ROBOT, pattern=res.path)


#: A problem every planner applies to, by name (the identity and formation need their own).
APPLIES = {"identity": still_problem, "formation": pattern_problem}


def test_identity_plans_two_rows_that_certify() -> None:
    problem = still_problem()
    result = plan_trajectory(problem, "auto")
    assert result.status is Status.OK and result.certificate.ok
    assert result.solver.method == "identity"
    assert result.solver.attempts == (("identity", "ok"),)
    assert result.plan is not None and result.plan.times.shape == (2,)
    independent_check(problem, result.plan)


def test_auto_follows_the_pattern_path_first() -> None:
    problem = pattern_problem()
    result = plan_trajectory(problem, "auto")
    assert result.status is Status.OK, result.reason
    assert result.solver.method == "formation"
    assert result.solver.attempts == (("formation", "ok"),)
    assert result.plan is not None
    independent_check(problem, result.plan)
    refined = plan_trajectory(problem, "auto", PlanOptions(refine=True))
    assert refined.solver.method == "formation+retime"
    assert refined.certificate.ok
    assert refined.plan.makespan < result.plan.makespan  # type: ignore[union-attr]


def test_auto_skips_the_planners_that_do_not_apply() -> None:
    result = plan_trajectory(problems.cross4(), "auto", PlanOptions(time_limit_s=30.0))
    assert result.status is Status.OK, result.reason
    tried = [name for name, _ in result.solver.attempts]
    assert "identity" not in tried and "formation" not in tried
    assert tried[0] == "straight"


@pytest.mark.parametrize(
    ("method", "problem", "words"),
    [
        ("identity", problems.cross4, "robot 0 moves"),
        ("formation", problems.cross4, "macroscopic target"),
    ],
)
def test_naming_a_planner_that_does_not_apply_is_bad_input(method, problem, words) -> None:
    from planner.errors import InvalidInputError

    with pytest.raises(InvalidInputError) as exc:
        plan_trajectory(problem(), method)
    assert exc.value.field == "planner.method"
    assert words in exc.value.reason


def test_formation_does_not_apply_with_obstacles() -> None:
    from planner.errors import InvalidInputError

    p = pattern_problem()
    walled = Problem.build(
        p.starts, p.goals, p.robot, (problems.rectangle(5.0, 5.0, 6.0, 6.0),), p.pattern
    )
    with pytest.raises(InvalidInputError, match="obstacles"):
        plan_trajectory(walled, "formation")
    result = plan_trajectory(walled, "auto", PlanOptions(time_limit_s=30.0))
    assert result.status is Status.OK, result.reason
    assert "formation" not in [name for name, _ in result.solver.attempts]


def test_a_pattern_that_misses_the_goals_is_bad_input() -> None:
    from planner.errors import InvalidInputError

    p = pattern_problem()
    with pytest.raises(InvalidInputError) as exc:
        Problem.build(p.starts, p.goals + 0.5, p.robot, pattern=p.pattern)
    assert exc.value.field == "pattern" and "goals" in exc.value.reason


SMALL = {
    "head_on_swap": problems.head_on_swap,
    "cross4": problems.cross4,
    "antipodal8": lambda: problems.antipodal(8),
    "tunnel5": lambda: problems.tunnel(5),
}


@pytest.mark.parametrize("name", sorted(SMALL))
@pytest.mark.parametrize("method", ["scp", "auto"])
def test_planner_certifies_small_cases(method: str, name: str) -> None:
    problem = SMALL[name]()
    plan = check_ok(problem, method)
    # Swaps need a detour: the plan is longer than the straight lines, never shorter.
    assert plan.path_lengths.sum() >= np.linalg.norm(problem.goals - problem.starts, axis=1).sum()


@pytest.mark.parametrize("name", ["head_on_swap", "cross4", "antipodal8"])
def test_nlp_certifies_swaps(name: str) -> None:
    check_ok(SMALL[name](), "nlp")


def test_timing_waits_instead_of_colliding() -> None:
    problem = problems.crossing_pair()
    straight = plan_trajectory(problem, "straight")
    assert straight.status is Status.NOT_CERTIFIED  # synchronised, they meet at the origin
    plan = check_ok(problem, "timing")
    assert plan.makespan > straight.plan.makespan  # type: ignore[union-attr]
    # Still on the straight lines: every waypoint of robot 0 has y = 0, of robot 1 has x = 0.
    assert np.abs(plan.positions[:, 0, 1]).max() < 1e-12
    assert np.abs(plan.positions[:, 1, 0]).max() < 1e-12


def test_timing_reports_head_on_swap_it_cannot_solve() -> None:
    result = plan_trajectory(problems.head_on_swap(), "timing")
    assert result.status is Status.NOT_CERTIFIED
    assert result.reason and "straight line" in result.reason


@pytest.mark.parametrize("method", ["timing", "lanes", "scp", "nlp", "auto"])
@pytest.mark.parametrize("case", ["closed_room", "goal_in_obstacle"])
def test_infeasible_instances_return_a_status(method: str, case: str) -> None:
    result = plan_trajectory(getattr(problems, case)(), method, PlanOptions(time_limit_s=10.0))
    assert result.status is Status.INFEASIBLE
    assert result.reason and ("obstacle" in result.reason or "passage" in result.reason)


@pytest.mark.parametrize(
    "method", ["identity", "formation", "straight", "lanes", "timing", "scp", "nlp", "auto"]
)
def test_expired_deadline_is_time_limit(method: str) -> None:
    """Every planner of test_registry_order, and auto, answers TIME_LIMIT past its deadline."""
    problem = APPLIES.get(method, lambda: problems.antipodal(8))()
    options = PlanOptions(time_limit_s=1.0, deadline=time.monotonic() - 1.0)
    result = plan_trajectory(problem, method, options)
    assert result.status is Status.TIME_LIMIT
    assert result.reason and "time limit" in result.reason
    assert result.plan is None


@pytest.mark.parametrize(
    ("raised", "status"),
    [
        ("time_limit", Status.TIME_LIMIT),
        ("solver", Status.SOLVER_ERROR),
        ("infeasible", Status.INFEASIBLE),
    ],
)
def test_a_planner_that_raises_gets_a_status(monkeypatch, raised: str, status: Status) -> None:
    from planner.errors import InfeasibleError, SolverError, TimeLimitError
    from planner.trajectory import PLANNERS
    from planner.trajectory.registry import PlannerEntry

    errors = {
        "time_limit": TimeLimitError("ran out while thinking; raise planner.time_limit_s"),
        "solver": SolverError("osqp", "primal infeasible"),
        "infeasible": InfeasibleError("target", "no way through"),
    }

    def stuck(problem: Problem, options: PlanOptions):
        raise errors[raised]

    load_planners()
    monkeypatch.setitem(PLANNERS, "stuck", PlannerEntry("stuck", stuck, 99, "raises"))
    result = plan_trajectory(problems.head_on_swap(), "stuck")
    assert result.status is status
    assert result.solver.method == "stuck"
    assert result.reason == str(errors[raised])
    if raised == "solver":
        assert result.solver.solver_status == "primal infeasible"


def test_lanes_certifies_tunnel() -> None:
    """The corridor: lanes route every robot through the gap in single file."""
    plan = check_ok(problems.tunnel(5), "lanes")
    assert plan.makespan > 0


def test_lanes_certifies_polygon_to_line() -> None:
    """Straight lines cannot do it (two lines pass each other's start and goal closer than 2R);
    lanes bend them slightly and order the robots."""
    from bench.cases import polygon_to_line

    problem = polygon_to_line(25)
    assert plan_trajectory(problem, "timing").status is not Status.OK
    plan = check_ok(problem, "lanes")
    assert plan.path_lengths.sum() >= np.linalg.norm(problem.goals - problem.starts, axis=1).sum()


def test_auto_picks_lanes_before_scp_for_polygon_to_line() -> None:
    from bench.cases import polygon_to_line

    problem = polygon_to_line(25)
    result = plan_trajectory(problem, "auto", PlanOptions(time_limit_s=30.0))
    assert result.status is Status.OK, result.reason
    assert result.solver.method == "lanes"
    assert result.plan is not None
    independent_check(problem, result.plan)


def test_timing_detects_swapping_pairs_at_once() -> None:
    result = plan_trajectory(problems.antipodal(8), "timing")
    assert result.status is Status.NOT_CERTIFIED
    assert result.reason and "swap places" in result.reason


def test_lanes_order_lets_a_robot_on_another_line_leave_first() -> None:
    from planner.trajectory.lanes import priority_order

    # Robot 1 starts on robot 0's line: it must leave first.
    problem = Problem.build([[0.0, 0.0], [1.0, 0.0]], [[3.0, 0.0], [4.0, 0.0]], problems.ROBOT)
    assert priority_order(problem, 0.2) == [1, 0]
    check_ok(problem, "lanes")


def test_refine_shortens_a_lanes_plan_through_a_tunnel_and_keeps_it_certified():

    from planner.trajectory.refine import resample

    problem = problems.tunnel(5)
    first = plan_trajectory(problem, "lanes", PlanOptions(time_limit_s=30.0))
    refined = plan_trajectory(problem, "lanes", PlanOptions(time_limit_s=30.0, refine=True))
    assert first.status is Status.OK and refined.status is Status.OK
    assert refined.solver.method == "lanes+scp"
    assert refined.plan.makespan < 0.9 * first.plan.makespan
    assert refined.certificate.ok
    independent_check(problem, refined.plan)
    # the warm start is the plan itself, resampled on a uniform grid
    x0 = resample(first.plan, 8)
    np.testing.assert_allclose(x0[0], problem.starts)
    np.testing.assert_allclose(x0[-1], problem.goals)


def test_refine_never_makes_a_plan_worse():

    problem = problems.head_on_swap()
    first = plan_trajectory(problem, "auto", PlanOptions(time_limit_s=20.0))
    refined = plan_trajectory(problem, "auto", PlanOptions(time_limit_s=20.0, refine=True))
    assert refined.status is Status.OK
    assert refined.plan.makespan <= first.plan.makespan + 1e-9


def test_retime_shortens_a_slow_plan_within_the_limits_and_keeps_its_waypoints():
    from planner.trajectory.retime import retime

    problem = Problem.build(
        [[0.0, 0.0], [1.0, 0.0]], [[0.0, 3.0], [1.0, 3.0]], problems.ROBOT
    )  # two robots side by side: straight lines certify
    fast = plan_trajectory(problem, "straight")
    assert fast.status is Status.OK
    slow = Plan(fast.plan.times * 3.0, fast.plan.positions)  # three times slower: lots of slack
    out = retime(slow, problem.robot)
    np.testing.assert_array_equal(out.positions, slow.positions)
    cert = certify(problem, out)
    assert cert.ok, cert.violations
    assert out.makespan < 0.5 * slow.makespan
    # the straight plan is already time-optimal for its profile: retiming cannot beat it by much
    assert out.makespan >= 0.95 * fast.plan.makespan


def test_auto_runs_the_infeasibility_grid_once_for_all_its_planners(monkeypatch):
    from planner.trajectory import _checks

    calls = []
    original = _checks.unreachable_goal_reason
    monkeypatch.setattr(
        _checks, "unreachable_goal_reason", lambda p: calls.append(p) or original(p)
    )
    problem = problems.closed_room()  # door narrower than 2R: every planner pre-checks it
    result = plan_trajectory(problem, "auto", PlanOptions(time_limit_s=20.0))
    assert result.status is Status.INFEASIBLE
    assert len(result.solver.attempts) >= 3
    assert len(calls) == 1


def parallel_problem() -> Problem:
    """Two robots side by side translating: straight, lanes and timing all certify it."""
    return Problem.build([[0.0, 0.0], [0.0, 1.0]], [[2.0, 0.0], [2.0, 1.0]], problems.ROBOT)


def test_auto_tries_the_next_planner_when_the_acceptance_check_rejects_a_plan() -> None:
    from planner.trajectory.options import Verdict

    seen: list[tuple[Plan, float | None]] = []

    def reject_first(problem: Problem, plan: Plan, deadline: float | None) -> Verdict:
        seen.append((plan, deadline))
        if len(seen) == 1:
            return Verdict("the fake check rejects the first plan", report={"call": 1})
        return Verdict(report={"call": len(seen)})

    options = PlanOptions(time_limit_s=10.0, accept=reject_first).with_deadline()
    result = plan_trajectory(parallel_problem(), "auto", options)
    assert result.status is Status.OK
    attempts = result.solver.attempts
    assert attempts[0] == ("straight", "not_validated")
    assert attempts[1] == (result.solver.method, "ok") and result.solver.method != "straight"
    assert len(seen) == 2  # every certified candidate checked once, the winner included
    assert seen[-1][0] is result.plan and seen[-1][1] == options.deadline
    assert result.verdict is not None and result.verdict.accepted
    assert result.verdict.report == {"call": 2}
    independent_check(parallel_problem(), result.plan)


def test_auto_takes_a_second_opinion_on_a_long_optimised_plan(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """An optimising planner's certified plan over 1.3 times the lower bound waits for the next
    optimising planner's; the shorter is checked first, the longer is the fallback."""
    from planner.problem import PlanResult, SolverInfo
    from planner.trajectory import auto
    from planner.trajectory.options import Verdict
    from planner.trajectory.registry import PlannerEntry

    problem = parallel_problem()
    fast = plan_trajectory(problem, "straight").plan
    assert fast is not None
    slow = Plan(fast.times * 2.0, fast.positions)  # certified too, and long

    def entry(name: str, plan: Plan, rank: int) -> PlannerEntry:
        return PlannerEntry(
            name, lambda p, o: PlanResult(Status.OK, plan, SolverInfo(name)), rank, name
        )

    monkeypatch.setattr(
        auto, "PLANNERS", {"scp": entry("scp", slow, 1), "nlp": entry("nlp", fast, 2)}
    )
    monkeypatch.setattr(auto, "available_methods", lambda: ["scp", "nlp"])
    seen: list[float] = []

    def accept_all(problem: Problem, plan: Plan, deadline: float | None) -> Verdict:
        seen.append(plan.makespan)
        return Verdict()

    result = plan_trajectory(problem, "auto", PlanOptions(accept=accept_all))
    assert result.status is Status.OK and result.plan is fast
    assert result.solver.attempts == (("scp", "longer"), ("nlp", "ok"))
    assert seen == [fast.makespan]

    def reject_fast(problem: Problem, plan: Plan, deadline: float | None) -> Verdict:
        seen.append(plan.makespan)
        return Verdict("too fast") if plan.makespan == fast.makespan else Verdict()

    seen.clear()
    result = plan_trajectory(problem, "auto", PlanOptions(accept=reject_fast))
    assert result.status is Status.OK and result.plan is slow
    assert result.solver.attempts == (("scp", "ok"), ("nlp", "not_validated"))
    assert seen == [fast.makespan, slow.makespan]


def test_a_named_planner_whose_plan_the_check_rejects_is_not_validated() -> None:
    from planner.trajectory.options import Verdict

    def reject(problem: Problem, plan: Plan, deadline: float | None) -> Verdict:
        return Verdict("robots would wobble", report="details")

    result = plan_trajectory(parallel_problem(), "straight", PlanOptions(accept=reject))
    assert result.status is Status.NOT_VALIDATED
    assert result.reason == "robots would wobble"
    assert result.certificate is not None and result.certificate.ok  # certified, not accepted
    assert result.plan is not None and result.verdict.report == "details"


def test_auto_keeps_the_certified_plan_when_every_plan_is_rejected() -> None:
    from planner.trajectory.options import Verdict

    def reject(problem: Problem, plan: Plan, deadline: float | None) -> Verdict:
        return Verdict("never good enough")

    result = plan_trajectory(parallel_problem(), "auto", PlanOptions(accept=reject))
    assert result.status is Status.NOT_VALIDATED
    assert result.solver.method == "straight" and result.plan is not None
    assert all(outcome != "ok" for _, outcome in result.solver.attempts)
    assert result.reason and "never good enough" in result.reason


def test_an_acceptance_check_out_of_time_is_time_limit() -> None:
    from planner.errors import TimeLimitError
    from planner.trajectory.options import Verdict

    def slow(problem: Problem, plan: Plan, deadline: float | None) -> Verdict:
        return Verdict("ran out", status=Status.TIME_LIMIT)

    def raises(problem: Problem, plan: Plan, deadline: float | None) -> Verdict:
        raise TimeLimitError("the check ran out")

    for check in (slow, raises):
        result = plan_trajectory(parallel_problem(), "straight", PlanOptions(accept=check))
        assert result.status is Status.TIME_LIMIT, check.__name__


def test_a_refined_plan_the_check_rejects_leaves_the_first_plan() -> None:
    from planner.trajectory.options import Verdict

    first: list[Plan] = []

    def only_the_first(problem: Problem, plan: Plan, deadline: float | None) -> Verdict | None:
        if not first:
            first.append(plan)
        return None if plan is first[0] else Verdict("refined plans are not welcome")

    problem = pattern_problem()
    options = PlanOptions(time_limit_s=10.0, refine=True, accept=only_the_first)
    result = plan_trajectory(problem, "formation", options)
    assert result.status is Status.OK
    assert result.plan is first[0] and result.solver.method == "formation"
    assert result.solver.attempts[-1] == ("retime", "not_validated")
