"""The ``formation`` CLI as a real process: goals for every target kind, table1, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests import requests as rq


def formation(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "api.cli", *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=300,
    )


def goals(req: dict, tmp_path: Path) -> dict:
    f = tmp_path / "req.json"
    f.write_text(json.dumps(req))
    out = formation("goals", str(f), "--json")
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.mark.parametrize(
    "req, case",
    [
        (rq.POLYGON_TO_LINE, 4),  # the two robots a quarter turn from the pole stay: case 4
        (rq.MACRO_DEFLATE, 3),
        (rq.ROTATE_CENTROID, 1),
        (rq.ROTATE_PIVOT, 2),
        (rq.EXPLICIT, 1),  # min_sum makes it a translation
        (rq.POLYGON_TARGET, 3),
    ],
)
def test_goals_for_every_target_kind(req, case, tmp_path):
    out = goals(req, tmp_path)
    assert out["case"] == case
    g = np.array(out["goals"])
    n = len(out["assignment"])
    assert g.shape == (n, 2)
    assert sorted(out["assignment"]) == list(range(n))
    assert "times" not in out and "waypoints" not in out
    d = np.linalg.norm(g[:, None] - g[None], axis=2) + np.eye(n) * 1e9
    assert d.min() >= 2 * rq.ROBOT["radius"]


def test_goals_of_an_explicit_target_take_the_cheaper_assignment(tmp_path):
    out = goals(rq.EXPLICIT, tmp_path)
    assert out["assignment"] == [1, 0]
    assert out["goals"] == [[0.0, 2.0], [1.0, 2.0]]


def test_pivot_robot_stays_where_it_is(tmp_path):
    out = goals(rq.ROTATE_PIVOT, tmp_path)
    from planner.formation import Formation

    np.testing.assert_allclose(out["goals"][2], Formation(5, 1.0).positions()[2], atol=1e-12)


def test_table1_json_reproduces_15_cells_and_states_its_assumption():
    out = formation("table1", "--json")
    assert out.returncode == 0, out.stderr
    t = json.loads(out.stdout)
    assert t["agree"] >= 15 and len(t["cells"]) == 16
    assert t["robot_radius"] == 0.075 and t["formation_radius"] == 1.0
    assert "2R" in t["assumption"]


def test_table1_depends_on_the_robot_size():
    big = json.loads(formation("table1", "--json", "--robot-radius", "0.3").stdout)
    assert big["agree"] < 15


@pytest.mark.parametrize("req, field", rq.INVALID, ids=[f for _, f in rq.INVALID])
def test_bad_input_is_one_line_naming_the_field(req, field):
    out = formation("goals", "-", stdin=json.dumps(req))
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith(f"error: {field}"), lines[0]
    assert "Traceback" not in out.stderr


def test_malformed_json_and_missing_file():
    out = formation("goals", "-", stdin="{not json")
    assert out.returncode == 2 and "not valid JSON" in out.stderr
    out = formation("goals", "/nonexistent/req.json")
    assert out.returncode == 2 and "cannot read" in out.stderr


def test_nan_in_a_request_file_is_refused():
    out = formation(
        "goals", "-", stdin='{"start": {"points": [[0, 0], [NaN, 1]]}, "target": {"mobius": {}}}'
    )
    assert out.returncode == 2
    assert out.stderr.startswith("error: start.points[1][0]")


def test_plan_writes_a_certified_plan(tmp_path):
    f = tmp_path / "req.json"
    f.write_text(json.dumps(rq.POLYGON_TO_LINE))
    plan_file = tmp_path / "plan.json"
    out = formation("plan", str(f), "--out", str(plan_file))
    assert out.returncode == 0, out.stderr
    plan = json.loads(plan_file.read_text())
    assert plan["status"] == "ok" and plan["validation"]["ok"]
    w = np.array(plan["waypoints"])
    assert w.shape == (len(plan["times"]), 6, 2)
    np.testing.assert_allclose(w[-1], plan["goals"])


def test_a_closed_pipe_is_not_a_traceback(tmp_path):
    f = tmp_path / "req.json"
    # Large enough (hundreds of kB of waypoints) to overflow the pipe's buffer.
    f.write_text(json.dumps(rq.request(rq.polygon(60, 6.0), {"mobius": {}})))
    proc = subprocess.Popen(
        [sys.executable, "-m", "api.cli", "plan", str(f)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.read(10)
    proc.stdout.close()  # like `| head -c 10`
    err = proc.stderr.read()
    proc.wait(timeout=120)
    assert "Traceback" not in err


def test_validate_checks_a_hand_edited_plan_with_the_certificate_too(tmp_path):
    req = tmp_path / "req.json"
    req.write_text(json.dumps(rq.EXPLICIT))
    plan_file = tmp_path / "plan.json"
    assert formation("plan", str(req), "--out", str(plan_file)).returncode == 0
    ok = formation("validate", str(req), str(plan_file))
    assert ok.returncode == 0, ok.stderr
    report = json.loads(ok.stdout)
    assert report["ok"] and report["certificate"]["ok"]

    # Stretch the time scale by 1.2: slower everywhere (speed fine), but then squeeze the last
    # segment so the robots brake harder than max_accel allows. Only the certificate sees that.
    plan = json.loads(plan_file.read_text())
    plan.pop("trajectory", None)  # a hand-edited waypoint plan, judged as linear motion
    t = [1.2 * x for x in plan["times"]]
    t[-1] = t[-2] + 0.3 * (t[-1] - t[-2])
    plan["times"] = t
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(plan))
    bad = formation("validate", str(req), str(edited))
    assert bad.returncode == 1
    report = json.loads(bad.stdout)
    assert any("acceleration" in v for v in report["certificate"]["violations"])

    missing = tmp_path / "missing.json"
    missing.write_text(json.dumps({"times": plan["times"]}))
    out = formation("validate", str(req), str(missing))
    assert out.returncode == 2 and out.stderr.startswith("error: plan.waypoints")


def test_a_self_intersecting_obstacle_exits_2_naming_it(tmp_path) -> None:
    import json as _json
    import subprocess as _sp
    import sys as _sys

    star = [[0, 3], [-1.7634, -2.4271], [2.8532, 0.9271], [-2.8532, 0.9271], [1.7634, -2.4271]]
    req = {
        "start": {"points": [[0, 2.4], [10, 0]]},
        "target": {"points": [[0, 2.4], [10, 2]]},
        "robot": {"radius": 0.05, "max_speed": 1.0, "max_accel": 2.0},
        "obstacles": [{"polygon": star}],
        "planner": {"assignment": "keep"},
    }
    path = tmp_path / "star.json"
    path.write_text(_json.dumps(req))
    run = _sp.run(
        [_sys.executable, "-m", "api.cli", "plan", str(path)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert run.returncode == 2
    assert "obstacles[0].polygon" in run.stderr and "self-intersect" in run.stderr
    assert "Traceback" not in run.stderr
