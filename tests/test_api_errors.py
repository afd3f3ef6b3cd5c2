"""The service's answers to invalid, oversized and infeasible requests, through FastAPI's
TestClient with the lifespan running (so the planning pool is real). Only a server bug is a 500."""

from __future__ import annotations

import copy
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from api.service.app import create_app
from api.service.deps import get_pool
from api.service.settings import Settings, current_settings
from tests.requests import INVALID, POLYGON_TO_LINE, polygon, request

PROBLEM = "application/problem+json"
SETTINGS = Settings(pool_size=2, max_robots=1000, max_time_limit_s=60, max_body_bytes=1 << 20)


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    with TestClient(create_app(SETTINGS)) as c:
        yield c


def assert_problem(response: Any, status: int | tuple[int, ...], field: str) -> dict[str, Any]:
    statuses = status if isinstance(status, tuple) else (status,)
    assert response.status_code in statuses, response.text
    assert response.headers["content-type"].startswith(PROBLEM)
    body = response.json()
    assert set(body) >= {"type", "title", "status", "detail", "errors"}
    assert body["status"] == response.status_code
    fields = [e["field"] for e in body["errors"]]
    assert field in fields, (field, body)
    assert field in body["detail"]
    return body


@pytest.mark.parametrize(("req", "field"), INVALID, ids=[f for _, f in INVALID])
def test_invalid_request_names_the_field(client: TestClient, req: dict, field: str) -> None:
    assert_problem(client.post("/transform", json=req), (413, 422), field)


def post_raw(client: TestClient, body: bytes, path: str = "/transform") -> Any:
    return client.post(path, content=body, headers={"content-type": "application/json"})


def test_nan_in_a_raw_body(client: TestClient) -> None:
    body = b'{"start": {"points": [[0, 0], [NaN, 0]]}, "target": {"points": [[0, 2], [1, 2]]}}'
    assert_problem(post_raw(client, body), 422, "start.points[1][0]")


def test_infinity_in_robot_limits(client: TestClient) -> None:
    body = (
        b'{"start": {"polygon": {"n": 6, "radius": 1}}, "target": {"mobius": {}},'
        b' "robot": {"radius": 0.1, "max_speed": Infinity}}'
    )
    assert_problem(post_raw(client, body), 422, "robot.max_speed")


def test_malformed_json_is_400(client: TestClient) -> None:
    body = assert_problem(post_raw(client, b'{"start": {"points": [[0, 0],'), 400, "body")
    assert "not valid JSON" in body["detail"]  # the one decoder of every way in


def test_wrong_shape(client: TestClient) -> None:
    req = request({"points": [[0, 0, 1, 2], [1, 0]]}, {"points": [[0, 2], [1, 2]]})
    assert_problem(client.post("/transform", json=req), 422, "start.points[0]")
    # [x, y, z] is a point (contract 1.3), but one request has one dimension.
    req = request({"points": [[0, 0, 1], [1, 0]]}, {"points": [[0, 2], [1, 2]]})
    assert_problem(client.post("/transform", json=req), 422, "start.points[1]")


def test_wrong_body_type(client: TestClient) -> None:
    assert_problem(client.post("/transform", json=[1, 2, 3]), 422, "body")


def test_too_many_robots_names_the_limit(client: TestClient) -> None:
    req = request(polygon(1001, 100.0), {"mobius": {}})
    body = assert_problem(client.post("/transform", json=req), 413, "start.polygon.n")
    assert "1000" in body["detail"] and "FORMATION_MAX_ROBOTS" in body["detail"]


def test_too_many_target_points(client: TestClient) -> None:
    pts = [[float(i), 0.0] for i in range(1001)]
    req = request({"points": pts}, {"points": [[x, 5.0] for x, _ in pts]})
    body = assert_problem(client.post("/transform", json=req), 413, "start.points")
    assert "1000" in body["detail"]


def test_time_limit_too_long(client: TestClient) -> None:
    req = {**POLYGON_TO_LINE, "planner": {"time_limit_s": 61}}
    body = assert_problem(client.post("/transform", json=req), 413, "planner.time_limit_s")
    assert "60" in body["detail"]


def test_body_too_large_by_content_length(client: TestClient) -> None:
    body = assert_problem(post_raw(client, b" " * (SETTINGS.max_body_bytes + 1)), 413, "body")
    assert str(SETTINGS.max_body_bytes) in body["detail"]


def test_body_too_large_when_chunked(client: TestClient) -> None:
    def chunks() -> Iterator[bytes]:
        for _ in range(3):
            yield b" " * (SETTINGS.max_body_bytes // 2)

    response = client.post(
        "/transform", content=chunks(), headers={"content-type": "application/json"}
    )
    assert "content-length" not in response.request.headers
    assert_problem(response, 413, "body")


def test_singular_mobius_map(client: TestClient) -> None:
    coefficients = {"a": [1, 0], "b": [1, 0], "c": [1, 0], "d": [1, 0]}
    req = request(polygon(6), {"mobius": {"map": "custom", "coefficients": coefficients}})
    assert_problem(client.post("/transform", json=req), 422, "target.mobius.coefficients")


def test_robot_on_the_pole(client: TestClient) -> None:
    # n=2, r=1, orientation 0 puts robot 1 at z = -1, the pole of w = z / (z + 1).
    coefficients = {"a": [1, 0], "b": [0, 0], "c": [1, 0], "d": [1, 0]}
    req = request(polygon(2), {"mobius": {"map": "custom", "coefficients": coefficients}})
    body = assert_problem(client.post("/transform", json=req), 422, "start[1]")
    assert "pole" in body["detail"]


def test_goals_closer_than_2r(client: TestClient) -> None:
    req = request({"points": [[0, 0], [1, 0]]}, {"points": [[0, 2], [0.15, 2]]})
    body = assert_problem(client.post("/transform", json=req), 422, "target")
    assert "2R" in body["detail"]


def test_radius_not_positive(client: TestClient) -> None:
    req = {**POLYGON_TO_LINE, "robot": {"radius": -0.1}}
    assert_problem(client.post("/transform", json=req), 422, "robot.radius")


def test_unknown_field(client: TestClient) -> None:
    req = copy.deepcopy(POLYGON_TO_LINE)
    req["planner"]["colour"] = "red"
    assert_problem(client.post("/transform", json=req), 422, "planner.colour")


def test_goals_inside_an_obstacle_is_a_status(client: TestClient) -> None:
    req = request({"points": [[0, 0], [1, 0]]}, {"points": [[0, 2], [1, 2]]})
    req["obstacles"] = [{"polygon": [[-1, 1.5], [2, 1.5], [2, 3], [-1, 3]]}]
    response = client.post("/transform", json=req)
    assert response.status_code == 200
    plan = response.json()
    assert plan["status"] != "ok" and plan["reason"]
    assert "obstacle" in plan["reason"]


def test_corridor_narrower_than_2r_is_a_status(client: TestClient) -> None:
    # A gap of 0.15 m between two walls; the robots (2R = 0.2 m) must pass it.
    walls = [
        {"polygon": [[-0.5, 0.075], [0.5, 0.075], [0.5, 5], [-0.5, 5]]},
        {"polygon": [[-0.5, -5], [0.5, -5], [0.5, -0.075], [-0.5, -0.075]]},
    ]
    req = request(
        {"points": [[-1.5, 0], [-1.5, 0.3]]}, {"points": [[1.5, 0], [1.5, 0.3]]}, time_limit_s=5
    )
    req["obstacles"] = walls
    response = client.post("/transform", json=req)
    assert response.status_code == 200
    plan = response.json()
    assert plan["status"] != "ok" and plan["reason"]


def test_time_limit_answers_a_status(client: TestClient) -> None:
    app = client.app
    app.dependency_overrides[current_settings] = lambda: SETTINGS.model_copy(
        update={"request_grace_s": 0.0}
    )
    try:
        # Large enough that goals, planning and checks cannot all fit in a millisecond.
        big = request(polygon(200, 20.0), {"mobius": {"map": "circle_to_line"}})
        response = client.post("/transform", json={**big, "planner": {"time_limit_s": 0.001}})
    finally:
        app.dependency_overrides[current_settings] = lambda: SETTINGS
    assert response.status_code == 200
    plan = response.json()
    # Either the planner noticed its own deadline or the service stopped waiting for it.
    assert plan["status"] == "time_limit"
    assert plan["reason"]


def test_a_server_bug_is_a_500_with_a_logged_error_id(caplog: pytest.LogCaptureFixture) -> None:
    class Exploding:
        size = 1

        async def run(self, *args: Any) -> Any:
            raise RuntimeError("boom")

    app = create_app(SETTINGS)
    app.dependency_overrides[get_pool] = lambda: Exploding()
    # raise_server_exceptions stays on: the bug must be answered, never re-raised to the server.
    plain = TestClient(app)  # no lifespan: no pool needed
    with caplog.at_level("ERROR"):
        response = plain.post("/transform", json=POLYGON_TO_LINE)
    assert response.status_code == 500
    assert response.headers["content-type"].startswith(PROBLEM)
    body = response.json()
    assert body["error_id"] in body["detail"]
    assert "boom" not in body["detail"]  # the client is not shown the internals...
    logged = [r for r in caplog.records if body["error_id"] in r.getMessage()]
    assert logged and logged[0].exc_info is not None  # ...the log has them, under the same id


def test_unknown_path_and_method_are_problems(client: TestClient) -> None:
    assert client.get("/nowhere").headers["content-type"].startswith(PROBLEM)
    response = client.get("/transform")
    assert response.status_code == 405
    assert response.headers["content-type"].startswith(PROBLEM)


# --- /formations, /validate, /healthz, /version --------------------------------------------


def test_formations_positions_and_secondary(client: TestClient) -> None:
    response = client.post("/formations", json={"n": 4, "radius": 2.0, "centroid": [1, 1]})
    assert response.status_code == 200
    body = response.json()
    assert body["n"] == 4
    assert body["positions"][0] == pytest.approx([3.0, 1.0])
    assert body["secondary"]["shaping_radii"] == [2.0, 2.0]
    assert len(body["secondary"]["neighbour_distances"]) == 4


@pytest.mark.parametrize(
    ("params", "status", "field"),
    [
        ({"n": 4, "radius": 0.0}, 422, "radius"),
        ({"n": 1, "radius": 1.0}, 422, "n"),
        ({"n": 1001, "radius": 1.0}, 413, "n"),
        ({"n": 4, "radius": 1.0, "shape": "star"}, 422, "shape"),
        ({"n": 4, "radius": 1.0, "centroid": [0]}, 422, "centroid"),
    ],
)
def test_formations_errors(client: TestClient, params: dict, status: int, field: str) -> None:
    assert_problem(client.post("/formations", json=params), status, field)


def test_validate_a_served_plan(client: TestClient) -> None:
    plan = client.post("/transform", json=POLYGON_TO_LINE).json()
    assert plan["status"] == "ok"
    body = {
        "request": POLYGON_TO_LINE,
        "plan": {k: plan[k] for k in ("times", "waypoints", "goals")},
    }
    response = client.post("/validate", json=body)
    assert response.status_code == 200, response.text
    report = response.json()
    assert report["ok"] is True and report["violations"] == []
    assert report["certificate"]["ok"] is True


def test_validate_reports_a_collision(client: TestClient) -> None:
    # Two robots swap places along one line: they meet in the middle.
    req = request({"points": [[0, 0], [1, 0]]}, {"points": [[1, 0], [0, 0]]}, assignment="keep")
    plan = {
        "times": [0.0, 2.0],
        "waypoints": [[[0, 0], [1, 0]], [[1, 0], [0, 0]]],
        "goals": [[1, 0], [0, 0]],
    }
    response = client.post("/validate", json={"request": req, "plan": plan})
    assert response.status_code == 200, response.text
    report = response.json()
    assert report["certificate"]["ok"] is False
    assert report["certificate"]["violations"]


@pytest.mark.parametrize(
    ("plan", "field"),
    [
        (
            {"times": [0, 1], "waypoints": [[[0, 0], [1, 0]], [[0, 1], [1, 1], [2, 1]]]},
            "plan.waypoints",
        ),
        ({"times": [0, 1], "waypoints": [[[0, 0]], [[0, 1]]]}, "plan.waypoints[0]"),
        ({"times": [0, 1, 2], "waypoints": [[[0, 0], [1, 0]], [[0, 2], [1, 2]]]}, "plan"),
        ({"times": [1, 0], "waypoints": [[[0, 0], [1, 0]], [[0, 2], [1, 2]]]}, "plan.times"),
        (
            {
                "times": [0, 1],
                "waypoints": [[[0, 0], [1, 0], [2, 0]], [[0, 2], [1, 2], [2, 2]]],
            },
            "plan.waypoints",
        ),
        (
            {
                "times": [0, 1],
                "waypoints": [[[0, 0], [1, 0]], [[0, 2], [0.05, 2]]],
                "goals": [[0, 2], [0.05, 2]],
            },
            "plan.goals",
        ),
    ],
)
def test_validate_errors(client: TestClient, plan: dict, field: str) -> None:
    req = request({"points": [[0, 0], [1, 0]]}, {"points": [[0, 2], [1, 2]]})
    assert_problem(client.post("/validate", json={"request": req, "plan": plan}), 422, field)


def test_validate_names_fields_inside_the_request(client: TestClient) -> None:
    req = {**POLYGON_TO_LINE, "robot": {"radius": 0}}
    plan = {"times": [0, 1], "waypoints": [[[0, 0], [1, 0]], [[0, 2], [1, 2]]]}
    response = client.post("/validate", json={"request": req, "plan": plan})
    assert_problem(response, 422, "request.robot.radius")


def test_healthz_and_version(client: TestClient) -> None:
    assert client.get("/healthz").json() == {"status": "ok", "pool_size": 2}
    version = client.get("/version").json()
    committed = json.loads((Path(__file__).parents[1] / "openapi" / "openapi.json").read_text())
    assert version["contract_version"] == committed["info"]["version"]
    assert "straight" in version["planners"]
    assert version["version"]


JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-10, 10) | st.floats(-1e3, 1e3) | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)
KEYS = st.sampled_from(["start", "target", "robot", "obstacles", "planner", "points", "polygon"])


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(body=st.dictionaries(KEYS, JSON, max_size=4) | JSON)
def test_no_input_answers_500(client: TestClient, body: Any) -> None:
    for path in ("/transform", "/formations", "/validate"):
        response = client.post(path, json=body)
        assert response.status_code < 500, response.text
        if response.status_code >= 400:
            assert response.headers["content-type"].startswith(PROBLEM)
            assert response.json()["errors"]


# --- Regressions found by fuzzing the served contract (schemathesis) ---------------------------


@pytest.mark.parametrize(
    "params",
    [
        {"n": 4, "radius": 1e5, "elongation": 1e-300},  # r/e overflows: positions at 1e305 m
        {"n": 4, "radius": 1.0, "elongation": 1e-320},  # r/e = inf
        {"n": 2, "radius": 5e-324},  # neighbour distances of subnormal positions
    ],
)
def test_formations_that_overflow_are_422_not_null_numbers(
    client: TestClient, params: dict
) -> None:
    # Was a 200 whose positions/shaping_radii/neighbour_distances held null (not numbers).
    response = client.post("/formations", json=params)
    if response.status_code == 200:
        body = response.json()
        numbers = [*body["secondary"]["shaping_radii"], *body["secondary"]["neighbour_distances"]]
        numbers += [x for p in body["positions"] for x in p] + [body["secondary"]["axis_ratio"]]
        assert all(isinstance(x, float | int) for x in numbers), body
    else:
        assert_problem(response, 422, "elongation")


def test_polygon_that_overflows_names_the_field(client: TestClient) -> None:
    bad = polygon(6, 1e5, elongation=1e-300)
    req = request(bad, {"mobius": {}}, time_limit_s=5)
    assert_problem(client.post("/transform", json=req), 422, "start.polygon.elongation")
    req = request(polygon(6), bad, time_limit_s=5)
    assert_problem(client.post("/transform", json=req), 422, "target.polygon.elongation")


def test_robot_limits_whose_travel_time_overflows(client: TestClient) -> None:
    # Was a 422 "unprocessable" WorkerError (ValueError: cannot convert float NaN to integer in
    # the lanes planner), i.e. a masked 500: the travel times overflow to inf.
    starts = [[0.0, 0.0], [1.0, 0.0]]
    goals = [[1e6 - 1, 1e6], [1e6, 1e6]]
    req = request({"points": starts}, {"points": goals}, time_limit_s=5)
    req["robot"] = {"radius": 0.1, "max_speed": 5e-324, "max_accel": 5e-324}
    body = assert_problem(client.post("/transform", json=req), 422, "robot.max_speed")
    assert "unprocessable" not in body["type"]
    # /validate: the plan's goals (its last row) are far although the request's target is near.
    near = request({"points": starts}, {"points": [[0.0, 1.0], [1.0, 1.0]]}, time_limit_s=5)
    near["robot"] = {"radius": 0.1, "max_speed": 1e-308, "max_accel": 1e-308}  # 1 m: 1e308 s
    plan = {"times": [0.0, 1.0], "waypoints": [starts, goals]}
    response = client.post("/validate", json={"request": near, "plan": plan})
    assert_problem(response, 422, "request.robot.max_speed")


def test_a_call_queued_behind_a_stuck_one_is_answered() -> None:
    # Was a 503 "A planning process died" (or a cancelled call) for an innocent request queued
    # behind calls stuck past their limit, when the pool was replaced under it.
    import asyncio
    import time

    from planner.errors import TimeLimitError

    with TestClient(create_app(Settings(pool_size=1, max_time_limit_s=60))) as client:
        pool = client.app.state.pool  # type: ignore[attr-defined]
        assert client.portal is not None
        assert client.portal.call(pool.run, abs, -1, 60.0, 60.0)[0] == 1  # the worker is up

        async def stuck_then_innocent() -> list[Any]:
            stuck = asyncio.ensure_future(pool.run(time.sleep, 3.0, 0.5, 60.0))
            await asyncio.sleep(0.05)
            innocent = asyncio.ensure_future(pool.run(abs, -3, 30.0, 60.0))
            return await asyncio.gather(stuck, innocent, return_exceptions=True)

        stuck, innocent = client.portal.call(stuck_then_innocent)
        assert isinstance(stuck, TimeLimitError)
        assert innocent[0] == 3, repr(innocent)
        assert client.portal.call(pool.run, abs, -4, 30.0, 60.0)[0] == 4


def test_robot_radius_whose_square_underflows(client: TestClient) -> None:
    # Was a 422 "unprocessable" WorkerError (ZeroDivisionError in the SCP subproblem, 1/R**2).
    req = request(polygon(12, 300.0), {"macroscopic": {"shaping_radii": [1e5, 0]}})
    req["planner"] = {"time_limit_s": 0.5, "method": "scp"}
    req["robot"] = {"radius": 1e-200, "max_speed": 1000.0, "max_accel": 0.2}
    body = assert_problem(client.post("/transform", json=req), 422, "robot.radius")
    assert "unprocessable" not in body["type"]


def test_validate_past_its_time_limit_is_413_not_503() -> None:
    # Was a 503 "time-limit": a plan within every size limit (20 obstacles of 1000 vertices and
    # 20 000 rows, 1.6 MB) took longer than FORMATION_VALIDATE_TIME_LIMIT_S to check.
    # The time limit counts from when a worker starts the check: the check must take longer.
    settings = Settings(pool_size=1, validate_time_limit_s=0.3)
    starts = [[float(i % 10), float(i // 10)] for i in range(100)]
    rows = 1000
    waypoints = [[[x, y + 20.0 * k / rows] for x, y in starts] for k in range(rows + 1)]
    times = [200.0 * k / rows for k in range(rows + 1)]
    goals = waypoints[-1]
    with TestClient(create_app(settings)) as client:
        body = {
            "request": request({"points": starts}, {"points": goals}, assignment="keep"),
            "plan": {"times": times, "waypoints": waypoints},
        }
        problem = assert_problem(client.post("/validate", json=body), 413, "body")
        assert "FORMATION_VALIDATE_TIME_LIMIT_S" in problem["errors"][0]["reason"]


def test_an_omitted_time_limit_is_clamped_to_the_configured_maximum(client: TestClient) -> None:
    app = client.app
    app.dependency_overrides[current_settings] = lambda: SETTINGS.model_copy(
        update={"max_time_limit_s": 5.0}
    )
    try:
        # The default time_limit_s is 10 s: a request that never asked for it must still plan.
        req = {k: v for k, v in POLYGON_TO_LINE.items() if k != "planner"}
        ok = client.post("/transform", json=req)
        # Asking for more than the maximum explicitly is still refused, naming the field.
        too_long = client.post("/transform", json={**req, "planner": {"time_limit_s": 10.0}})
    finally:
        app.dependency_overrides[current_settings] = lambda: SETTINGS
    assert ok.status_code == 200 and ok.json()["status"] == "ok"
    assert too_long.status_code == 413
    assert "planner.time_limit_s" in too_long.text


def test_strings_for_numbers_and_booleans_are_422_naming_the_field(client: TestClient) -> None:
    req = request({"points": [[0, 0], [1, 0]]}, {"points": [[0, 2], [1, 2]]})
    for section, key, value in (("robot", "radius", "0.1"), ("planner", "refine", "yes")):
        bad = copy.deepcopy(req)
        bad[section][key] = value
        assert_problem(client.post("/transform", json=bad), 422, f"{section}.{key}")


@pytest.mark.parametrize(
    "body",
    [b"[" * 100_000 + b"]" * 100_000, b"\xff", b'{"start": "\xc3\x28"}'],
    ids=["nested-100000-deep", "byte-ff", "bad-utf8-in-a-string"],
)
def test_undecodable_transform_body_is_400_naming_body_and_why(
    client: TestClient, body: bytes
) -> None:
    problem = assert_problem(post_raw(client, body), 400, "body")
    assert any(w in problem["detail"] for w in ("nested deeper than", "not UTF-8")), problem


STAR = [[0, 3], [-1.7634, -2.4271], [2.8532, 0.9271], [-2.8532, 0.9271], [1.7634, -2.4271]]


def test_a_self_intersecting_obstacle_is_refused_naming_it(client: TestClient) -> None:
    # Was an ok plan with robot 0 0.185 m inside the star (the convexity test passed it).
    req = request({"points": [[0, 2.4], [10, 0]]}, {"points": [[0, 2.4], [10, 2]]})
    req["robot"]["radius"] = 0.05
    req["planner"] = {"assignment": "keep"}
    req["obstacles"] = [{"polygon": STAR}]
    body = assert_problem(client.post("/transform", json=req), 422, "obstacles[0].polygon")
    assert "self-intersect" in body["errors"][0]["reason"]
