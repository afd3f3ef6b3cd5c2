"""The planning pool and the error plumbing of api.pipeline.errors: planner exceptions survive the
process boundary, time limits are answered, the error table is the single mapping."""

from __future__ import annotations

import asyncio
import math
import time
from concurrent.futures.process import BrokenProcessPool

import numpy as np
import pytest

from api.pipeline.errors import (
    ERROR_TABLE,
    UNEXPECTED,
    json_safe,
    mapping_for,
    run_captured,
    unwrap,
)
from api.pipeline.run import run_request
from api.service.app import PlanningPool
from planner.errors import (
    InfeasibleError,
    InvalidInputError,
    PlannerError,
    SolverError,
    TimeLimitError,
)
from tests.requests import POLYGON_TO_LINE, polygon, request


@pytest.fixture(scope="module")
def pool():
    p = PlanningPool(1)
    yield p
    p.shutdown()


def test_invalid_input_crosses_the_process_boundary(pool: PlanningPool) -> None:
    bad = request(polygon(6, -1.0), {"mobius": {}})
    with pytest.raises(InvalidInputError) as info:
        asyncio.run(pool.run(run_request, bad, 30.0))
    assert info.value.field == "start.polygon.radius"


def test_a_plan_crosses_the_process_boundary(pool: PlanningPool) -> None:
    plan = asyncio.run(pool.run(run_request, POLYGON_TO_LINE, 30.0))
    assert plan["status"] == "ok"
    assert np.asarray(plan["waypoints"]).shape[1:] == (6, 2)


def test_time_limit_raises_and_the_pool_recovers(pool: PlanningPool) -> None:
    with pytest.raises(TimeLimitError):
        asyncio.run(pool.run(time.sleep, 3.0, 0.2))
    # The only worker was stuck, so the pool was replaced and answers at once.
    assert asyncio.run(pool.run(abs, -2, 30.0)) == 2


@pytest.mark.parametrize(
    "exc",
    [
        InvalidInputError("start.points[1]", "bad"),
        InfeasibleError("target", "no room"),
        SolverError("osqp", "primal infeasible", "osqp failed"),
        TimeLimitError("out of time"),
    ],
)
def test_captured_errors_are_rebuilt(exc: PlannerError) -> None:
    def boom(_: object) -> None:
        raise exc

    outcome = run_captured(boom, None)
    assert outcome[0] == "error"
    with pytest.raises(type(exc)) as info:
        unwrap(outcome)
    assert str(exc) in str(info.value)
    if hasattr(exc, "field"):
        assert info.value.field == exc.field  # type: ignore[attr-defined]


def test_unexpected_worker_errors_are_rebuilt() -> None:
    def boom(_: object) -> None:
        raise KeyError("x")

    with pytest.raises(Exception, match="KeyError"):
        unwrap(run_captured(boom, None))


def test_json_safe() -> None:
    out = json_safe({"a": math.nan, "b": [np.float64(1.5), math.inf], "c": np.arange(2)})
    assert out == {"a": None, "b": [1.5, None], "c": [0, 1]}


def test_error_table() -> None:
    assert mapping_for(InvalidInputError("f", "r")).http_status == 422
    assert mapping_for(InfeasibleError("f", "r")).plan_status == "infeasible"
    assert mapping_for(SolverError("s", "x")).plan_status == "solver_error"
    assert mapping_for(TimeLimitError()).plan_status == "time_limit"
    assert mapping_for(PlannerError()).http_status == 422
    assert mapping_for(BrokenProcessPool()).http_status == 503
    assert mapping_for(ValueError()) is UNEXPECTED
    assert all(m.http_status != 500 for m in [*ERROR_TABLE.values(), UNEXPECTED])
