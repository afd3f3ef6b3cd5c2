"""The one planning pool and the one error table: exceptions cross the process boundary as
themselves (fields and solver status kept), time limits stop the worker, a dead worker fails only
its own call, and every exception has exactly one answer."""

from __future__ import annotations

import asyncio
import math
import os
import signal
import time

import numpy as np
import pytest
from pebble import ProcessExpired

from api.contract.convert import json_safe, parse_request
from api.pipeline.errors import (
    TABLE,
    UNEXPECTED,
    InternalError,
    LimitExceededError,
    MalformedBodyError,
    PoolUnavailableError,
    StorageError,
    answer_for,
)
from api.pipeline.pool import PlanningPool
from api.pipeline.run import plan
from planner.errors import (
    InfeasibleError,
    InvalidInputError,
    PlannerError,
    SolverError,
    TimeLimitError,
    UnavailableError,
)
from tests.requests import POLYGON_TO_LINE, polygon, request


@pytest.fixture(scope="module")
def pool():
    p = PlanningPool(1)
    yield p
    p.shutdown()


def run(pool: PlanningPool, fn, payload, timeout_s: float = 30.0, queue_wait_s: float = 30.0):
    value, waited = asyncio.run(pool.run(fn, payload, timeout_s, queue_wait_s))
    assert waited >= 0.0
    return value


def test_a_plan_crosses_the_process_boundary(pool: PlanningPool) -> None:
    out = run(pool, plan, parse_request(POLYGON_TO_LINE))
    assert out.status == "ok"
    assert np.asarray(out.waypoints).shape[1:] == (6, 2)


def test_invalid_input_crosses_the_process_boundary(pool: PlanningPool) -> None:
    # Valid for the schema, invalid for the planner (the polygon's own robots are too close).
    bad = parse_request(request(polygon(60, 0.5), {"mobius": {}}))
    with pytest.raises(InvalidInputError) as info:
        run(pool, plan_raising, bad)
    assert info.value.field == "start"
    assert "closer than 2R" in info.value.reason


def plan_raising(req):  # a module-level function: it must pickle to reach the worker
    from api.contract.convert import request_from_schema
    from planner.transformation import resolve_goals

    return resolve_goals(request_from_schema(req))


def _raise(exc: BaseException) -> None:
    raise exc


@pytest.mark.parametrize(
    "exc",
    [
        InvalidInputError("start.points[1]", "bad"),
        InfeasibleError("target", "no room"),
        SolverError("osqp", "primal infeasible", "osqp failed"),
        TimeLimitError("out of time"),
        LimitExceededError("planner.time_limit_s", "at most 60 s"),
    ],
)
def test_planner_exceptions_arrive_as_themselves(pool: PlanningPool, exc: Exception) -> None:
    with pytest.raises(type(exc)) as info:
        run(pool, _raise, exc)
    assert str(info.value) == str(exc)
    for attribute in ("field", "reason", "solver", "solver_status"):
        if hasattr(exc, attribute):
            assert getattr(info.value, attribute) == getattr(exc, attribute)


def test_an_unexpected_exception_arrives_as_an_internal_error_with_an_id(
    pool: PlanningPool,
) -> None:
    with pytest.raises(InternalError) as info:
        run(pool, _raise, KeyError("x"))
    assert len(info.value.error_id) == 12
    assert info.value.summary == "KeyError"
    assert answer_for(info.value).http_status == 500


def test_time_limit_stops_the_worker_and_the_pool_recovers(pool: PlanningPool) -> None:
    started = time.monotonic()
    with pytest.raises(TimeLimitError):
        run(pool, time.sleep, 30.0, timeout_s=0.5)
    assert time.monotonic() - started < 10  # the 30 s sleep was stopped, not waited for
    assert run(pool, abs, -2) == 2


def test_a_dead_worker_fails_only_its_own_call(pool: PlanningPool) -> None:
    with pytest.raises(PoolUnavailableError):
        run(pool, os._exit, 3)
    assert run(pool, abs, -5) == 5


def sigint_blocked(_: object) -> bool:
    """In a worker: is SIGINT in this process's blocked mask (from its start on)?"""
    with open("/proc/self/status") as status:
        mask = next(line.split()[1] for line in status if line.startswith("SigBlk:"))
    return bool(int(mask, 16) >> (signal.SIGINT - 1) & 1)


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux's /proc")
def test_no_worker_ever_takes_a_ctrl_c_even_one_respawned(pool: PlanningPool) -> None:
    # Issue 22 item 10: a terminal's Ctrl-C reaches every process of the foreground group. A
    # worker respawned after a timed-out call (or a death) started with SIGINT at its default and
    # printed a traceback header while importing; every worker now starts with it blocked.
    assert run(pool, sigint_blocked, None)
    with pytest.raises(TimeLimitError):
        run(pool, time.sleep, 30.0, timeout_s=0.5)
    assert run(pool, sigint_blocked, None)  # the worker started after the time-out
    with pytest.raises(PoolUnavailableError):
        run(pool, os._exit, 3)
    assert run(pool, sigint_blocked, None)  # and after a death
    # the parent still answers Ctrl-C: only pebble's threads block it, not this one
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, set())


def test_a_call_no_worker_starts_in_time_is_withdrawn(pool: PlanningPool) -> None:
    async def scenario() -> list[object]:
        busy = asyncio.ensure_future(pool.run(time.sleep, 2.0, 30.0, 30.0))
        await asyncio.sleep(0.3)
        queued = asyncio.ensure_future(pool.run(abs, -7, 30.0, 0.5))
        return await asyncio.gather(busy, queued, return_exceptions=True)

    busy, queued = asyncio.run(scenario())
    assert isinstance(busy, tuple) and busy[0] is None
    assert isinstance(queued, PoolUnavailableError)
    assert answer_for(queued).retry_after_s is not None


def test_json_safe() -> None:
    out = json_safe({"a": math.nan, "b": [np.float64(1.5), math.inf], "c": np.arange(2)})
    assert out == {"a": None, "b": [1.5, None], "c": [0, 1]}


def test_the_error_table_answers_every_kind_once() -> None:
    assert answer_for(InvalidInputError("f", "r")).http_status == 422
    assert answer_for(MalformedBodyError("body", "r")).http_status == 400
    assert answer_for(LimitExceededError("f", "r")).http_status == 413
    assert answer_for(InfeasibleError("f", "r")).as_plan
    assert answer_for(TimeLimitError("t")).status == "time_limit"
    assert answer_for(SolverError("osqp", "x")).status == "solver_error"
    assert answer_for(PlannerError("p")).http_status == 422
    assert answer_for(ProcessExpired("died")).retry_after_s is not None
    assert answer_for(KeyError("bug")) is UNEXPECTED
    assert UNEXPECTED.http_status == 500
    # A client error never answers 5xx, and a server failure never blames the client.
    server_side = (
        SolverError,
        TimeLimitError,
        PoolUnavailableError,
        ProcessExpired,
        InternalError,
        StorageError,  # the job store's disk or file
        UnavailableError,  # an optional extra (rotorpy) this server lacks
    )
    for cls, answer in TABLE.items():
        assert (answer.http_status >= 500) == issubclass(cls, server_side), cls
