"""The Python client against the REAL service: a uvicorn subprocess on a free port."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator

import httpx
import numpy as np
import pytest

from api.contract.schemas import CONTRACT_VERSION, TransformRequest
from formation_client import (
    AsyncClient,
    Client,
    InvalidRequest,
    LimitExceeded,
    ServiceError,
    Trajectory,
    TransformPlan,
    Unauthorized,
)
from planner.formation import Formation
from tests.requests import EXPLICIT, POLYGON_TO_LINE, request
from tests.servers import running_server

#: A corridor of 0.15 m between two walls for robots of 2R = 0.2 m: a few seconds of trying.
SLOW = request(
    {"points": [[-1.5, 0], [-1.5, 0.3]]}, {"points": [[1.5, 0], [1.5, 0.3]]}, time_limit_s=5
)
SLOW["obstacles"] = [
    {"polygon": [[-0.5, 0.075], [0.5, 0.075], [0.5, 5], [-0.5, 5]]},
    {"polygon": [[-0.5, -5], [0.5, -5], [0.5, -0.075], [-0.5, -0.075]]},
]
LINEAR = {**EXPLICIT, "planner": {**EXPLICIT["planner"], "smoothness": "linear"}}
#: Goals inside an obstacle: a status, not an error.
INFEASIBLE = {**EXPLICIT, "obstacles": [{"polygon": [[-1, 1.5], [2, 1.5], [2, 3], [-1, 3]]}]}


@pytest.fixture(scope="module")
def base_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    jobs = tmp_path_factory.mktemp("jobs")
    with running_server(pool_size="2", max_time_limit_s="60", jobs_dir=str(jobs)) as url:
        yield url


@pytest.fixture(scope="module")
def client(base_url: str) -> Iterator[Client]:
    with Client(base_url) as c:
        yield c


def test_polygon_to_line_plan(client: Client) -> None:
    plan = client.transform(POLYGON_TO_LINE)
    assert isinstance(plan, TransformPlan)
    assert plan.status == "ok" and plan.ok and plan.reason is None
    n = 6
    k1 = plan.times.shape[0]
    assert plan.waypoints.shape == (k1, n, 2)
    assert plan.goals.shape == (n, 2) and plan.assignment.shape == (n,)
    np.testing.assert_allclose(plan.waypoints[0], Formation(6, 1.0).positions(), atol=1e-9)
    np.testing.assert_allclose(plan.waypoints[-1], plan.goals, atol=1e-9)
    assert np.all(np.diff(plan.times) > 0)
    assert plan.validation["ok"] is True
    assert plan.solver["method"]
    assert plan.raw["status"] == "ok"


def test_transform_accepts_a_model_and_overrides(client: Client) -> None:
    model = TransformRequest.model_validate(POLYGON_TO_LINE)
    plan = client.transform(model, planner={"method": "timing", "time_limit_s": 10})
    assert plan.status == "ok"
    assert plan.solver["method"] == "timing"


def test_invalid_request_raises_naming_the_field(client: Client) -> None:
    with pytest.raises(InvalidRequest) as info:
        client.transform({**POLYGON_TO_LINE, "robot": {"radius": 0}})
    err = info.value
    assert err.status_code == 422
    assert "robot.radius" in str(err)
    assert err.errors[0]["field"] == "robot.radius"


def test_limit_raises_limit_exceeded(client: Client) -> None:
    with pytest.raises(LimitExceeded, match="planner.time_limit_s"):
        client.transform(POLYGON_TO_LINE, planner={"time_limit_s": 600})


def test_formations_validate_health_version(client: Client) -> None:
    formation = client.formations(n=5, radius=1.0)
    assert np.asarray(formation["positions"]).shape == (5, 2)
    plan = client.transform(POLYGON_TO_LINE)
    report = client.validate(POLYGON_TO_LINE, plan)
    assert report["ok"] is True and report["certificate"]["ok"] is True
    assert client.health()["status"] == "ok"
    assert client.version()["contract_version"] == CONTRACT_VERSION


@pytest.mark.parametrize("name", ["smooth", "linear", "infeasible"])
def test_a_plan_survives_to_json_and_from_json(base_url: str, name: str) -> None:
    """The JSON /transform answered survives TransformPlan unchanged, every field of it, and a
    plan equals itself through to_json and from_json."""
    body = {"smooth": POLYGON_TO_LINE, "linear": LINEAR, "infeasible": INFEASIBLE}[name]
    answer = httpx.post(base_url + "/transform", json=body, timeout=120).json()
    plan = TransformPlan.from_json(answer)
    assert plan.to_json() == answer
    assert TransformPlan.from_json(plan.to_json()) == plan
    assert plan == TransformPlan.from_json(json.loads(json.dumps(plan.to_json())))
    assert plan.warnings == tuple(answer["warnings"])
    if name == "smooth":
        assert isinstance(plan.trajectory, Trajectory)
        assert plan.trajectory.n == 6 and plan.trajectory.makespan == pytest.approx(
            plan.metrics["makespan"]
        )
        # The waypoints are samples of the curves the plan carries.
        np.testing.assert_allclose(plan.trajectory.positions(plan.times), plan.waypoints, atol=1e-9)
        assert plan.certificate["ok"] is True and plan.certificate["linear"]["ok"] is True
    elif name == "linear":
        assert plan.trajectory is None and plan.certificate["ok"] is True
        assert "linear" not in plan.certificate
    else:
        assert plan.status == "infeasible" and not plan.ok and plan.certificate == {}
        assert plan.times.shape == (0,) and plan.waypoints.shape == (0, 0, 2)
    changed = TransformPlan.from_json({**answer, "reason": "edited"})
    assert changed != plan


def test_validate_and_export_take_the_plan_as_it_came(client: Client) -> None:
    plan = client.transform(POLYGON_TO_LINE)
    assert plan.trajectory is not None
    report = client.validate(POLYGON_TO_LINE, plan)
    assert report["ok"] is True and report["certificate"]["linear"]["ok"] is True
    crazyswarm = client.export(plan)
    assert crazyswarm["format"] == "crazyswarm" and not crazyswarm["refit"]
    assert sorted(crazyswarm["files"]) == [f"robot_{i:03d}.csv" for i in range(6)]
    fleet = client.export(plan, request=POLYGON_TO_LINE, takeoff=0.3, land=True)
    assert sorted(fleet["files"]) == sorted(crazyswarm["files"])
    assert fleet["pieces"] > crazyswarm["pieces"]  # the climb and the descent
    as_json = client.export(plan, "json")
    assert json.loads(as_json["files"]["trajectory.json"]) == plan.trajectory.to_json()
    samples = client.export(plan, "csv", dt=0.5)["files"]["samples.csv"]
    rows = samples.strip().splitlines()[1:]
    times = sorted({float(row.split(",")[0]) for row in rows})
    assert len(rows) == 6 * len(times) and times[0] == 0.0
    assert times[-1] == pytest.approx(plan.trajectory.makespan)
    assert max(np.diff(times)) <= 0.5 + 1e-9
    with pytest.raises(InvalidRequest) as info:
        client.export(plan, max_pieces=1)  # a refit needs the request
    assert info.value.errors[0]["field"] == "request"
    linear = client.transform(LINEAR)
    with pytest.raises(InvalidRequest, match="plan.trajectory"):
        client.export(linear)


#: Two robots side by side, 1 m forward: a plan of about 2 s, quick to fly.
PAIR = request(
    {"points": [[0.0, 0.0], [0.6, 0.0]]}, {"points": [[0.0, 1.0], [0.6, 1.0]]}, assignment="keep"
)


def test_a_plan_flies_through_the_client(base_url: str) -> None:
    pytest.importorskip("rotorpy")

    async def scenario() -> dict:
        async with AsyncClient(base_url) as ac:
            return await ac.fly(await ac.transform(PAIR), PAIR)

    with Client(base_url) as client:
        plan = client.transform(PAIR)
        flown = client.fly(plan, PAIR, altitude=1.5)
        with pytest.raises(InvalidRequest) as info:
            client.fly(plan)  # neither the request nor a radius
        assert info.value.errors[0]["field"] == "request"
    assert flown["ok"] is True and flown["vehicle"] == "crazyflie" and flown["altitude"] == 1.5
    assert [r["robot"] for r in flown["per_robot"]] == [0, 1]
    assert flown["min_separation"] >= 2 * 0.1 and flown["recommended_margin"] > 0
    assert asyncio.run(scenario())["ok"] is True


def test_a_job_through_the_client(client: Client) -> None:
    job = client.submit_job(
        [{**POLYGON_TO_LINE, "id": "line"}, {**LINEAR, "id": "pair"}, {**INFEASIBLE, "id": "wall"}]
    )
    assert job["status"] == "queued" and job["total"] == 3
    status = client.wait_for_job(job["id"], timeout_s=120, poll_s=0.2)
    assert status["status"] == "done" and status["done"] == 3
    assert status["counts"] == {"ok": 2, "infeasible": 1}
    plans = client.job_results(job["id"])
    assert [p.id for p in plans] == ["line", "pair", "wall"]
    assert [p.status for p in plans] == ["ok", "ok", "infeasible"]
    assert plans[0].trajectory is not None and plans[1].trajectory is None
    assert client.validate(POLYGON_TO_LINE, plans[0])["ok"] is True
    page = client.list_jobs(limit=1)
    assert [j["id"] for j in page["jobs"]] == [job["id"]]
    client.cancel_job(job["id"])
    with pytest.raises(ServiceError) as info:
        client.job_status(job["id"])
    assert info.value.status_code == 404
    assert job["id"] not in [j["id"] for j in client.list_jobs()["jobs"]]


def test_a_running_job_is_cancelled(client: Client) -> None:
    job = client.submit_job([SLOW, SLOW])
    client.cancel_job(job["id"])
    with pytest.raises(ServiceError) as info:
        client.job_results(job["id"])
    assert info.value.status_code == 404
    with pytest.raises(TimeoutError):
        other = client.submit_job([SLOW])
        try:
            client.wait_for_job(other["id"], timeout_s=0.2, poll_s=0.05)
        finally:
            client.cancel_job(other["id"])


def test_the_async_client_does_the_same(base_url: str) -> None:
    async def scenario() -> None:
        async with AsyncClient(base_url) as ac:
            plan = await ac.transform(POLYGON_TO_LINE)
            report = await ac.validate(POLYGON_TO_LINE, plan)
            exported = await ac.export(plan, "json")
            job = await ac.submit_job([{**LINEAR, "id": "one"}])
            status = await ac.wait_for_job(job["id"], timeout_s=120, poll_s=0.2)
            plans = await ac.job_results(job["id"])
            listed = await ac.list_jobs(limit=5)
            await ac.cancel_job(job["id"])
            with pytest.raises(ServiceError) as info:
                await ac.job_status(job["id"])
        assert report["ok"] is True and report["certificate"]["ok"] is True
        assert plan.trajectory is not None
        assert json.loads(exported["files"]["trajectory.json"]) == plan.trajectory.to_json()
        assert status["status"] == "done" and [p.id for p in plans] == ["one"]
        assert plans[0].ok and job["id"] in [j["id"] for j in listed["jobs"]]
        assert info.value.status_code == 404

    asyncio.run(scenario())


def test_concurrent_plans_and_a_prompt_healthz(base_url: str) -> None:
    async def scenario() -> None:
        async with AsyncClient(base_url) as ac:
            slow = [asyncio.create_task(ac.transform(SLOW)) for _ in range(2)]
            await asyncio.sleep(0.5)  # both are planning now
            health = await asyncio.wait_for(ac.health(), timeout=2.0)
            assert health["status"] == "ok"
            assert not any(t.done() for t in slow), "healthz waited for the plans"
            fast = await asyncio.gather(*(ac.transform(POLYGON_TO_LINE) for _ in range(2)))
            plans = await asyncio.gather(*slow)
        assert all(p.status == "ok" for p in fast)
        assert all(p.status != "ok" and p.reason for p in plans)

    asyncio.run(scenario())


# --- Retries, with a mock transport: only connection failures are retried ---------------------


def counting(exc: Exception | None = None, status: int = 200):
    calls = {"n": 0}

    def handler(req: httpx.Request) -> httpx.Response:
        calls["n"] += 1
        if exc is not None:
            raise exc
        body = {"title": "Invalid request", "detail": "robot.radius: must be > 0", "errors": []}
        return httpx.Response(status, json=body)

    return calls, httpx.MockTransport(handler)


def test_connection_errors_are_retried() -> None:
    calls, transport = counting(httpx.ConnectError("refused"))
    with (
        Client(retries=2, backoff_s=0.001, transport=transport) as c,
        pytest.raises(httpx.ConnectError),
    ):
        c.health()
    assert calls["n"] == 3


def test_read_timeouts_and_4xx_are_not_retried() -> None:
    calls, transport = counting(httpx.ReadTimeout("slow"))
    with (
        Client(retries=3, backoff_s=0.001, transport=transport) as c,
        pytest.raises(httpx.ReadTimeout),
    ):
        c.transform(POLYGON_TO_LINE)
    assert calls["n"] == 1
    calls, transport = counting(status=422)
    with Client(retries=3, transport=transport) as c, pytest.raises(InvalidRequest) as info:
        c.transform(POLYGON_TO_LINE)
    assert calls["n"] == 1 and "robot.radius" in str(info.value)


def test_other_errors_are_service_errors() -> None:
    _, transport = counting(status=503)
    with Client(transport=transport) as c, pytest.raises(ServiceError) as info:
        c.health()
    assert info.value.status_code == 503
    assert not isinstance(info.value, InvalidRequest | LimitExceeded)


def test_async_retries_connection_errors() -> None:
    calls = {"n": 0}

    def handler(req: httpx.Request) -> httpx.Response:
        calls["n"] += 1
        if calls["n"] < 3:
            raise httpx.ConnectError("refused")
        return httpx.Response(200, json={"status": "ok", "pool_size": 1})

    async def go() -> dict:
        transport = httpx.MockTransport(handler)
        async with AsyncClient(retries=3, backoff_s=0.001, transport=transport) as ac:
            return await ac.health()

    assert asyncio.run(go())["status"] == "ok"
    assert calls["n"] == 3


# --- Bearer token ------------------------------------------------------------------------------


def recording(status: int = 200) -> tuple[list[httpx.Request], httpx.MockTransport]:
    seen: list[httpx.Request] = []

    def handler(req: httpx.Request) -> httpx.Response:
        seen.append(req)
        return httpx.Response(status, json={"status": "ok", "title": "Unauthorized"})

    return seen, httpx.MockTransport(handler)


def test_token_is_sent_as_a_bearer_header() -> None:
    seen, transport = recording()
    with Client("http://service", token="s3cret", transport=transport) as c:
        c.health()
        c.formations(n=3, radius=1.0)
    assert [r.headers["authorization"] for r in seen] == ["Bearer s3cret"] * 2

    async def go() -> None:
        async with AsyncClient("http://service", "s3cret", transport=transport) as ac:
            await ac.version()

    asyncio.run(go())
    assert seen[-1].headers["authorization"] == "Bearer s3cret"


def test_no_token_no_header_and_401_is_unauthorized() -> None:
    seen, transport = recording(status=401)
    with Client(transport=transport) as c, pytest.raises(Unauthorized) as info:
        c.health()
    assert "authorization" not in seen[0].headers
    assert info.value.status_code == 401 and isinstance(info.value, ServiceError)
    for bad in ("", "two words"):
        with pytest.raises(ValueError, match="token"):
            Client(token=bad)
