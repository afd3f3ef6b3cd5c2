"""The longest plan the product makes (issue 22 item 4): goals no plan reaches within
``FORMATION_MAX_PLAN_S`` are refused before planning, naming ``target``, with the least time any
plan takes and what to change; below it nothing changes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from api.contract.convert import parse_request
from api.pipeline import run
from api.pipeline.plan_length import DEFAULT_MAX_PLAN_S, ENV, max_plan_s
from planner.errors import InvalidInputError
from tests.servers import running_server
from tests.test_warnings import FAR

ROOT = Path(__file__).resolve().parents[1]

#: The issue's request: a polygon of 1,000 to a Möbius line, at the default limits. The line is
#: 101 km long; the farthest robot travels 50.7 km, at least 50,661 s at 1 m/s. It used to spend
#: its whole 10 s limit in the planners and answer time_limit.
MOBIUS_1000 = {
    "start": {"polygon": {"n": 1000, "radius": 40.0}},
    "target": {"mobius": {"map": "circle_to_line"}},
    "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
}


def test_the_1000_robot_moebius_line_is_refused_up_front_with_the_reason_and_what_to_change(
    tmp_path: Path,
) -> None:
    req = tmp_path / "req.json"
    req.write_text(json.dumps(MOBIUS_1000))
    env = {k: v for k, v in os.environ.items() if k != ENV}
    proc = subprocess.run(
        [sys.executable, "-m", "api.cli", "plan", str(req)],
        cwd=ROOT, capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith("error: target:"), line
    assert "no plan of these goals takes less than 50661 s (14.1 h)" in line
    assert "50660.5 m" in line or "5.066e+04 m" in line
    assert f"longer than {DEFAULT_MAX_PLAN_S:.0f} s are refused before planning" in line
    assert "fewer robots" in line and "robot.max_speed" in line


def test_the_bound_is_a_setting_and_below_it_nothing_changes(monkeypatch) -> None:
    # 700 m at 1 m/s: about 701 s, under the default hour, planned and warned of as before.
    assert run.plan(parse_request(FAR)).status == "ok"
    monkeypatch.setenv(ENV, "600")
    with pytest.raises(InvalidInputError) as info:
        run.plan(parse_request(FAR))
    assert info.value.field == "target"
    assert "longer than 600 s are refused" in str(info.value)
    assert run.goals(parse_request(FAR)).goals  # goals alone are never refused


@pytest.mark.parametrize("raw", ["", "abc", "-5", "0", "nan", "inf"])
def test_a_setting_that_is_not_a_positive_number_is_the_default(monkeypatch, raw: str) -> None:
    monkeypatch.setenv(ENV, raw)
    assert max_plan_s() == DEFAULT_MAX_PLAN_S


def test_the_service_answers_422_naming_target() -> None:
    with running_server(max_plan_s="600") as url:
        resp = httpx.post(f"{url}/transform", json=FAR, timeout=60)
    assert resp.status_code == 422
    problem = resp.json()
    assert resp.headers["content-type"].startswith("application/problem+json")
    assert "target" in json.dumps(problem) and "refused before planning" in json.dumps(problem)
