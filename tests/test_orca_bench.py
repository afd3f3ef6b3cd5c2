"""bench.orca_bench on two tiny cases (skipped without pyrvo, the optional bench extra)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

pytest.importorskip("pyrvo")

from bench import orca_bench  # noqa: E402


@pytest.mark.parametrize("scenario", ["polygon_to_line", "antipodal"])
def test_side_by_side_row(scenario: str) -> None:
    row = orca_bench.measure(scenario, 6, orca_bench.OrcaParams(), time_limit_s=10.0)
    ours, orca = row["ours"], row["orca"]
    assert ours["status"] == "ok" and ours["certified"]
    assert ours["min_sep_over_2R"] >= 1.0
    assert ours["makespan"] > 0 and ours["cpu_s"] >= 0
    assert orca is not None
    assert isinstance(orca["finished"], bool)
    assert 0 <= orca["arrived"] <= 6
    assert orca["finished"] == (orca["makespan"] is not None)
    assert math.isfinite(orca["min_dist_over_2R"]) and orca["min_dist_over_2R"] > 0
    assert orca["overlap"] == (orca["min_dist_over_2R"] < 1.0 - orca_bench.OVERLAP_TOL)
    assert 0 < orca["max_speed"] <= 1.0 + 1e-3  # ORCA's speed limit (float32 inside)
    assert orca["max_accel"] >= 0 and orca["cpu_s"] >= 0
    assert orca_bench.format_row(row).startswith(scenario)
    json.dumps(row)  # what --out writes


def test_min_distance_sees_between_steps() -> None:
    """Two discs crossing mid-step: the sampled rows never show the closest approach."""
    import numpy as np

    path = np.array([[[-1.0, 0.0], [1.0, 0.05]], [[1.0, 0.0], [-1.0, 0.05]]])
    assert orca_bench.min_distance(path) == pytest.approx(0.05)


def test_missing_extra_exits_2(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "pyrvo", None)  # import pyrvo raises ImportError
    assert orca_bench.main(["--sizes", "6"]) == 2
    assert "pip install -e '.[bench]'" in capsys.readouterr().err


def test_product_never_imports_pyrvo() -> None:
    """The bench imports pyrvo only to run ORCA: importing it (and the product) does not."""
    import subprocess
    import sys

    code = "import sys, api.pipeline.run, bench.orca_bench; print('pyrvo' in sys.modules)"
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root
    )
    assert out.stdout.strip() == "False"
