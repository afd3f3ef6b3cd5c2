"""``formation view`` and ``formation plot`` through the real CLI entry point: the HTML file is
self-contained and opens offline in Chromium (skipped without one, as in tests/test_viewer.py);
the plots draw robots at their true radius in data units."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.test_viewer import expected_positions, launched_browser

REQUEST: dict[str, Any] = {
    "start": {"points": [[0.0, 0.0], [1.0, 0.0]]},
    "target": {"points": [[0.0, 2.0], [1.0, 2.0]]},
    "robot": {"radius": 0.15, "max_speed": 1.0, "max_accel": 2.0},
    "obstacles": [{"polygon": [[2.0, 0.5], [2.5, 0.5], [2.5, 1.5], [2.0, 1.5]]}],
}


def formation(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "api.cli", *argv], capture_output=True, text=True, timeout=300
    )


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, Path]]:
    """A request and its plan, planned by ``formation plan``."""
    folder = tmp_path_factory.mktemp("view")
    request, plan = folder / "req.json", folder / "plan.json"
    request.write_text(json.dumps(REQUEST))
    run = formation("plan", str(request), "--out", str(plan))
    assert run.returncode == 0, run.stderr
    yield request, plan


def test_view_writes_one_self_contained_file(files: tuple[Path, Path], tmp_path: Path) -> None:
    request, plan = files
    out = tmp_path / "plan.html"
    run = formation("view", str(plan), "--request", str(request), "--out", str(out))
    assert run.returncode == 0, run.stderr
    assert "wrote" in run.stdout
    html = out.read_text()
    assert "<script src" not in html and 'rel="stylesheet"' not in html
    assert "window.formationViewer" in html and ".viewer {" in html
    embedded = html.split('<script id="formation-data" type="application/json">')[1]
    data = json.loads(embedded.split("</script>")[0])
    assert data == {"plan": json.loads(plan.read_text()), "request": REQUEST}


def test_view_file_opens_offline(files: tuple[Path, Path], tmp_path: Path) -> None:
    request, plan_path = files
    plan = json.loads(plan_path.read_text())
    plan["reason"] = "</script><b>not markup</b>"  # text, never markup that ends the data
    plan_path = tmp_path / "odd.json"
    plan_path.write_text(json.dumps(plan))
    out = tmp_path / "plan.html"
    assert (
        formation("view", str(plan_path), "--request", str(request), "--out", str(out)).returncode
        == 0
    )
    with launched_browser() as browser:
        context = browser.new_context(offline=True, viewport={"width": 1000, "height": 700})
        page = context.new_page()
        requests: list[str] = []
        page.on("request", lambda r: requests.append(r.url))
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        page.goto(out.as_uri())
        page.wait_for_function("document.documentElement.dataset.status === 'ok'")
        assert page.evaluate("document.documentElement.dataset.robots") == "2"
        assert page.evaluate("window.formationViewer.radius()") == 0.15
        t = 0.4 * plan["times"][-1]
        page.evaluate("(t) => window.formationViewer.seek(t)", t)
        got = np.asarray(page.evaluate("window.formationViewer.positions()"))
        assert np.abs(got - expected_positions(plan, t)).max() <= 1e-9
        assert "</script><b>not markup</b>" in page.inner_text("#summary")
        context.close()
    assert requests == [out.as_uri()], "the file loads nothing but itself"
    assert not errors, errors


def test_plot_png_and_gif(files: tuple[Path, Path], tmp_path: Path) -> None:
    from PIL import Image

    request, plan = files
    png = tmp_path / "plan.png"
    run = formation("plot", str(plan), "--request", str(request), "--out", str(png))
    assert run.returncode == 0, run.stderr
    assert Image.open(png).format == "PNG"
    gif = tmp_path / "plan.gif"
    run = formation(
        "plot", str(plan), "--radius", "0.2", "--gif", "--frames", "12", "--out", str(gif)
    )
    assert run.returncode == 0, run.stderr
    image = Image.open(gif)
    assert image.format == "GIF" and image.n_frames == 12


def test_plot_needs_a_radius_and_a_plan_with_motion(
    files: tuple[Path, Path], tmp_path: Path
) -> None:
    _, plan = files
    run = formation("plot", str(plan), "--out", str(tmp_path / "x.png"))
    assert run.returncode == 2
    assert run.stderr.startswith("error: radius: ") and "--request" in run.stderr
    failed = tmp_path / "failed.json"
    failed.write_text(json.dumps({"status": "infeasible", "reason": "walls"}))
    run = formation("plot", str(failed), "--radius", "0.1", "--out", str(tmp_path / "x.png"))
    assert run.returncode == 2 and "plan.times" in run.stderr
    run = formation("view", str(tmp_path / "missing.json"), "--out", str(tmp_path / "x.html"))
    assert run.returncode == 2 and run.stderr.startswith("error: plan: ")
    assert "Traceback" not in run.stderr


def test_plotted_discs_are_true_size() -> None:
    import matplotlib.pyplot as plt

    from planner.problem import Plan
    from sim.plotting import draw_plan_frame, positions_at

    plan = Plan(
        np.array([0.0, 1.0, 3.0]),
        np.array([[[0, 0], [2, 0]], [[0, 1], [2, 1]], [[0, 2], [2, 3]]], float),
    )
    fig, ax = plt.subplots()
    discs = draw_plan_frame(ax, plan, 0.3)
    fig.canvas.draw()
    per_metre = ax.transData.transform([1.0, 0.0])[0] - ax.transData.transform([0.0, 0.0])[0]
    for disc in discs:
        assert disc.radius == 0.3
        assert disc.get_window_extent().width == pytest.approx(2 * 0.3 * per_metre, rel=1e-6)
    plt.close(fig)
    np.testing.assert_allclose(positions_at(plan, 2.0), [[0, 1.5], [2, 2]])
    np.testing.assert_allclose(positions_at(plan, 9.0), [[0, 2], [2, 3]])
