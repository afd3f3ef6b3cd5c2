"""Warnings a valid plan carries, and where a user sees them: method 1's long lines and any long
plan (planner), ``formation plan`` and ``formation goals`` on stderr (real processes)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from api.contract.convert import parse_request
from api.pipeline import run
from planner.macroscopic import AUTO_MARGIN, LINE_WARNING_RATIO
from planner.transformation import LONG_PLAN_S
from tests.test_cli import formation

ROBOT = {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0}


def line_request(n: int, radius: float) -> dict[str, Any]:
    """Method 1 flattening a regular n-gon of ``radius`` m to a line (s_x inflated "auto")."""
    return {
        "start": {"polygon": {"n": n, "radius": radius}},
        "target": {"macroscopic": {"shaping_radii": ["auto", 0.0]}},
        "robot": ROBOT,
    }


#: Two robots 700 m from their goals at 1 m/s: longer than LONG_PLAN_S whatever the method.
FAR = {
    "start": {"points": [[0.0, 0.0], [1.0, 0.0]]},
    "target": {"points": [[700.0, 0.0], [701.0, 0.0]]},
    "robot": ROBOT,
    "planner": {"assignment": "keep"},
}


def test_method_1_warns_for_an_18_8_m_line_at_n_17() -> None:
    out = run.goals(parse_request(line_request(17, 1.0)))
    span = max(g[0] for g in out.goals) - min(g[0] for g in out.goals)
    assert span == pytest.approx(18.8, abs=0.05)
    assert span > LINE_WARNING_RATIO * 2.0
    (warning,) = out.warnings
    assert "18.8 m long" in warning and "9.4 times the start's diameter (2 m)" in warning
    even = 16 * 2 * ROBOT["radius"] * (1 + AUTO_MARGIN)
    assert f"{even:.3g} m" in warning  # what an evenly spaced line would take
    assert "s_y > 0" in warning  # what to change


def test_method_1_is_quiet_for_a_line_not_much_longer_than_the_start() -> None:
    out = run.goals(parse_request(line_request(6, 1.0)))  # 1.96 m from a 2 m polygon
    assert out.warnings == []
    deflate = {**line_request(10, 1.0), "target": {"macroscopic": {"shaping_radii": [1.5, 0.5]}}}
    assert run.goals(parse_request(deflate)).warnings == []


def test_a_plan_longer_than_ten_minutes_is_warned_of() -> None:
    plan = run.plan(parse_request(FAR))
    assert plan.status == "ok"
    makespan = plan.metrics.makespan
    assert makespan is not None
    assert makespan > LONG_PLAN_S
    (warning,) = plan.warnings
    assert f"{makespan:.0f} s" in warning and f"{makespan / 60:.0f} min" in warning
    assert f"{LONG_PLAN_S:.0f} s" in warning
    # A short plan of the same robots says nothing.
    near = {**FAR, "target": {"points": [[0.0, 5.0], [1.0, 5.0]]}}
    assert run.plan(parse_request(near)).warnings == []


def write(tmp_path: Path, req: dict[str, Any]) -> str:
    path = tmp_path / "req.json"
    path.write_text(json.dumps(req))
    return str(path)


def test_formation_plan_prints_the_warnings_on_stderr(tmp_path: Path) -> None:
    req = write(tmp_path, line_request(17, 1.0))
    shown = formation("plan", req)
    assert shown.returncode == 0, shown.stderr
    plan = json.loads(shown.stdout)
    assert plan["warnings"]
    lines = [line for line in shown.stderr.splitlines() if line.startswith("warning: ")]
    assert lines == [f"warning: {w}" for w in plan["warnings"]]

    for args in (("--out", str(tmp_path / "plan.json")), ("-v",), ("--out", "-")):
        again = formation("plan", req, *args)
        assert again.returncode == 0, again.stderr
        assert lines[0] in again.stderr.splitlines(), args

    quiet = formation("-q", "plan", req)
    assert quiet.returncode == 0 and "warning" not in quiet.stderr

    goals = formation("goals", req)
    assert goals.returncode == 0 and lines[0] in goals.stderr.splitlines()


def test_the_n_200_line_of_3_7_km_and_58_min_is_warned_of_twice(tmp_path: Path) -> None:
    """The issue's example: method 1 flattens 200 robots to a line kilometres long, and the plan
    takes most of an hour; both are said on stderr."""
    request = {**line_request(200, 8.28), "planner": {"time_limit_s": 120.0}}  # ~15 s alone
    shown = formation("plan", write(tmp_path, request))
    assert shown.returncode == 0, shown.stderr
    plan = json.loads(shown.stdout)
    assert plan["status"] == "ok"
    assert plan["metrics"]["makespan"] > 45 * 60
    warnings = [line for line in shown.stderr.splitlines() if line.startswith("warning: ")]
    assert len(warnings) == 2, shown.stderr
    assert "km long" in warnings[0] and "the start's diameter" in warnings[0]
    assert "min" in warnings[1] and f"{LONG_PLAN_S:.0f} s" in warnings[1]
