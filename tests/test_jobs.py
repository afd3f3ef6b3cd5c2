"""``/jobs`` on a minimal FastAPI app holding only that router: queue, progress, streamed results,
problem+json errors, and jobs that survive a restart of the service."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from api.jobs.lines import parse_requests
from api.jobs.manager import JobManager
from api.jobs.runners import PoolRunner
from api.service.deps import get_jobs
from api.service.problems import install_problem_handlers
from api.service.routes.jobs import router

PROBLEM = "application/problem+json"


def requests_for_job(count: int) -> list[dict[str, Any]]:
    """Quick, varied requests (elementary rotations and Möbius circle->line, n = 4..7)."""
    out = []
    for k in range(count):
        n = 4 + k % 4
        target: dict[str, Any] = (
            {"mobius": {"map": "circle_to_line"}}
            if k % 2
            else {"elementary": {"rotate_deg": 10.0 + 7 * k}}
        )
        out.append(
            {
                "start": {"polygon": {"n": n, "radius": 1.0}},
                "target": target,
                "planner": {"time_limit_s": 2.0},
            }
        )
    return out


def make_app(manager: JobManager) -> FastAPI:
    app = FastAPI()
    app.include_router(router)
    install_problem_handlers(app)
    app.dependency_overrides[get_jobs] = lambda: manager
    return app


def new_manager(jobs_dir: Path, workers: int = 1, max_requests: int = 10_000) -> JobManager:
    return JobManager(jobs_dir, PoolRunner.local(workers), max_requests=max_requests)


@pytest.fixture
def manager(tmp_path: Path) -> Iterator[JobManager]:
    m = new_manager(tmp_path / "jobs", workers=2, max_requests=20)
    yield m
    m.shutdown()


@pytest.fixture
def client(manager: JobManager) -> Iterator[TestClient]:
    with TestClient(make_app(manager)) as c:
        yield c


def wait_done(client: TestClient, job_id: str, timeout_s: float = 60.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        info = client.get(f"/jobs/{job_id}").json()
        if info["status"] in ("done", "failed"):
            return info  # type: ignore[no-any-return]
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} did not finish: {info}")


def result_lines(client: TestClient, job_id: str) -> list[dict[str, Any]]:
    resp = client.get(f"/jobs/{job_id}/results")
    assert resp.status_code == 200
    assert resp.headers["content-type"].startswith("application/x-ndjson")
    return [json.loads(line) for line in resp.text.splitlines() if line.strip()]


def test_json_job_runs_and_streams_results_in_order(client: TestClient) -> None:
    reqs = requests_for_job(6)
    reqs[0]["id"] = "first"
    resp = client.post("/jobs", json={"requests": reqs})
    assert resp.status_code == 202
    body = resp.json()
    assert body["status"] == "queued" and body["total"] == 6
    assert resp.headers["location"] == f"/jobs/{body['id']}"
    info = wait_done(client, body["id"])
    assert info["status"] == "done" and info["done"] == 6 and info["counts"] == {"ok": 6}
    lines = result_lines(client, body["id"])
    assert [r["id"] for r in lines] == ["first", "2", "3", "4", "5", "6"]
    assert all(r["status"] == "ok" and r["waypoints"] for r in lines)


def test_ndjson_job_uses_line_numbers_as_ids(client: TestClient) -> None:
    text = "\n".join(json.dumps(r) for r in requests_for_job(3))
    text = text.replace("\n", "\n\n", 1)  # a blank line 2 is skipped but counted
    resp = client.post("/jobs", content=text, headers={"content-type": "application/x-ndjson"})
    assert resp.status_code == 202, resp.text
    job_id = resp.json()["id"]
    wait_done(client, job_id)
    assert [r["id"] for r in result_lines(client, job_id)] == ["1", "3", "4"]


def test_a_line_that_fails_at_run_time_is_a_result(client: TestClient) -> None:
    reqs = requests_for_job(2)
    # valid for the schema, invalid for the planner: goals closer than 2R
    reqs.append({"start": {"points": [[0, 0], [1, 0]]}, "target": {"points": [[0, 0], [0.05, 0]]}})
    job_id = client.post("/jobs", json={"requests": reqs}).json()["id"]
    info = wait_done(client, job_id)
    assert info["status"] == "done" and info["counts"] == {"invalid": 1, "ok": 2}
    last = result_lines(client, job_id)[-1]
    assert last["status"] == "invalid" and last["field"] == "target" and last["reason"]


def test_a_job_goes_on_past_invalid_lines_and_records_them(client: TestClient) -> None:
    # Issue 22: one invalid line used to refuse the whole job (422); formation batch records it
    # as that line's result and goes on, and so does a job now.
    good = [json.dumps(r) for r in requests_for_job(3)]
    lines = [
        good[0],
        "not json",
        json.dumps({"start": {"polygon": {"n": 1, "radius": 1}}, "target": {}}),
        good[1],
        json.dumps({"id": "big", "start": {"polygon": {"n": 1001, "radius": 500}},
                    "target": {"elementary": {"rotate_deg": 90}}}),
        good[2],
    ]  # fmt: skip
    resp = client.post(
        "/jobs", content="\n".join(lines), headers={"content-type": "application/x-ndjson"}
    )
    assert resp.status_code == 202, resp.text
    info = wait_done(client, resp.json()["id"])
    assert info["status"] == "done" and info["counts"] == {"invalid": 3, "ok": 3}
    out = {r["id"]: r for r in result_lines(client, resp.json()["id"])}
    assert list(out) == ["1", "2", "3", "4", "big", "6"]
    assert out["2"]["status"] == "invalid" and out["2"]["field"] == "line"
    assert out["3"]["status"] == "invalid" and out["3"]["field"] == "start.polygon.n"
    assert out["big"]["status"] == "invalid" and "FORMATION_MAX_ROBOTS" in out["big"]["reason"]
    assert all(out[k]["status"] == "ok" for k in ("1", "4", "6"))


def test_a_job_of_only_invalid_requests_is_done_at_once(client: TestClient) -> None:
    bad = {"start": {"polygon": {"n": 1, "radius": 1}}, "target": {}}
    resp = client.post("/jobs", json={"requests": [bad, bad]})
    assert resp.status_code == 202, resp.text
    info = wait_done(client, resp.json()["id"])
    assert info["counts"] == {"invalid": 2} and info["done"] == 2
    assert [r["field"] for r in result_lines(client, resp.json()["id"])] == ["start.polygon.n"] * 2


@pytest.mark.parametrize(
    ("body", "headers", "status", "field"),
    [
        ({"requests": []}, {}, 422, "requests"),
        ({"jobs": []}, {}, 422, "body"),
        ('{"requests": [', {"content-type": "application/json"}, 400, "body"),
        ("\n\n", {"content-type": "application/x-ndjson"}, 422, "body"),
        ({"requests": [{"id": "a", **requests_for_job(1)[0]}] * 2}, {}, 422, "requests[1].id"),
        ({"requests": requests_for_job(21)}, {}, 413, "requests"),
    ],
)  # fmt: skip
def test_invalid_bodies_are_problems_naming_the_field(
    client: TestClient, body: Any, headers: dict[str, str], status: int, field: str
) -> None:
    if isinstance(body, str):
        resp = client.post("/jobs", content=body, headers=headers)
    else:
        resp = client.post("/jobs", json=body)
    assert resp.status_code == status, resp.text
    assert resp.headers["content-type"].startswith(PROBLEM)
    problem = resp.json()
    assert problem["status"] == status
    assert problem["errors"][0]["field"] == field
    assert problem["detail"].startswith(field)


def test_unknown_job_is_a_404_problem(client: TestClient) -> None:
    for path in ("/jobs/nope", "/jobs/nope/results"):
        resp = client.get(path)
        assert resp.status_code == 404
        assert resp.headers["content-type"].startswith(PROBLEM)
        assert resp.json()["errors"][0]["field"] == "id"


def test_jobs_survive_a_restart_of_the_service(tmp_path: Path) -> None:
    jobs_dir = tmp_path / "jobs"
    first = new_manager(jobs_dir)
    with TestClient(make_app(first)) as client:
        finished = client.post("/jobs", json={"requests": requests_for_job(2)}).json()["id"]
        wait_done(client, finished)
        pending = client.post("/jobs", json={"requests": requests_for_job(16)}).json()["id"]
    first.shutdown()  # the service stops: calls in flight are given back, the rest stays queued
    stopped = first.store.info(pending)
    assert stopped is not None and stopped.status in ("queued", "running")
    assert stopped.done < stopped.total

    second = new_manager(jobs_dir, 2)
    second.resume()  # what the app's lifespan does at startup
    try:
        with TestClient(make_app(second)) as client:
            # the finished job and its results are still there
            assert client.get(f"/jobs/{finished}").json()["status"] == "done"
            assert len(result_lines(client, finished)) == 2
            # the unfinished one resumed and completes exactly once
            info = wait_done(client, pending)
            assert info["status"] == "done" and info["done"] == 16
            ids = [r["id"] for r in result_lines(client, pending)]
            assert ids == [str(k) for k in range(1, 17)]
    finally:
        second.shutdown()


def test_resume_restarts_unfinished_jobs_without_a_request(tmp_path: Path) -> None:
    first = new_manager(tmp_path / "jobs")
    first.shutdown()  # nothing runs: the job below stays queued
    items = parse_requests(list(enumerate(requests_for_job(3), start=1)), lambda n: f"r[{n}]")
    job_id = first.submit(items)
    assert first.store.info(job_id).status == "queued"  # type: ignore[union-attr]

    second = new_manager(tmp_path / "jobs")
    try:
        assert second.resume() == [job_id]
        assert second.wait(job_id, timeout_s=60)
        info = second.store.info(job_id)
        assert info is not None and info.status == "done" and info.done == 3
    finally:
        second.shutdown()


def test_results_of_a_running_job_are_those_finished_so_far(client: TestClient) -> None:
    job_id = client.post("/jobs", json={"requests": requests_for_job(12)}).json()["id"]
    early = result_lines(client, job_id)  # whatever has finished (possibly nothing)
    assert len(early) <= 12 and len({r["id"] for r in early}) == len(early)
    wait_done(client, job_id)
    final = result_lines(client, job_id)
    assert [r["id"] for r in final] == [str(k) for k in range(1, 13)]
    assert [r["id"] for r in early] == [
        r["id"] for r in final if r["id"] in {e["id"] for e in early}
    ]


def test_the_real_app_resumes_unfinished_jobs_at_startup(tmp_path: Path) -> None:
    from api.service.app import create_app
    from api.service.settings import Settings

    jobs_dir = tmp_path / "jobs"
    first = new_manager(jobs_dir)
    first.shutdown()  # a service that stopped with this job still queued
    items = parse_requests(list(enumerate(requests_for_job(2), start=1)), lambda n: f"r[{n}]")
    job_id = first.submit(items)

    with TestClient(create_app(Settings(jobs_dir=str(jobs_dir), pool_size=1))) as client:
        manager = client.app.state.jobs  # type: ignore[attr-defined]
        # No request reached /jobs: the lifespan resumed the job on its own.
        assert manager.wait(job_id, timeout_s=60)
    info = JobManager(jobs_dir, PoolRunner.local(1)).store.info(job_id)
    assert info is not None and info.status == "done" and info.done == 2


def test_an_omitted_time_limit_is_clamped_like_transform_does(manager: JobManager) -> None:
    from api.service.settings import Settings, current_settings

    app = make_app(manager)
    app.dependency_overrides[current_settings] = lambda: Settings(max_time_limit_s=3.0)
    request = {k: v for k, v in requests_for_job(1)[0].items() if k != "planner"}
    with TestClient(app) as client:
        created = client.post("/jobs", json={"requests": [request]})
        assert created.status_code == 202, created.text
        job_id = created.json()["id"]
        wait_done(client, job_id)
        too_long = client.post(
            "/jobs", json={"requests": [{**request, "planner": {"time_limit_s": 10.0}}]}
        )
        # Past the limit is that line's invalid result (the job goes on), not a refused job.
        assert too_long.status_code == 202
        wait_done(client, too_long.json()["id"])
        (line,) = result_lines(client, too_long.json()["id"])
    stored = manager.store.items(job_id)
    assert json.loads(stored[0].request)["planner"]["time_limit_s"] == 3.0
    assert line["status"] == "invalid" and line["field"] == "planner.time_limit_s"
    assert "FORMATION_MAX_TIME_LIMIT_S" in line["reason"]
