"""The largest answer (issue 22 item 3, issue 23 item 3): ``FORMATION_MAX_ANSWER_POSITIONS``
bounds a smooth plan's resampled waypoints and ``/export``'s ``samples.csv`` before anything is
sampled, in the CLI and the service (real processes)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import httpx

from tests.servers import ROOT, started_server

#: Method 2 on a hexagon: a quick smooth plan of a few seconds.
MOBIUS_6 = {
    "start": {"polygon": {"n": 6, "radius": 1.0}},
    "target": {"mobius": {"map": "circle_to_line"}},
    "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
}
LIMIT = "3000"  # robot positions; 500 rows of 6 robots
PROBLEM = "application/problem+json"


def cli(*args: str, limit: str = LIMIT) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "FORMATION_MAX_ANSWER_POSITIONS": limit}
    return subprocess.run(
        [sys.executable, "-m", "api.cli", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip


def _smallest(message: str) -> float:
    found = re.search(r"smallest (?:step|dt) allowed is ([0-9.e+-]+) s", message)
    assert found is not None, message
    return float(found.group(1))


def test_a_sample_dt_past_the_cap_is_refused_naming_the_smallest_step(tmp_path: Path) -> None:
    request = tmp_path / "request.json"
    request.write_text(json.dumps({**MOBIUS_6, "output": {"sample_dt": 0.001}}))
    done = cli("plan", str(request), "--out", str(tmp_path / "plan.json"))
    # Before: no cap, and a 200-robot plan at 0.001 s answered 80 to 140 MB.
    assert done.returncode == 2, done.stderr
    assert "output.sample_dt" in done.stderr and "FORMATION_MAX_ANSWER_POSITIONS" in done.stderr
    step = _smallest(done.stderr)
    # The step it names is allowed, and the answer keeps within the cap.
    request.write_text(json.dumps({**MOBIUS_6, "output": {"sample_dt": step}}))
    done = cli("plan", str(request), "--out", str(tmp_path / "plan.json"))
    assert done.returncode == 0, done.stderr
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert plan["status"] == "ok"
    positions = len(plan["waypoints"]) * len(plan["waypoints"][0])
    assert positions <= int(LIMIT)
    assert plan["details"]["smoothing"]["sample_dt"] <= step


def test_export_dt_past_the_cap_is_413_naming_size_and_limit(tmp_path: Path) -> None:
    request = tmp_path / "request.json"
    request.write_text(json.dumps(MOBIUS_6))
    plan_file = tmp_path / "plan.json"
    assert cli("plan", str(request), "--out", str(plan_file)).returncode == 0
    doc = json.loads(plan_file.read_text())
    plan = {k: doc[k] for k in ("times", "waypoints", "goals", "trajectory")}

    done = cli("export", str(plan_file), "--format", "csv", "--dt", "0.001", "--out", "-")
    assert done.returncode == 2 and "dt" in done.stderr, done.stderr
    assert "FORMATION_MAX_ANSWER_POSITIONS" in done.stderr

    with started_server(cli=True, pool_size="1", max_answer_positions=LIMIT) as server:
        body = {"plan": plan, "format": "csv", "dt": 0.001}
        answer = httpx.post(server.url + "/export", json=body, timeout=60)
        assert answer.status_code == 413, answer.text
        assert answer.headers["content-type"] == PROBLEM
        error = answer.json()["errors"][0]
        assert error["field"] == "dt"
        assert "at most 3000" in error["reason"] and "rows" in error["reason"]
        dt = _smallest(error["reason"])
        answer = httpx.post(server.url + "/export", json={**body, "dt": dt}, timeout=60)
        assert answer.status_code == 200, answer.text
        rows = answer.json()["files"]["samples.csv"].strip().splitlines()[1:]
        assert len(rows) <= int(LIMIT)
        # The same cap on /transform's sample_dt: 422 naming the field.
        answer = httpx.post(
            server.url + "/transform",
            json={**MOBIUS_6, "output": {"sample_dt": 0.001}},
            timeout=60,
        )
        assert answer.status_code == 422, answer.text
        assert answer.json()["errors"][0]["field"] == "output.sample_dt"
