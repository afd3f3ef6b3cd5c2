"""The one retry loop of the batch engines (api.jobs.runners.InFlight, which PoolRunner and the
service's job scheduler both use): a request whose worker dies is planned again, up to
MAX_RETRIES more times, then given up as an ``error`` line; the other requests go on."""

from __future__ import annotations

import concurrent.futures as cf
from collections.abc import Callable
from typing import Any

from pebble import ProcessExpired

from api.contract import schemas as s
from api.contract.convert import parse_request
from api.jobs.runners import MAX_RETRIES, InFlight, PoolRunner
from tests.requests import EXPLICIT


class DyingPool:
    """A pool whose worker dies on the first ``deaths[time_limit_s]`` calls of a request (the
    request is told apart by its time limit), then plans it in this process."""

    size = 1

    def __init__(self, deaths: dict[float, int]) -> None:
        self.deaths = dict(deaths)
        self.calls: list[float] = []

    def submit(
        self, fn: Callable[[s.TransformRequest], s.PlanResponse], payload: s.TransformRequest,
        timeout_s: float,
    ) -> cf.Future[s.PlanResponse]:  # fmt: skip
        key = payload.planner.time_limit_s
        self.calls.append(key)
        future: cf.Future[s.PlanResponse] = cf.Future()
        if self.deaths.get(key, 0) > 0:
            self.deaths[key] -= 1
            future.set_exception(ProcessExpired("Abnormal termination", code=-9))
        else:
            future.set_result(fn(payload))
        return future

    def shutdown(self) -> None:
        pass


def request(time_limit_s: float) -> s.TransformRequest:
    data: dict[str, Any] = {**EXPLICIT, "planner": {**EXPLICIT["planner"]}}
    data["planner"].update(time_limit_s=time_limit_s, smoothness="linear")
    return parse_request(data)


def test_a_request_whose_worker_dies_is_retried_then_given_up_and_the_rest_go_on() -> None:
    pool = DyingPool({5.0: 1, 6.0: MAX_RETRIES + 5})
    jobs = [("once", request(5.0)), ("always", request(6.0)), ("never", request(7.0))]
    results = dict(PoolRunner(pool).run(jobs))  # type: ignore[arg-type]
    assert results["once"].status == "ok"
    assert results["never"].status == "ok"
    assert results["always"].status == "error"
    assert "worker process died" in (results["always"].reason or "")
    # The first try and MAX_RETRIES more for the one that always dies, two for the one that
    # died once, one for the rest.
    assert pool.calls.count(6.0) == 1 + MAX_RETRIES
    assert pool.calls.count(5.0) == 2
    assert pool.calls.count(7.0) == 1


def test_in_flight_keeps_its_tags_and_cancels_by_tag() -> None:
    calls: InFlight[str] = InFlight(DyingPool({5.0: 1}))
    calls.submit("a", request(5.0))
    calls.submit("b", request(7.0))
    assert len(calls) == 2
    first = calls.finished(calls.futures())
    assert [tag for tag, _ in first] == ["b"]  # "a" died and is in flight again
    assert len(calls) == 1
    again = calls.finished(calls.futures())
    assert [(tag, out.status) for tag, out in again] == [("a", "ok")]
    assert len(calls) == 0
    assert calls.finished({cf.Future()}) == []  # a future that is not one of its calls
    calls.submit("c", request(7.0))
    assert calls.cancel(lambda tag: tag == "x") == 0 and len(calls) == 1
    calls.cancel()
    assert len(calls) == 0
