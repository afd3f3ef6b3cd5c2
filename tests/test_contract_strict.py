"""Strict types and undecodable bodies (issue 10, item 2): no string is a number or a boolean,
a body nested too deeply or not UTF-8 is a 400 naming ``body`` and why (never a 422 or 500), and
line ids are at most 128 safe characters, in the service (``/jobs``) and in batch lines alike."""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from api.contract import schemas as s
from api.contract.convert import MAX_JSON_DEPTH, decode_json, json_depth, parse_request
from api.jobs.lines import parse_line
from api.pipeline.errors import MalformedBodyError
from api.service.app import create_app
from api.service.settings import Settings
from planner.errors import InvalidInputError
from tests.requests import EXPLICIT, POLYGON_TO_LINE

PROBLEM = "application/problem+json"
DEEP = b"[" * 100_000 + b"]" * 100_000


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    jobs_dir = tmp_path_factory.mktemp("jobs")
    settings = Settings(pool_size=1, max_body_bytes=1 << 20, jobs_dir=str(jobs_dir))
    with TestClient(create_app(settings)) as c:
        yield c


def with_value(req: dict[str, Any], section: str, key: str, value: Any) -> dict[str, Any]:
    out = copy.deepcopy(req)
    out.setdefault(section, {})[key] = value
    return out


# --- strict types ----------------------------------------------------------------------------

STRINGS = [
    ("robot", "radius", "0.1", "robot.radius"),
    ("robot", "max_speed", "1", "robot.max_speed"),
    ("planner", "refine", "yes", "planner.refine"),
    ("planner", "refine", "true", "planner.refine"),
    ("planner", "time_limit_s", "10", "planner.time_limit_s"),
]


@pytest.mark.parametrize(("section", "key", "value", "field"), STRINGS)
def test_a_string_is_not_a_number_or_a_boolean(section, key, value, field) -> None:
    with pytest.raises(InvalidInputError) as err:
        parse_request(with_value(EXPLICIT, section, key, value))
    assert err.value.field == field


def test_strings_are_refused_inside_nested_models_too() -> None:
    for req, field in [
        ({**POLYGON_TO_LINE, "start": {"polygon": {"n": "6", "radius": 1.0}}}, "start.polygon.n"),
        (
            {**POLYGON_TO_LINE, "start": {"polygon": {"n": 6, "radius": "1"}}},
            "start.polygon.radius",
        ),
        ({**EXPLICIT, "start": {"points": [[0, 0], ["1", 0]]}}, "start.points[1][0]"),
        ({**POLYGON_TO_LINE, "target": {"elementary": {"about": "2"}}}, "target.elementary.about"),
        ({**EXPLICIT, "planner": {"refine": 1}}, "planner.refine"),
    ]:
        with pytest.raises(InvalidInputError) as err:
            parse_request(req)
        assert err.value.field.startswith(field), (field, err.value.field)


def test_json_integers_literals_and_unions_still_validate() -> None:
    req = parse_request(
        {
            "start": {"polygon": {"n": 6, "radius": 1, "centroid": [0, 0]}},
            "target": {"macroscopic": {"shaping_radii": ["auto", 0], "rotation_deg": "auto"}},
            "robot": {"radius": 1, "max_speed": 1, "max_accel": 2},
            "planner": {"method": "auto", "time_limit_s": 5, "refine": True},
        }
    )
    assert req.robot.radius == 1.0 and isinstance(req.robot.radius, float)
    assert req.planner.refine is True
    rotated = parse_request({**POLYGON_TO_LINE, "target": {"elementary": {"about": 2}}})
    assert isinstance(rotated.target, s.ElementarySpec) and rotated.target.elementary.about == 2


def test_the_service_refuses_strings_naming_the_field(client: TestClient) -> None:
    req = with_value(with_value(EXPLICIT, "robot", "radius", "0.1"), "planner", "refine", "yes")
    resp = client.post("/transform", json=req)
    assert resp.status_code == 422, resp.text
    fields = [e["field"] for e in resp.json()["errors"]]
    assert "robot.radius" in fields and "planner.refine" in fields


# --- undecodable bodies ----------------------------------------------------------------------


def assert_body_problem(resp: Any, *words: str) -> None:
    assert resp.status_code == 400, resp.text
    assert resp.headers["content-type"].startswith(PROBLEM)
    body = resp.json()
    assert body["errors"] and body["errors"][0]["field"] == "body", body
    reason = body["errors"][0]["reason"]
    assert any(w in reason for w in words), reason
    assert "RecursionError" not in resp.text and "Traceback" not in resp.text


UNDECODABLE = {
    "deep-100000": (DEEP, "nested"),
    "deep-objects": (b'{"a":' * 50_000 + b"1" + b"}" * 50_000, "nested"),
    "byte-ff": (b"\xff", "UTF-8"),
    "bad-utf8-in-a-string": (b'{"start": "\xff\xfe"}', "UTF-8"),
}
#: Decodable, but deeper than any request: the routes FastAPI parses say so too. (/jobs answers
#: a top-level array by its shape, 422; a deep request inside a job is below.)
DECODABLE_DEEP = b"[" * 500 + b"]" * 500
CASES = [
    pytest.param(path, body, word, id=f"{path[1:]}-{name}")
    for path in ("/transform", "/validate", "/formations", "/jobs")
    for name, (body, word) in UNDECODABLE.items()
] + [
    pytest.param(path, DECODABLE_DEEP, "nested", id=f"{path[1:]}-deep-500")
    for path in ("/transform", "/validate", "/formations")
]


@pytest.mark.parametrize(("path", "body", "word"), CASES)
def test_undecodable_bodies_are_400_naming_body_and_why(
    client: TestClient, path: str, body: bytes, word: str
) -> None:
    resp = client.post(path, content=body, headers={"content-type": "application/json"})
    assert_body_problem(resp, word)


def job_results(client: TestClient, job_id: str) -> list[dict[str, Any]]:
    deadline = time.monotonic() + 120
    while client.get(f"/jobs/{job_id}").json()["status"] not in ("done", "failed"):
        assert time.monotonic() < deadline, "the job did not finish"
        time.sleep(0.05)
    text = client.get(f"/jobs/{job_id}/results").text
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def test_a_deep_request_inside_a_job(client: TestClient) -> None:
    deep = "[" * 200 + "]" * 200
    body = json.dumps({"requests": [{**EXPLICIT, "start": "DEEP"}]}).replace('"DEEP"', deep)
    resp = client.post("/jobs", content=body, headers={"content-type": "application/json"})
    assert_body_problem(resp, "nested")  # the body itself is too deep: not a job at all
    # A line too deep is that line's invalid result, and the job goes on (as formation batch).
    lines = json.dumps(EXPLICIT).encode() + b"\n" + DEEP + b"\n"
    resp = client.post("/jobs", content=lines, headers={"content-type": "application/x-ndjson"})
    assert resp.status_code == 202, resp.text
    first, second = job_results(client, resp.json()["id"])
    assert first["status"] == "ok"
    assert second["status"] == "invalid" and second["field"] == "line"
    assert "nested" in second["reason"]


def test_json_depth_counts_without_recursion() -> None:
    assert json_depth(1) == 0 and json_depth([]) == 1 and json_depth({"a": [[1]]}) == 3
    deep: Any = []
    for _ in range(100_000):
        deep = [deep]
    assert json_depth(deep) == MAX_JSON_DEPTH + 1  # it stops counting past the limit
    with pytest.raises(MalformedBodyError, match="nested deeper than"):
        decode_json(DEEP)
    with pytest.raises(MalformedBodyError, match="not UTF-8"):
        decode_json(b"\xff")


# --- line ids --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("item_id", "why"),
    [("x" * 129, "128"), ("a b", "may contain only"), ("../etc", "may contain only"), ("", "1 to")],
    ids=["129-chars", "space", "slash", "empty"],
)
def test_a_job_line_with_a_bad_id_is_an_invalid_result(
    client: TestClient, item_id: str, why: str
) -> None:
    resp = client.post("/jobs", json={"requests": [{"id": item_id, **EXPLICIT}]})
    assert resp.status_code == 202, resp.text
    (line,) = job_results(client, resp.json()["id"])
    assert line["status"] == "invalid" and line["field"] == "id" and why in line["reason"], line
    assert line["id"] == "1"  # answered under its line number: a bad id is never echoed back


def test_an_id_of_128_safe_characters_is_fine() -> None:
    item = parse_line(json.dumps({"id": "A-z_0.9:" * 16, **EXPLICIT}), 1)
    assert item.invalid is None and item.id == "A-z_0.9:" * 16


@pytest.mark.parametrize("item_id", ["x" * 129, "a\nb", "é", 7])
def test_a_batch_line_with_a_bad_id_is_an_invalid_result_naming_id(item_id: Any) -> None:
    item = parse_line(json.dumps({"id": item_id, **EXPLICIT}), 3)
    assert item.request is None and item.invalid is not None
    assert item.invalid.status == "invalid" and item.invalid.field == "id"
    assert item.id == "3"  # answered under its line number
