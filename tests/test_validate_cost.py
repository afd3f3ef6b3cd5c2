"""``/validate`` costs what the plan moves (issue 23 item 11): 100,000 identical rows kept a
planning process busy for about 60 s, then a 413. Runs of repeated rows are cut to their ends,
which is the same plan as a function of time."""

from __future__ import annotations

import json

import httpx
import numpy as np

from api.pipeline.validate import without_repeats
from planner.problem import Plan
from tests.servers import running_server

ROBOT = {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0}


def _at(plan: Plan, t: np.ndarray) -> np.ndarray:
    """Positions (T, N, 2) of a linear plan at times ``t``."""
    out = np.empty((t.size, *plan.positions.shape[1:]))
    for i in range(plan.positions.shape[1]):
        for d in range(2):
            out[:, i, d] = np.interp(t, plan.times, plan.positions[:, i, d])
    return out


def test_repeated_rows_are_cut_to_their_ends_and_the_plan_is_the_same() -> None:
    rng = np.random.default_rng(3)
    moves = rng.normal(size=(6, 3, 2))
    rows = [moves[0]] * 5 + [moves[1]] + [moves[2]] * 4 + [moves[3], moves[4]] + [moves[5]] * 3
    plan = Plan(times=np.cumsum(rng.uniform(0.1, 1.0, len(rows))), positions=np.array(rows))
    cut = without_repeats(plan)
    assert cut.positions.shape[0] == 2 + 1 + 2 + 2 + 2  # each run's first and last rows
    t = np.linspace(plan.times[0], plan.times[-1], 2001)
    np.testing.assert_array_equal(_at(cut, t), _at(plan, t))
    assert without_repeats(cut).positions.shape == cut.positions.shape


def test_100000_identical_rows_validate_within_a_short_limit(tmp_path) -> None:
    request = {"start": {"points": [[0, 0], [1, 0]]}, "target": {"points": [[0, 0], [1, 0]]},
               "robot": ROBOT}  # fmt: skip
    rows = 100_000
    plan = {"times": [0.01 * k for k in range(rows)], "waypoints": [[[0, 0], [1, 0]]] * rows}
    body = json.dumps({"request": request, "plan": plan})
    settings = {"pool_size": "1", "validate_time_limit_s": "10", "jobs_dir": str(tmp_path)}
    with running_server(**settings) as url:
        answer = httpx.post(
            url + "/validate", content=body, timeout=120,
            headers={"content-type": "application/json"},
        )  # fmt: skip
    # Before: the check ran past FORMATION_VALIDATE_TIME_LIMIT_S and answered 413.
    assert answer.status_code == 200, answer.text[:500]
    report = answer.json()
    assert report["ok"] and report["certificate"]["ok"], report
