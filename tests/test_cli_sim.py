"""The simulator's commands (`formation simulate`, `formation validate`) through the real CLI
entry point, in a separate process: exit codes, files written, errors naming the field."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


def formation(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "api.cli", *argv], capture_output=True, text=True, timeout=300
    )


def test_cli_simulate_writes_files(tmp_path: Path) -> None:
    run = formation("simulate", "tunnel", "--n", "5", "--out", str(tmp_path), "--max-steps", "300")
    assert run.returncode == 0, run.stderr
    for name in ("run.json", "paths.png", "run.gif"):
        assert (tmp_path / name).stat().st_size > 0
    assert "wrote" in run.stdout


def test_cli_validate(tmp_path: Path) -> None:
    request = {
        "start": {"points": [[0.0, 0.0], [1.0, 0.0]]},
        "target": {"points": [[0.0, 2.0], [1.0, 2.0]]},
        "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
    }
    good = {
        "times": [0.0, 3.0],
        "waypoints": [[[0, 0], [1, 0]], [[0, 2], [1, 2]]],
        "goals": [[0, 2], [1, 2]],
    }
    crossing = {
        "times": [0.0, 3.0],
        "waypoints": [[[0, 0], [1, 0]], [[1, 2], [0, 2]]],
        "goals": [[1, 2], [0, 2]],
    }
    req = tmp_path / "req.json"
    req.write_text(json.dumps(request))
    for plan, code in ((good, 0), (crossing, 1)):
        path = tmp_path / "plan.json"
        path.write_text(json.dumps(plan))
        run = formation("validate", str(req), str(path))
        assert run.returncode == code, run.stderr
        assert json.loads(run.stdout)["ok"] is (code == 0)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"times": [0, 1]}))
    run = formation("validate", str(req), str(bad))
    assert run.returncode == 2
    assert "plan.waypoints" in run.stderr
    assert "Traceback" not in run.stderr


@pytest.mark.parametrize(
    "argv", [["simulate", "tunnel", "--n", "1"], ["study", "fig5", "--n-min", "2"]]
)
def test_cli_sim_bad_arguments_exit_2(argv: list[str]) -> None:
    run = formation(*argv)
    assert run.returncode == 2
    assert run.stderr.startswith("error: --n")
