"""The answers are typed (issue 19, item 2): every status is an enum, the certificate, the
integrator's report, metrics and details are models, openapi.json describes every field of every
answer, real answers re-parse against their models field for field, and ``/validate`` and
``/export`` accept a plan exactly as ``/transform`` answered it, through a real server."""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Iterator
from functools import cache
from typing import Any

import httpx
import numpy as np
import pytest
from pydantic import BaseModel

from api.contract import schemas as s
from api.contract.convert import (
    parse_model,
    parse_request,
    problem_from_request,
    report_schema,
    smoothing_details,
)
from api.jobs.store import JOB_STATES
from api.pipeline import run
from api.pipeline.errors import TABLE
from api.pipeline.validate import validate
from planner.certificate import certify
from planner.problem import Plan, Problem, RobotLimits, Status
from planner.smooth import certify_trajectory, rest_to_rest_plan
from tests.requests import EXPLICIT, MACRO_DEFLATE, POLYGON_TO_LINE
from tests.servers import running_server

OPENAPI = s.__file__.rsplit("/api/", 1)[0] + "/openapi/openapi.json"

#: Goals inside an obstacle: a well-formed request with no safe plan.
INFEASIBLE = {
    **copy.deepcopy(EXPLICIT),
    "obstacles": [{"polygon": [[-1, 1.5], [2, 1.5], [2, 3], [-1, 3]]}],
}


def linear(request: dict[str, Any]) -> dict[str, Any]:
    return {**request, "planner": {**request.get("planner", {}), "smoothness": "linear"}}


@cache
def planned(name: str) -> s.PlanResponse:
    requests = {
        "mobius_smooth": POLYGON_TO_LINE,
        "mobius_linear": linear(POLYGON_TO_LINE),
        "macroscopic_smooth": MACRO_DEFLATE,
        "explicit_linear": linear(EXPLICIT),
        "infeasible": INFEASIBLE,
    }
    return run.plan(parse_request(requests[name]))


def reparsed(model: BaseModel) -> BaseModel:
    """``model``'s JSON parsed again as its own class (unknown fields refused), checked to
    encode to the same text."""
    text = model.model_dump_json()
    again = type(model).model_validate_json(text)
    assert again.model_dump_json() == text
    return again


# --- Statuses ----------------------------------------------------------------------------------


def test_every_status_the_service_gives_is_in_the_enums() -> None:
    plan_statuses = {x.value for x in s.PlanStatus}
    assert {x.value for x in Status} <= plan_statuses
    assert {answer.status for answer in TABLE.values()} <= plan_statuses
    assert {x.value for x in s.JobState} == set(JOB_STATES)


# --- Real answers re-parse as their models, field for field ------------------------------------


@pytest.mark.parametrize(
    "name", ["mobius_smooth", "mobius_linear", "macroscopic_smooth", "explicit_linear"]
)
def test_an_ok_plan_carries_typed_reports(name: str) -> None:
    plan = planned(name)
    again = reparsed(plan)
    assert isinstance(again, s.PlanResponse)
    assert again.status is s.PlanStatus.OK, again.reason
    assert isinstance(again.certificate, s.CertificateReport) and again.certificate.ok
    assert isinstance(again.validation, s.IntegratorReport) and again.validation.ok
    assert again.validation.steps > 0 and again.validation.arrived
    assert again.metrics.makespan is not None and again.metrics.makespan_lower_bound is not None
    assert again.metrics.makespan >= again.metrics.makespan_lower_bound - 1e-9
    assert again.solver is not None and again.solver.attempts
    smooth = name.endswith("smooth")
    assert (again.certificate.linear is not None) is smooth
    assert (again.metrics.linear_makespan is not None) is smooth
    if smooth:
        assert again.certificate.linear is not None and again.certificate.linear.ok
        smoothing = again.details.smoothing
        assert smoothing is not None and smoothing.pieces and smoothing.degree
        assert smoothing.sample_dt is not None and smoothing.sample_dt > 0
    else:
        assert again.details.smoothing is None
    details = again.details
    if name.startswith("mobius"):
        assert details.magnification is not None and details.local_scale is not None
        assert details.pole_rotation_deg is not None and details.rotation_deg is None
    if name.startswith("macroscopic"):
        assert details.rotation_deg is not None and details.corrective_rotation_deg is not None
        assert details.deflation_min_separation is not None and details.magnification is None


def test_fields_that_do_not_apply_are_left_out_as_before() -> None:
    """The typed answer writes the same JSON keys the untyped one did: a linear plan has no
    ``certificate.linear``, ``metrics.linear_makespan`` or ``details.smoothing``; a plan of
    explicit points has empty ``details``; measured numbers that are not finite are null."""
    doc = json.loads(planned("explicit_linear").model_dump_json())
    assert "linear" not in doc["certificate"]
    assert "linear_makespan" not in doc["metrics"]
    assert doc["details"] == {}
    assert doc["certificate"]["min_clearance"] is None  # no obstacle: infinite, so null
    assert doc["validation"]["min_clearance"] is None
    assert set(doc["validation"]) == set(s.IntegratorReport.model_fields)


def test_a_plan_without_a_safe_plan_is_typed_too() -> None:
    plan = planned("infeasible")
    again = reparsed(plan)
    assert isinstance(again, s.PlanResponse)
    assert again.status is s.PlanStatus.INFEASIBLE and again.reason
    assert again.metrics.makespan_lower_bound is not None and again.metrics.makespan is None
    assert again.certificate is None and again.validation is None and again.times is None
    assert json.loads(again.model_dump_json())["metrics"] == {
        "makespan_lower_bound": again.metrics.makespan_lower_bound,
        "path_length_lower_bound": again.metrics.path_length_lower_bound,
    }
    failed = reparsed(run.plan_line(parse_request({**EXPLICIT, "robot": {"radius": 0.6}})))
    assert isinstance(failed, s.PlanResponse) and failed.status is s.PlanStatus.INVALID
    assert failed.field == "start" and json.loads(failed.model_dump_json())["metrics"] == {}


def test_a_rejected_smooth_candidate_reports_what_the_check_found() -> None:
    """``details.smoothing`` of a non-ok smooth plan: the curve's certificate, the samples'
    certificate and the tracking report, here of a curve that breaks the speed limit."""
    request = parse_request(EXPLICIT)
    problem = problem_from_request(request)
    from sim.integrator import simulate_trajectory

    linear_plan = Plan(np.array([0.0, 3.0]), np.stack([problem.starts, problem.goals]))
    trajectory = rest_to_rest_plan(problem, linear_plan)
    slow = Problem.build(
        problem.starts, problem.goals, RobotLimits(0.1, 0.2, 2.0), problem.obstacles
    )
    curve = certify_trajectory(slow, trajectory)
    samples = certify(slow, linear_plan)
    assert not curve.ok and not samples.ok
    found = smoothing_details(
        slow.robot,
        certificate=curve,
        linear_certificate=samples,
        report=simulate_trajectory(slow, trajectory),
    )
    details = s.PlanDetails(smoothing=found)
    again = reparsed(details)
    assert isinstance(again, s.PlanDetails) and again.smoothing is not None
    assert again.smoothing.certificate is not None and not again.smoothing.certificate.ok
    assert any("speed" in v for v in again.smoothing.certificate.violations)
    assert again.smoothing.linear_certificate is not None
    assert again.smoothing.validation is not None
    assert again.smoothing.pieces is None
    assert report_schema(simulate_trajectory(problem, trajectory)).ok


def test_validate_and_goals_answers_re_parse() -> None:
    plan = planned("mobius_smooth")
    body = parse_model(
        {"request": POLYGON_TO_LINE, "plan": json.loads(plan.model_dump_json())},
        s.ValidateRequest,
    )
    report = reparsed(validate(body))
    assert isinstance(report, s.ValidationResponse)
    assert report.ok and report.certificate.ok
    assert report.certificate.linear is not None and report.certificate.linear.ok
    goals = reparsed(run.goals(parse_request(MACRO_DEFLATE)))
    assert isinstance(goals, s.PlanResponse) and goals.details.rotation_deg is not None


# --- openapi.json describes every field of every answer ----------------------------------------


def _free_forms(schema: Any, defs: dict[str, Any], path: str, seen: set[str]) -> list[str]:
    """Where ``schema`` (reachable from an answer) admits a value it does not describe: an
    object without properties or with arbitrary extra ones, or a schema with no type at all."""
    if not isinstance(schema, dict):
        return []
    if "$ref" in schema:
        name = schema["$ref"].rsplit("/", 1)[1]
        if name in seen:
            return []
        seen.add(name)
        return _free_forms(defs[name], defs, name, seen)
    found: list[str] = []
    if schema.get("type") == "object":
        extra = schema.get("additionalProperties")
        if extra is True or ("properties" not in schema and not isinstance(extra, dict)):
            found.append(path)
    if not schema or set(schema) <= {"title", "description", "default", "examples"}:
        found.append(path)
    for key in ("properties",):
        for name, sub in schema.get(key, {}).items():
            found += _free_forms(sub, defs, f"{path}.{name}", seen)
    for key in ("items", "additionalProperties", "propertyNames"):
        found += _free_forms(schema.get(key), defs, f"{path}[]", seen)
    for key in ("anyOf", "oneOf", "allOf"):
        for sub in schema.get(key, []):
            found += _free_forms(sub, defs, path, seen)
    return found


def test_openapi_describes_every_field_of_every_json_answer() -> None:
    with open(OPENAPI) as f:
        doc = json.load(f)
    defs = doc["components"]["schemas"]
    answers = 0
    free: list[str] = []
    for route, methods in doc["paths"].items():
        for method, op in methods.items():
            for code, response in op.get("responses", {}).items():
                for media, content in response.get("content", {}).items():
                    if "json" not in media or "schema" not in content:
                        continue
                    answers += 1
                    where = f"{method.upper()} {route} {code}"
                    free += [
                        f"{where}: {p}" for p in _free_forms(content["schema"], defs, "", set())
                    ]
    assert answers >= 10
    assert free == []
    plan = defs["PlanResponse"]["properties"]
    assert plan["status"] == {"$ref": "#/components/schemas/PlanStatus"}
    for name, model in [
        ("certificate", "CertificateReport"),
        ("validation", "IntegratorReport"),
        ("metrics", "PlanMetrics"),
        ("details", "PlanDetails"),
    ]:
        assert f"#/components/schemas/{model}" in json.dumps(plan[name]), name
    assert defs["JobStatus"]["properties"]["status"] == {"$ref": "#/components/schemas/JobState"}
    assert set(defs["PlanStatus"]["enum"]) == {x.value for x in s.PlanStatus}
    assert doc["info"]["version"] == s.CONTRACT_VERSION == "1.4.0"


def test_plan_input_takes_every_field_of_a_plan_answer() -> None:
    assert set(s.PlanResponse.model_fields) <= set(s.PlanInput.model_fields)
    assert s.PlanResponse.model_validate(s.PLAN_EXAMPLE).status is s.PlanStatus.OK


# --- A /transform answer, as it is, to /validate and /export through a real server ------------


@pytest.fixture(scope="module")
def base_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    jobs = tmp_path_factory.mktemp("jobs")
    with running_server(pool_size="1", max_time_limit_s="60", jobs_dir=str(jobs)) as url:
        yield url


def test_validate_and_export_accept_a_transform_answer_as_it_is(base_url: str) -> None:
    with httpx.Client(base_url=base_url, timeout=120) as http:
        answer = http.post("/transform", json=POLYGON_TO_LINE)
        assert answer.status_code == 200
        plan = answer.json()
        assert plan["status"] == "ok" and plan["trajectory"] and plan["certificate"]["linear"]
        assert s.PlanResponse.model_validate_json(answer.text).status is s.PlanStatus.OK
        checked = http.post("/validate", json={"request": POLYGON_TO_LINE, "plan": plan})
        assert checked.status_code == 200, checked.text
        report = s.ValidationResponse.model_validate_json(checked.text)
        assert report.ok and report.certificate.ok
        assert report.certificate.linear is not None and report.certificate.linear.ok
        exported = http.post("/export", json={"plan": plan, "format": "json"})
        assert exported.status_code == 200, exported.text
        files = s.ExportResponse.model_validate_json(exported.text).files
        assert json.loads(files["trajectory.json"]) == plan["trajectory"]
        # Strictness stays: a misspelled field of the plan is still refused, by name.
        typo = {**plan, "trajectroy": plan["trajectory"]}
        refused = http.post("/validate", json={"request": POLYGON_TO_LINE, "plan": typo})
        assert refused.status_code == 422
        assert refused.json()["errors"][0]["field"] == "plan.trajectroy"


def test_job_answers_and_result_lines_re_parse(base_url: str) -> None:
    """A job's answers (created, status, list) and every result line, through a real server,
    parse as their models; the statuses are the enums' and the lines are typed plans."""
    lines = [{**linear(EXPLICIT), "id": "pair"}, {**INFEASIBLE, "id": "wall"}]
    with httpx.Client(base_url=base_url, timeout=120) as http:
        created = http.post("/jobs", json={"requests": lines})
        assert created.status_code == 202
        job = s.JobCreated.model_validate_json(created.text)
        assert job.status is s.JobState.QUEUED and job.total == 2
        deadline = time.monotonic() + 120
        while (
            status := s.JobStatus.model_validate_json(http.get(f"/jobs/{job.id}").text)
        ).status not in (
            s.JobState.DONE,
            s.JobState.FAILED,
        ):
            assert time.monotonic() < deadline, status
            time.sleep(0.2)
        assert status.status is s.JobState.DONE
        assert status.counts == {s.PlanStatus.OK: 1, s.PlanStatus.INFEASIBLE: 1}
        listed = s.JobList.model_validate_json(http.get("/jobs").text)
        assert job.id in [j.id for j in listed.jobs]
        results = http.get(f"/jobs/{job.id}/results")
        assert results.headers["content-type"].startswith("application/x-ndjson")
        plans = [s.PlanResponse.model_validate_json(line) for line in results.text.splitlines()]
        assert [(p.id, p.status) for p in plans] == [
            ("pair", s.PlanStatus.OK),
            ("wall", s.PlanStatus.INFEASIBLE),
        ]
        assert plans[0].certificate is not None and plans[0].validation is not None
        assert http.delete(f"/jobs/{job.id}").status_code == 204
