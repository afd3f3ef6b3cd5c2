"""Export (api.export, ``formation export``, ``POST /export``): Crazyswarm CSVs read back the way
Crazyswarm reads them and evaluated by an evaluator written here (Horner's rule on ascending
coefficients, as ``uav_trajectory.Polynomial.eval``), then checked independently against the
plan's trajectory: positions, velocity continuity at every joint, both limits and pairwise
separation at dense samples; the piece limit warning and the certified refit; the sampled CSV
and JSON; the CLI through real processes."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from api.contract import schemas as s
from api.contract.convert import parse_model, parse_request, trajectory_from_schema
from api.export.crazyswarm import (
    CRAZYFLIE_MAX_PIECES,
    HEADER,
    POLY4D_BYTES,
    at_least_two_pieces,
    crazyswarm_files,
)
from api.export.samples import COLUMNS, grid, sample_rows
from api.pipeline import run
from api.pipeline.export import export as export_plan
from bench.smooth_bench import antipodal_swap, corridor
from planner.errors import InfeasibleError, InvalidInputError
from planner.problem import Plan, Problem, RobotLimits
from planner.smooth import Trajectory, rest_to_rest_plan

ROBOT = {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0}
R, V_MAX, A_MAX = 0.1, 1.0, 2.0
REL = 1e-6
DENSE = 400  # samples per piece
ROOT = Path(__file__).resolve().parents[1]

#: Method 2 on a hexagon: a quick plan.
MOBIUS_6 = {
    "start": {"polygon": {"n": 6, "radius": 1.0}},
    "target": {"mobius": {"map": "circle_to_line"}},
    "robot": dict(ROBOT),
}
#: Two robots side by side, straight ahead: rest to rest, one piece.
SIDE_BY_SIDE = {
    "start": {"points": [[0.0, 0.0], [1.0, 0.0]]},
    "target": {"points": [[0.0, 2.0], [1.0, 2.0]]},
    "robot": dict(ROBOT),
}


def request_of(name: str) -> dict[str, Any]:
    return {
        "mobius6": MOBIUS_6,
        "antipodal": antipodal_swap(8),
        "corridor": corridor(6),
    }[name]


@cache
def plan_doc(name: str) -> dict[str, Any]:
    """The pipeline's plan response (as JSON) of a named request: ok, with a trajectory."""
    out = run.plan(parse_request(request_of(name)))
    assert out.status == "ok", out.reason
    assert out.trajectory is not None
    return json.loads(out.model_dump_json())


@cache
def constructed_doc(name: str) -> dict[str, Any]:
    """:func:`plan_doc` with ``auto`` smoothing kept to its constructions (the curve optimiser
    finds nothing): the corridor's blends have more pieces than a Crazyflie holds, where the
    optimiser's curve would fit."""
    import planner.smooth.smoothing as smoothing

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(smoothing, "optimise_curve", lambda *args, **kwargs: None)
        out = run.plan(parse_request(request_of(name)))
    assert out.status == "ok", out.reason
    assert out.trajectory is not None
    return json.loads(out.model_dump_json())


def trajectory_of(doc: dict[str, Any]) -> Trajectory:
    return trajectory_from_schema(s.TrajectorySpec.model_validate(doc["trajectory"]))


def export(doc: dict[str, Any], **options: Any) -> s.ExportResponse:
    plan = {k: doc[k] for k in ("times", "waypoints", "goals", "trajectory")}
    return export_plan(parse_model({"plan": plan, **options}, s.ExportRequest))


# --- the evaluator (written here, as Crazyswarm evaluates) ------------------------------------


def loadcsv(text: str) -> np.ndarray:
    """What ``uav_trajectory.Trajectory.loadcsv`` reads: rows (P, 33) after one header row."""
    return np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)


def horner(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Ascending coefficients ``p`` at times ``t``, Horner's rule as Crazyswarm's Polynomial."""
    x = np.zeros_like(t)
    for c in p[::-1]:
        x = x * t + c
    return x


def derivative(p: np.ndarray) -> np.ndarray:
    return np.array([(i + 1) * p[i + 1] for i in range(len(p) - 1)])


def evaluate(rows: np.ndarray, order: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Dense (times (M,), values (M, 4)) of x, y, z, yaw (their ``order``-th derivative), from
    the CSV rows; each piece sampled on [0, duration] in its local time."""
    times, values = [], []
    start = 0.0
    for row in rows:
        duration = row[0]
        tau = np.linspace(0.0, duration, DENSE)
        axes = [row[1 + 8 * a : 9 + 8 * a] for a in range(4)]
        for _ in range(order):
            axes = [derivative(p) for p in axes]
        times.append(start + tau)
        values.append(np.stack([horner(p, tau) for p in axes], axis=1))
        start += duration
    return np.concatenate(times), np.concatenate(values)


def assert_vertical_climb(
    rows: np.ndarray,
    xy: np.ndarray,
    heights: tuple[float, float],
    limits: tuple[float, float],
    atol: float = 0.0,
) -> None:
    """The CSV ``rows`` climb straight up above ``xy`` from ``heights[0]`` to ``heights[1]``,
    rest to rest, within the speed and acceleration ``limits`` (a take-off)."""
    _, p = evaluate(rows)
    np.testing.assert_allclose(p[:, :2], np.broadcast_to(xy, (len(p), 2)), atol=atol)
    assert p[0, 2] == pytest.approx(heights[0]) and p[-1, 2] == pytest.approx(heights[1])
    assert np.all(np.diff(p[:, 2]) >= 0)
    _, v = evaluate(rows, 1)
    _, a = evaluate(rows, 2)
    assert abs(v[0, 2]) < 1e-12 and abs(v[-1, 2]) < 1e-9  # rest to rest
    assert np.abs(v[:, 2]).max() <= limits[0] * (1 + 1e-6)
    assert np.abs(a[:, 2]).max() <= limits[1] * (1 + 1e-6)


def read_robots(files: dict[str, str]) -> list[np.ndarray]:
    names = sorted(files)
    for name in names:
        assert files[name].splitlines()[0] == HEADER
    return [loadcsv(files[name]) for name in names]


# --- Crazyswarm CSV ----------------------------------------------------------------------------


def test_header_and_memory_limit() -> None:
    assert HEADER.split(",")[:2] == ["Duration", "x^0"]
    assert HEADER.split(",")[-1] == "yaw^7" and len(HEADER.split(",")) == 33
    # crazyflie-firmware: 4096 bytes of trajectory memory, poly4d = 4 x 8 floats + duration.
    assert POLY4D_BYTES == 132 and CRAZYFLIE_MAX_PIECES == 31


@pytest.mark.parametrize("name", ["mobius6", "corridor"])
def test_crazyswarm_csv_flies_the_plan(name: str) -> None:
    doc = plan_doc(name)
    traj = trajectory_of(doc)
    out = export(doc, format="crazyswarm", altitude=1.25)
    robots = read_robots(out.files)
    assert len(robots) == traj.n
    positions = []
    for i, rows in enumerate(robots):
        assert rows.shape == (max(traj.pieces, 2), 33)
        t, pos = evaluate(rows)
        # Positions: the plan's own trajectory (tolerance for the clipping at piece ends).
        expected = traj.evaluate(np.clip(t, 0.0, traj.makespan))[:, i]
        np.testing.assert_allclose(pos[:, :2], expected, atol=1e-9)
        np.testing.assert_allclose(pos[:, 2], 1.25)
        np.testing.assert_allclose(pos[:, 3], 0.0)
        # Velocity continuity at every joint, and at rest at both ends.
        ends = np.cumsum(rows[:, 0])
        for p in range(len(rows) - 1):
            left = [horner(derivative(rows[p, 1 + 8 * a : 9 + 8 * a]), rows[p, 0]) for a in (0, 1)]
            right = [rows[p + 1, 1 + 8 * a + 1] for a in (0, 1)]  # x^1 at tau = 0
            np.testing.assert_allclose(left, right, atol=REL * V_MAX)
            left_pos = [horner(rows[p, 1 + 8 * a : 9 + 8 * a], rows[p, 0]) for a in (0, 1)]
            np.testing.assert_allclose(left_pos, rows[p + 1, [1, 9]], atol=1e-9)
        assert ends[-1] == pytest.approx(traj.makespan)
        _, vel = evaluate(rows, 1)
        _, acc = evaluate(rows, 2)
        assert np.linalg.norm(vel[[0, -1], :2], axis=1).max() <= REL * V_MAX
        # Both limits, densely.
        assert np.linalg.norm(vel[:, :2], axis=1).max() <= V_MAX * (1 + REL)
        assert np.linalg.norm(acc[:, :2], axis=1).max() <= A_MAX * (1 + REL)
        positions.append(pos[:, :2])
    # Pairwise separation on the common dense grid (all robots share the breakpoints).
    p = np.stack(positions, axis=1)
    i, j = np.triu_indices(p.shape[1], 1)
    assert np.linalg.norm(p[:, i] - p[:, j], axis=2).min() >= 2 * R * (1 - REL)


def test_more_pieces_than_a_crazyflie_holds_warns_and_refits() -> None:
    doc = constructed_doc("corridor")
    traj = trajectory_of(doc)
    assert traj.pieces > CRAZYFLIE_MAX_PIECES
    out = export(doc)
    assert not out.refit and len(out.warnings) == 1
    assert f"{CRAZYFLIE_MAX_PIECES}" in out.warnings[0] and "max_pieces" in out.warnings[0]
    refit = export(doc, max_pieces=CRAZYFLIE_MAX_PIECES, request=request_of("corridor"))
    assert refit.refit and len(refit.warnings) in (1, 2)  # a merge first, then the refit
    assert "refitted" in refit.warnings[-1] and "stopping at each corner" in refit.warnings[-1]
    assert 2 <= refit.pieces <= CRAZYFLIE_MAX_PIECES
    assert refit.certificate is not None and refit.certificate.ok is True
    robots = read_robots(refit.files)
    assert all(rows.shape[0] == refit.pieces for rows in robots)
    positions = [evaluate(rows)[1][:, :2] for rows in robots]
    p = np.stack(positions, axis=1)
    i, j = np.triu_indices(p.shape[1], 1)
    assert np.linalg.norm(p[:, i] - p[:, j], axis=2).min() >= 2 * R * (1 - REL)
    goals = np.asarray(doc["goals"])
    np.testing.assert_allclose(p[-1], goals, atol=1e-9)
    for rows in robots:
        assert np.linalg.norm(evaluate(rows, 1)[1][:, :2], axis=1).max() <= V_MAX * (1 + REL)
        assert np.linalg.norm(evaluate(rows, 2)[1][:, :2], axis=1).max() <= A_MAX * (1 + REL)


def test_max_pieces_merges_losslessly_before_any_refit() -> None:
    """A trajectory whose pieces continue each other fits once merged: no refit, the same
    curve, and a warning that says so."""
    from api.contract.convert import trajectory_schema
    from planner.smooth.trajectory import _shifted

    rng = np.random.default_rng(2)
    c = rng.normal(scale=0.1, size=(2, 2, 6))
    c[1, :, 0] += 1.0
    pieces = np.stack([_shifted(c, np.asarray(a)) for a in (0.0, 0.5, 1.0)])
    split = Trajectory(np.array([0.5, 0.5, 0.5]), pieces)
    times = split.times
    doc = {
        "times": times.tolist(),
        "waypoints": split.evaluate(times).tolist(),
        "trajectory": trajectory_schema(split).model_dump(),
    }
    out = export_plan(
        parse_model({"plan": doc, "format": "json", "max_pieces": 1}, s.ExportRequest)
    )
    assert not out.refit and out.pieces == 1
    assert "merged 3 pieces into 1" in out.warnings[0]


def test_a_refit_that_cannot_fit_says_so() -> None:
    doc = plan_doc("antipodal")  # antipodes through the centre: not one straight joint move
    with pytest.raises(InfeasibleError) as info:
        export(doc, max_pieces=1, request=request_of("antipodal"))
    assert info.value.field == "max_pieces" and "1 pieces" in info.value.reason


def test_max_pieces_needs_the_request_and_export_needs_a_trajectory() -> None:
    doc = plan_doc("mobius6")
    with pytest.raises(InvalidInputError) as info:
        export(doc, max_pieces=5)
    assert info.value.field == "request"
    plan = {k: doc[k] for k in ("times", "waypoints", "goals")}
    with pytest.raises(InvalidInputError) as info:
        export_plan(parse_model({"plan": plan}, s.ExportRequest))
    assert info.value.field == "plan.trajectory"


def test_a_one_piece_trajectory_is_written_as_two_rows() -> None:
    starts = np.array(SIDE_BY_SIDE["start"]["points"])
    goals = np.array(SIDE_BY_SIDE["target"]["points"])
    problem = Problem.build(starts, goals, RobotLimits(R, V_MAX, A_MAX))
    traj = rest_to_rest_plan(problem, Plan(np.array([0.0, 1.0]), np.stack([starts, goals])))
    assert traj.pieces == 1
    split = at_least_two_pieces(traj)
    t = np.linspace(0.0, traj.makespan, 101)
    np.testing.assert_allclose(split.evaluate(t), traj.evaluate(t), atol=1e-12)
    robots = read_robots(crazyswarm_files(traj))
    assert all(rows.shape == (2, 33) for rows in robots)


# --- sampled CSV and JSON ------------------------------------------------------------------------


def test_sampled_csv() -> None:
    doc = plan_doc("mobius6")
    traj = trajectory_of(doc)
    out = export(doc, format="csv", dt=0.05)
    (text,) = out.files.values()
    lines = text.splitlines()
    assert lines[0] == ",".join(COLUMNS)
    table = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    t = grid(traj, 0.05)
    assert table.shape == (t.size * traj.n, 8)
    np.testing.assert_allclose(table, sample_rows(traj, 0.05))
    rows = table.reshape(t.size, traj.n, 8)
    np.testing.assert_allclose(rows[:, :, 2:4], traj.evaluate(t))
    np.testing.assert_allclose(rows[:, :, 4:6], traj.velocity(t))
    np.testing.assert_allclose(rows[:, :, 6:8], traj.acceleration(t))
    assert np.diff(t).max() <= 0.05 + 1e-12 and t[-1] == pytest.approx(traj.makespan)


def test_json_is_the_trajectory_object() -> None:
    doc = plan_doc("mobius6")
    out = export(doc, format="json")
    assert json.loads(out.files["trajectory.json"]) == doc["trajectory"]


# --- the CLI, through real processes -------------------------------------------------------------


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "api.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_cli_export_crazyswarm_csv_and_json(tmp_path: Path) -> None:
    # The corridor's blends: more pieces than a Crazyflie holds.
    request = tmp_path / "request.json"
    request.write_text(json.dumps(request_of("corridor")))
    plan = tmp_path / "plan.json"
    doc = constructed_doc("corridor")
    plan.write_text(json.dumps(doc))
    traj = trajectory_of(doc)
    assert traj.pieces > CRAZYFLIE_MAX_PIECES

    out = tmp_path / "cf"
    done = cli(
        "export", str(plan), "--format", "crazyswarm", "--out", str(out), "--altitude", "0.5"
    )
    assert done.returncode == 0, done.stderr
    assert "warning:" in done.stderr and "31" in done.stderr  # more pieces than a Crazyflie holds
    files = sorted(out.glob("*.csv"))
    assert [f.name for f in files] == [f"robot_{i:03d}.csv" for i in range(traj.n)]
    for i, f in enumerate(files):
        rows = loadcsv(f.read_text())
        _, pos = evaluate(rows)
        t, _ = evaluate(rows)
        np.testing.assert_allclose(
            pos[:, :2], traj.evaluate(np.clip(t, 0, traj.makespan))[:, i], atol=1e-9
        )
        np.testing.assert_allclose(pos[:, 2], 0.5)

    fitted = tmp_path / "fitted"
    done = cli(
        "export", str(plan), "--out", str(fitted), "--max-pieces", "31", "--request", str(request)
    )
    assert done.returncode == 0, done.stderr
    assert "refitted" in done.stdout
    # The refit says what it changed: the path (straight stretches) and the makespan.
    assert "warning: refitted from" in done.stderr and "makespan" in done.stderr
    assert all(loadcsv(f.read_text()).shape[0] <= 31 for f in fitted.glob("*.csv"))

    done = cli("export", str(plan), "--format", "csv", "--out", str(tmp_path / "s"), "--dt", "0.1")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "s" / "samples.csv").read_text().startswith("t,robot,x,y,vx,vy,ax,ay\n")
    done = cli("export", str(plan), "--format", "json", "--out", str(tmp_path / "j"))
    assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / "j" / "trajectory.json").read_text()) == doc["trajectory"]


def test_cli_export_errors(tmp_path: Path) -> None:
    doc = plan_doc("antipodal")
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(doc))
    request = tmp_path / "request.json"
    request.write_text(json.dumps(request_of("antipodal")))
    done = cli(
        "export",
        str(plan),
        "--out",
        str(tmp_path / "x"),
        "--max-pieces",
        "1",
        "--request",
        str(request),
    )
    assert done.returncode == 1 and "max_pieces" in done.stderr, done.stderr
    done = cli("export", str(plan), "--out", str(tmp_path / "x"), "--max-pieces", "1")
    assert done.returncode == 2 and "request" in done.stderr, done.stderr
    linear = {k: doc[k] for k in ("times", "waypoints", "goals")}
    plan.write_text(json.dumps(linear))
    done = cli("export", str(plan), "--out", str(tmp_path / "x"))
    assert done.returncode == 2 and "plan.trajectory" in done.stderr, done.stderr
