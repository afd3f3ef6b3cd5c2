"""Schemathesis against the REAL service, generated from the committed contract: no generated
request is ever answered 5xx, every answer has a documented status code and content type, and
every body matches its schema. Bounded (a fixed number of cases per operation); the count of
cases and failures is printed in the test summary."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from tests.servers import running_server

ROOT = Path(__file__).resolve().parent.parent
SCHEMA = schemathesis.openapi.from_path(ROOT / "openapi" / "openapi.json")
#: Cases per operation: enough to find a crash, few enough for the suite's time budget.
CASES_PER_OPERATION = 40
COUNTS = {"cases": 0, "failures": 0}


@pytest.fixture(scope="module")
def base_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    jobs = tmp_path_factory.mktemp("jobs")
    # Small limits, so generated requests hit them instead of planning for minutes.
    with running_server(
        pool_size="2", max_time_limit_s="2", max_robots="60", jobs_dir=str(jobs),
        jobs_max_requests="3", validate_time_limit_s="5", queue_wait_s="20",
    ) as url:  # fmt: skip
        yield url


@SCHEMA.parametrize()
@settings(
    max_examples=CASES_PER_OPERATION,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    derandomize=True,
)
def test_the_service_keeps_its_contract(case: schemathesis.Case, base_url: str) -> None:
    COUNTS["cases"] += 1
    try:
        case.call_and_validate(
            base_url=base_url,
            timeout=60,
            checks=[
                not_a_server_error,
                status_code_conformance,
                content_type_conformance,
                response_schema_conformance,
            ],
        )
    except Exception:
        COUNTS["failures"] += 1
        raise
