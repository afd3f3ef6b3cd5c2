"""Export for a fleet: the format registry; take-off and landing (vertical, above each start and
goal, rest to rest, within the limits, certified with the plan); absolute or relative
coordinates; an output folder that holds exactly this plan's files; plans that are not ok or
not certified refused unless forced; altitude and take-off height positive; the Crazyswarm2
script in docs/ compiles. Files are read back as Crazyswarm reads them (tests/test_export.py's
evaluator)."""

from __future__ import annotations

import json
import subprocess
import sys
import typing
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from api.contract import schemas as s
from api.contract.convert import parse_model, parse_request, trajectory_from_schema
from api.export import FORMATS
from api.export.vertical import LAND_HEIGHT
from api.pipeline import run
from api.pipeline.export import export as export_plan
from planner.errors import InvalidInputError
from tests.test_export import assert_vertical_climb, evaluate, read_robots

ROOT = Path(__file__).resolve().parents[1]
R, V_MAX, A_MAX = 0.1, 1.0, 2.0
#: Three robots forward past each other: a quick plan.
REQUEST: dict[str, Any] = {
    "start": {"points": [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]]},
    "target": {"points": [[1.0, 1.0], [0.5, 1.0], [0.0, 1.0]]},
    "robot": {"radius": R, "max_speed": V_MAX, "max_accel": A_MAX},
    "planner": {"assignment": "keep"},
}


@cache
def plan_doc() -> dict[str, Any]:
    out = run.plan(parse_request(REQUEST))
    assert out.status == "ok" and out.trajectory is not None
    return typing.cast(dict[str, Any], json.loads(out.model_dump_json()))


def fields(doc: dict[str, Any]) -> dict[str, Any]:
    return {k: doc[k] for k in ("times", "waypoints", "goals", "trajectory")}


def export(doc: dict[str, Any], **options: Any) -> s.ExportResponse:
    return export_plan(parse_model({"plan": fields(doc), **options}, s.ExportRequest))


def test_every_registered_format_is_in_the_contract_and_writes_its_own_names() -> None:
    assert set(FORMATS) == {"crazyswarm", "csv", "json"}
    contract = s.ExportRequest.model_json_schema()["properties"]["format"]["enum"]
    assert set(contract) == set(FORMATS)
    for name, fmt in FORMATS.items():
        out = export(plan_doc(), format=name)
        assert out.files and all(any(Path(f).match(p) for p in fmt.patterns) for f in out.files), (
            name,
            list(out.files),
        )


def test_takeoff_and_landing_climb_and_descend_vertically_within_the_limits() -> None:
    doc = plan_doc()
    trajectory = trajectory_from_schema(s.TrajectorySpec.model_validate(doc["trajectory"]))
    out = export(doc, altitude=1.0, takeoff=0.3, land=True, request=REQUEST)
    assert out.certificate is not None and out.certificate.ok
    robots = read_robots(out.files)
    assert out.pieces == robots[0].shape[0]
    ends = trajectory.evaluate(trajectory.times[[0, -1]])
    for i, rows in enumerate(robots):
        climb, descent = rows[:1], rows[-1:]
        assert_vertical_climb(climb, ends[0, i], (0.3, 1.0), (V_MAX, A_MAX), atol=1e-12)
        _, p = evaluate(descent)
        np.testing.assert_allclose(p[:, :2], np.broadcast_to(ends[1, i], (len(p), 2)), atol=1e-9)
        assert p[0, 2] == pytest.approx(1.0) and p[-1, 2] == pytest.approx(0.3)
        # The plan itself flies at the altitude, between them.
        _, p = evaluate(rows[1:-1])
        np.testing.assert_allclose(p[:, 2], 1.0)
    total = sum(float(r[0]) for r in robots[0])
    assert out.duration == pytest.approx(total) and out.duration > out.makespan
    # Without a take-off height the landing ends at LAND_HEIGHT.
    out = export(doc, land=True, request=REQUEST)
    _, p = evaluate(read_robots(out.files)[0][-1:])
    assert p[-1, 2] == pytest.approx(LAND_HEIGHT)


def test_relative_coordinates_start_at_zero_and_are_the_absolute_ones_shifted() -> None:
    doc = plan_doc()
    absolute = read_robots(export(doc, takeoff=0.3, request=REQUEST).files)
    relative = read_robots(export(doc, takeoff=0.3, relative=True, request=REQUEST).files)
    for a, r in zip(absolute, relative, strict=True):
        _, pa = evaluate(a)
        _, pr = evaluate(r)
        np.testing.assert_allclose(pr[0, :3], 0.0, atol=1e-12)
        np.testing.assert_allclose(pr[:, :3], pa[:, :3] - pa[0, :3], atol=1e-9)


def test_a_plan_not_ok_or_not_certified_is_refused_unless_forced() -> None:
    doc = plan_doc()
    # The same trajectory judged for robots of 0.3 m: it does not keep 2R.
    bigger = {**REQUEST, "robot": {**REQUEST["robot"], "radius": 0.2}}
    with pytest.raises(InvalidInputError) as err:
        export(doc, request=bigger)
    assert err.value.field == "plan" and "force" in err.value.reason
    forced = export(doc, request=bigger, force=True)
    assert forced.files and any("force" in w for w in forced.warnings)
    assert forced.certificate is not None and not forced.certificate.ok


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"altitude": -1.0}, "altitude"),
        ({"altitude": 0.0}, "altitude"),
        ({"takeoff": 0.0, "request": REQUEST}, "takeoff"),
        ({"takeoff": -0.2, "request": REQUEST}, "takeoff"),
        ({"takeoff": 1.0, "altitude": 1.0, "request": REQUEST}, "takeoff"),
        ({"takeoff": 0.3}, "request"),
        ({"land": True}, "request"),
        ({"format": "csv", "takeoff": 0.3, "request": REQUEST}, "takeoff"),
        ({"format": "json", "relative": True}, "relative"),
    ],
)
def test_bad_heights_and_options_are_refused_naming_the_field(
    options: dict[str, Any], field: str
) -> None:
    with pytest.raises(InvalidInputError) as err:
        export(plan_doc(), **options)
    assert err.value.field == field


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "api.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_cli_folder_holds_exactly_this_plans_files_and_refuses_a_bad_plan(tmp_path: Path) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(plan_doc()))
    request = tmp_path / "request.json"
    request.write_text(json.dumps(REQUEST))
    out = tmp_path / "cf"
    out.mkdir()
    for i in range(10):  # an older, larger export
        (out / f"robot_{i:03d}.csv").write_text("old\n")
    (out / "samples.csv").write_text("old\n")
    (out / "notes.txt").write_text("mine\n")
    done = cli("export", str(plan), "--out", str(out), "--request", str(request),
               "--takeoff", "0.3", "--land")  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "removed 8 older file(s)" in done.stdout
    names = sorted(p.name for p in out.iterdir())
    assert names == ["notes.txt", "robot_000.csv", "robot_001.csv", "robot_002.csv"]

    bad = {**plan_doc(), "status": "not_certified"}
    plan.write_text(json.dumps(bad))
    done = cli("export", str(plan), "--out", str(tmp_path / "x"))
    assert done.returncode == 2 and "plan.status" in done.stderr and "--force" in done.stderr
    assert not (tmp_path / "x").exists()
    done = cli("export", str(plan), "--out", str(tmp_path / "x"), "--force")
    assert done.returncode == 0, done.stderr
    done = cli("export", str(plan), "--out", str(tmp_path / "y"), "--altitude", "-1", "--force")
    assert done.returncode == 2 and "altitude" in done.stderr


def test_post_export_takes_off_and_lands() -> None:
    from fastapi.testclient import TestClient

    from api.service.app import create_app
    from api.service.settings import Settings

    with TestClient(create_app(Settings(pool_size=1))) as client:
        body = {"plan": fields(plan_doc()), "takeoff": 0.3, "land": True, "request": REQUEST}
        out = client.post("/export", json=body)
        assert out.status_code == 200, out.text
        assert out.json()["pieces"] == read_robots(out.json()["files"])[0].shape[0]
        refused = client.post("/export", json={"plan": fields(plan_doc()), "altitude": 0})
        assert refused.status_code == 422 and "altitude" in refused.text


def test_the_crazyswarm2_script_in_docs_compiles() -> None:
    source = (ROOT / "docs" / "crazyswarm2_fly.py").read_text()
    compile(source, "docs/crazyswarm2_fly.py", "exec")  # a SyntaxError fails the test
    assert "relative=False" in source and "takeoff" in source and "land(" in source
