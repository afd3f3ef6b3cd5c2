"""``planner.time_limit_s`` bounds the whole answer: goals, planners, IPOPT, the certificate and
the integrator all watch one deadline (issue 11, item 4).

The two end-to-end tests measure wall-clock time because that is the contract under test (an
answer within the limit plus one second); nothing here asserts how fast a stage is.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest

from bench.deadline_bench import star_request
from planner.certificate import certify
from planner.errors import TimeLimitError
from planner.problem import Plan, Problem, Status
from planner.trajectory import PlanOptions, load_planners, plan_trajectory
from tests import problems

#: Wall-clock slack allowed past ``time_limit_s``: stages check the deadline between steps, and
#: on a loaded 2-core machine a step can take a while (the service adds its own grace, 5 s).
GRACE_S = 2.0


def _warm() -> None:
    """Import the planners and the simulator first, so the timed call measures the answer."""
    import sim.integrator  # noqa: F401

    load_planners()


def _timed_plan(data: dict[str, Any]) -> tuple[Any, float]:
    from api.contract.convert import parse_request
    from api.pipeline.run import plan

    request = parse_request(data)
    _warm()
    started = time.monotonic()
    out = plan(request)
    return out, time.monotonic() - started


def _antipodal_points(n: int, radius: float) -> list[list[float]]:
    ang = 2 * np.pi * np.arange(n) / n
    return (radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)).tolist()


def test_two_hundred_robots_polygon_to_line_answer_within_the_limit() -> None:
    limit = 2.0
    data = {
        "start": {"polygon": {"n": 200, "radius": 10.0}},
        "target": {"mobius": {"map": "circle_to_line", "variant": "exact"}},
        "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
        "planner": {"time_limit_s": limit},
    }
    out, elapsed = _timed_plan(data)
    assert out.status in ("ok", "time_limit"), out.reason
    assert elapsed <= limit + GRACE_S, f"answered after {elapsed:.2f} s"


def test_nlp_answers_within_the_limit() -> None:
    limit = 2.0
    start = _antipodal_points(6, 1.0)
    data = {
        "start": {"points": start},
        "target": {"points": [[-x, -y] for x, y in start]},
        "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
        "planner": {"method": "nlp", "assignment": "keep", "time_limit_s": limit},
    }
    out, elapsed = _timed_plan(data)
    assert out.status in ("ok", "time_limit"), out.reason
    assert elapsed <= limit + GRACE_S, f"answered after {elapsed:.2f} s"


def test_nlp_with_little_time_is_time_limit_not_late() -> None:
    # Thirty robots swapping: building the NLP alone takes a good part of a second.
    problem = problems.antipodal(30)
    options = PlanOptions(time_limit_s=0.3)
    result = plan_trajectory(problem, "nlp", options)
    assert result.status in (Status.OK, Status.TIME_LIMIT)
    if result.status is Status.TIME_LIMIT:
        assert result.plan is None and result.reason and "time limit" in result.reason


def _straight_plan(problem: Problem) -> Plan:
    from planner.trajectory._common import single_segment

    return single_segment(problem)


def test_certify_past_its_deadline_raises() -> None:
    problem = problems.head_on_swap()
    plan = _straight_plan(problem)
    certify(problem, plan, deadline=time.monotonic() + 60.0)  # in time: an answer
    with pytest.raises(TimeLimitError, match="certifying"):
        certify(problem, plan, deadline=time.monotonic() - 1.0)


def test_a_certificate_that_runs_out_of_time_is_a_time_limit_result(monkeypatch) -> None:
    import planner.trajectory.auto as auto

    def late(problem: Problem, plan: Plan, deadline: float | None = None) -> Any:
        raise TimeLimitError("the time limit ran out while certifying the plan (separation)")

    monkeypatch.setattr(auto, "certify", late)
    problem = problems.crossing_pair()
    result = plan_trajectory(problem, "straight", PlanOptions(time_limit_s=5.0))
    assert result.status is Status.TIME_LIMIT
    assert result.plan is None  # a plan whose check did not finish is never returned as ok
    assert result.reason and "certifying" in result.reason


def test_the_integrator_past_its_deadline_is_not_ok() -> None:
    from sim.integrator import simulate_plan

    problem = Problem.build([[0.0, 0.0], [0.0, 1.0]], [[2.0, 0.0], [2.0, 1.0]], problems.ROBOT)
    plan = _straight_plan(problem)
    assert simulate_plan(problem, plan, deadline=time.monotonic() + 60.0).ok
    report = simulate_plan(problem, plan, deadline=time.monotonic() - 1.0)
    assert not report.ok and report.timed_out and not report.arrived
    assert any("time limit ran out" in v for v in report.violations)
    assert report.to_dict()["timed_out"] is True


def test_an_integrator_out_of_time_answers_time_limit_not_not_validated(monkeypatch) -> None:
    import api.pipeline.run as run
    from api.contract.convert import parse_request

    real = run.integrator_check

    def expired(problem: Problem, plan: Plan, deadline: float | None) -> Any:
        return real(problem, plan, time.monotonic() - 1.0)

    monkeypatch.setattr(run, "integrator_check", expired)
    data = {
        "start": {"points": [[0, 0], [0, 1]]},
        "target": {"points": [[2, 0], [2, 1]]},
        "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
        "planner": {"method": "straight", "time_limit_s": 5.0, "smoothness": "linear"},
    }
    out = run.plan(parse_request(data))
    assert out.status == "time_limit", out.reason
    assert out.validation is not None and out.validation.timed_out is True


# --- one deadline for the whole request (issue 22 item 2, issue 19) ------------------------------


def test_twenty_big_obstacles_with_a_tenth_of_a_second_answer_in_time(tmp_path: Any) -> None:
    # Issue 22: 20 stars of 1,000 vertices with a 0.1 s limit took 6.3 s in `formation plan`,
    # the obstacles prepared before the deadline started. Timed here as the CLI runs it, from
    # reading the file to the written answer (the interpreter's own start-up aside).
    import json

    from api.cli.main import main

    _warm()
    small = tmp_path / "small.json"
    small.write_text(json.dumps(star_request(1, 5.0)))
    assert main(["plan", str(small), "--out", str(tmp_path / "small-plan.json"), "-q"]) == 0
    req = tmp_path / "stars.json"
    req.write_text(json.dumps(star_request(20, 0.1)))
    out = tmp_path / "plan.json"
    started = time.monotonic()
    code = main(["plan", str(req), "--out", str(out), "-q"])
    elapsed = time.monotonic() - started
    answer = json.loads(out.read_text())
    assert answer["status"] in ("ok", "time_limit"), answer["reason"]
    assert (code == 0) is (answer["status"] == "ok")
    assert elapsed <= 0.1 + GRACE_S, f"answered after {elapsed:.2f} s"


def test_a_deadline_made_at_arrival_covers_reading_the_obstacles() -> None:
    from api.contract.convert import parse_request
    from api.pipeline.deadline import Deadline
    from api.pipeline.run import plan

    request = parse_request(star_request(3, 0.5))
    arrived = time.monotonic() - 1.0  # the request arrived a second ago: its 0.5 s are gone
    out = plan(request, Deadline.since(arrived, request.planner.time_limit_s))
    assert out.status == "time_limit"
    assert out.reason and "reading obstacles[0]" in out.reason


def test_the_time_a_server_spent_on_a_request_counts_against_it() -> None:
    import json

    from api.contract.convert import parse_request
    from api.pipeline.run import plan_json

    request = parse_request(star_request(1, 10.0))
    # Reading and checking it took the whole 10 s already: nothing is planned.
    answer = json.loads(plan_json((request, time.time(), 11.0)))
    assert answer["status"] == "time_limit"
    fresh = json.loads(plan_json((request, time.time(), 0.0)))
    assert fresh["status"] == "ok", fresh["reason"]


def test_an_answer_past_its_deadline_is_not_encoded() -> None:
    from api.contract.convert import parse_request
    from api.pipeline.deadline import Deadline
    from api.pipeline.run import encoded_within, plan

    request = parse_request(star_request(1, 5.0))
    ok = plan(request)
    assert ok.status == "ok"
    assert encoded_within(ok, Deadline.start(5.0)) is ok
    late = encoded_within(ok, Deadline(time.monotonic() - 0.1, 5.0))
    assert late.status == "time_limit" and late.reason and "encoded" in late.reason


def test_the_parsed_request_is_never_changed_by_the_services_limits() -> None:
    from api.contract.convert import parse_request
    from api.service.settings import Settings, enforce_limits

    request = parse_request({k: v for k, v in star_request(0, 1.0).items() if k != "planner"})
    default = request.planner.time_limit_s
    clamped = enforce_limits(request, Settings(max_time_limit_s=3.0))
    assert clamped.planner.time_limit_s == min(default, 3.0)
    assert request.planner.time_limit_s == default  # issue 19: it used to be clamped in place


def test_a_big_body_over_http_answers_within_its_limit_and_the_grace() -> None:
    # Issue 22: a 2.6 MB body of obstacles with a 1 s limit answered after 40.7 s; the README
    # promises the limit plus FORMATION_REQUEST_GRACE_S (5 s).
    import json

    import httpx

    from tests.servers import running_server

    body = json.dumps(star_request(114, 1.0))
    assert len(body) > 2_500_000
    with running_server() as url:
        started = time.monotonic()
        resp = httpx.post(
            f"{url}/transform",
            content=body,
            headers={"content-type": "application/json"},
            timeout=120,
        )
        elapsed = time.monotonic() - started
    assert resp.status_code == 200, resp.text[:300]
    assert resp.json()["status"] in ("ok", "time_limit")
    assert elapsed <= 1.0 + 5.0, f"answered after {elapsed:.2f} s"


def test_method_ones_rotation_search_watches_the_deadline() -> None:
    # Issue 22 item 4: method 1 at n = 300 with 1 s took 1.45 s, the deadline looked at only
    # between whole rotation searches (about 0.7 s each at n = 300).
    from planner.formation import Formation
    from planner.macroscopic import deflation_offset

    formation = Formation(n=300, radius=20.0)
    with pytest.raises(TimeLimitError, match="rotation for 300 robots"):
        deflation_offset(formation, (30.0, 0.0), 0.1, deadline=time.monotonic() - 1.0)
    small = Formation(n=6, radius=1.0)
    alpha, d = deflation_offset(small, (1.5, 0.0), 0.1, deadline=time.monotonic() + 60.0)
    assert d > 0.0
