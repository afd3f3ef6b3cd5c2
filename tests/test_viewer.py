"""The viewer (``GET /viewer``) in a real headless Chromium against the real service.

The browser is Debian's ``chromium`` package driven by the playwright pip package (no
``playwright install``): locally these tests skip with a message when no Chromium is found;
``.ci/run`` installs it, so in CI they run. Positions are compared with the plan itself (linear
between waypoints, or the trajectory's polynomials), the drawing with the world-to-pixel scale
the page exposes. The frame time at n = 1000 is printed (``pytest -s``), never asserted.
"""

from __future__ import annotations

import io
import json
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from tests.servers import running_server

CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
VIEWPORT = {"width": 1200, "height": 800}

REQUEST: dict[str, Any] = {
    "start": {"polygon": {"n": 6, "radius": 1.0}},
    "target": {"mobius": {"map": "circle_to_line", "variant": "exact"}},
    "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
}
#: Three robots moving straight up; robot 2 is far from the closest pair (0, 1).
APART: dict[str, Any] = {
    "start": {"points": [[0.0, 0.0], [2.0, 0.0], [4.5, 0.0]]},
    "target": {"points": [[0.0, 3.0], [2.0, 3.0], [4.5, 3.0]]},
    "robot": {"radius": 0.25, "max_speed": 1.0, "max_accel": 2.0},
    "obstacles": [{"polygon": [[1.0, 1.2], [1.4, 1.2], [1.4, 1.8], [1.0, 1.8]]}],
    "planner": {"assignment": "keep"},
}


def chromium_path() -> str | None:
    """Debian's Chromium (or ``FORMATION_CHROMIUM``), None when there is none."""
    for candidate in (os.environ.get("FORMATION_CHROMIUM"), "/usr/bin/chromium"):
        if candidate and Path(candidate).is_file():
            return candidate
    return shutil.which("chromium")


def require_chromium() -> str:
    """The Chromium to drive, or skip the test saying how to get one."""
    executable = chromium_path()
    if executable is None and os.environ.get("FORMATION_REQUIRE_BROWSER"):
        pytest.fail("FORMATION_REQUIRE_BROWSER is set (CI) but no Chromium was found")
    if executable is None:
        pytest.skip(
            "no Chromium at /usr/bin/chromium: install Debian's chromium (apt-get install "
            "chromium) to run the viewer's browser tests; .ci/run does so in CI"
        )
    return executable


@contextmanager
def launched_browser() -> Iterator[Any]:
    """A headless Chromium (the system's, through playwright), closed afterwards."""
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="the playwright package is missing (pip install -e .[dev])"
    )
    executable = require_chromium()
    with sync_api.sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        try:
            yield chromium
        finally:
            chromium.close()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with launched_browser() as chromium:
        yield chromium


@pytest.fixture(scope="module")
def server() -> Iterator[str]:
    with running_server(pool_size="1") as url:
        yield url


@pytest.fixture
def page(browser: Any, server: str) -> Iterator[Any]:
    context = browser.new_context(viewport=VIEWPORT, device_scale_factor=1)
    tab = context.new_page()
    errors: list[str] = []
    tab.on("pageerror", lambda exc: errors.append(str(exc)))
    tab.goto(server + "/viewer")
    tab.wait_for_function("window.formationViewer !== undefined")
    yield tab
    context.close()
    assert not errors, errors


def expected_positions(plan: dict[str, Any], t: float) -> np.ndarray:
    """The plan's positions (N, 2) at t: linear between waypoints, clamped to the plan."""
    times = np.asarray(plan["times"], dtype=float)
    waypoints = np.asarray(plan["waypoints"], dtype=float)
    flat = waypoints.reshape(len(times), -1)
    row = [np.interp(t, times, flat[:, m]) for m in range(flat.shape[1])]
    return np.asarray(row).reshape(-1, 2)


def dataset(page: Any) -> dict[str, str]:
    return dict(page.evaluate("({...document.documentElement.dataset})"))


def drop(page: Any, files: list[tuple[str, str]]) -> None:
    """Drop files (name, text) on the page as a user would."""
    page.evaluate(
        """(files) => {
            const dt = new DataTransfer();
            for (const [name, text] of files)
                dt.items.add(new File([text], name, {type: "application/json"}));
            document.body.dispatchEvent(new DragEvent("drop", {dataTransfer: dt, bubbles: true}));
        }""",
        files,
    )


def plan_of(server: str, request: dict[str, Any]) -> dict[str, Any]:
    response = httpx.post(server + "/transform", json=request, timeout=120)
    response.raise_for_status()
    plan: dict[str, Any] = response.json()
    assert plan["status"] == "ok", plan
    return plan


def test_viewer_page_and_assets_are_served_without_cdn(server: str) -> None:
    page = httpx.get(server + "/viewer")
    assert page.status_code == 200
    assert page.headers["content-type"].startswith("text/html")
    assert 'data-robots="0"' in page.text
    for name, media in (("viewer.js", "text/javascript"), ("viewer.css", "text/css")):
        asset = httpx.get(f"{server}/viewer/{name}")
        assert asset.status_code == 200
        assert asset.headers["content-type"].startswith(media)
    missing = httpx.get(server + "/viewer/secrets.txt")
    assert missing.status_code == 404
    assert missing.headers["content-type"] == "application/problem+json"
    # Everything the page loads is its own: no external script, style or font.
    assert 'src="http' not in page.text and 'href="http' not in page.text
    assert "/viewer" not in httpx.get(server + "/openapi.json").text


def test_plans_a_pasted_request_and_positions_follow_the_plan(page: Any) -> None:
    page.fill("#source", json.dumps(REQUEST))
    page.click("#go")
    page.wait_for_function("document.documentElement.dataset.status !== ''", timeout=120_000)
    data = dataset(page)
    assert data["status"] == "ok", page.evaluate("window.formationViewer.message()")
    assert data["robots"] == "6"
    plan = page.evaluate("window.formationViewer.plan()")
    makespan = plan["times"][-1] - plan["times"][0]
    assert float(data["makespan"]) == pytest.approx(makespan, abs=1e-12)
    for t in (0.0, 0.37 * makespan, plan["times"][3], 0.5 * makespan, makespan, makespan + 1, -1):
        page.evaluate("(t) => window.formationViewer.seek(t)", t)
        got = np.asarray(page.evaluate("window.formationViewer.positions()"))
        want = expected_positions(plan, min(max(t, plan["times"][0]), plan["times"][-1]))
        assert np.abs(got - want).max() <= 1e-9, t
    summary = page.inner_text("#summary")
    for text in ("status", "ok", "case", "makespan", "min_separation"):
        assert text in summary
    assert "makespan" in page.inner_text("#clock")


def test_drops_a_plan_with_its_request(page: Any, server: str) -> None:
    plan = plan_of(server, APART)
    drop(page, [("plan.json", json.dumps(plan)), ("request.json", json.dumps(APART))])
    page.wait_for_function("document.documentElement.dataset.status === 'ok'")
    assert page.evaluate("window.formationViewer.radius()") == 0.25
    assert dataset(page)["robots"] == "3"
    closest = page.evaluate("window.formationViewer.closestPair()")
    assert (closest["i"], closest["j"]) == (0, 1)
    assert closest["distance"] == pytest.approx(2.0, abs=1e-9)
    sep = page.evaluate("window.formationViewer.separation()")
    assert min(sep["min"]) == pytest.approx(plan["metrics"]["min_separation"], rel=1e-6)


def test_screenshot_draws_robots_at_their_true_radius(page: Any, server: str) -> None:
    from PIL import Image

    plan = plan_of(server, APART)
    page.evaluate("([p, r]) => window.formationViewer.load(p, r)", [plan, APART])
    end = plan["times"][-1]
    page.evaluate("(t) => window.formationViewer.seek(t)", end)
    image = Image.open(io.BytesIO(page.locator("#scene").screenshot())).convert("RGB")
    pixels = np.asarray(image, dtype=int)
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 20, "the canvas looks blank"
    assert (np.abs(255 - pixels).sum(axis=2) > 120).mean() > 0.005

    scale = page.evaluate("window.formationViewer.scale()")
    expected = 0.25 * scale
    assert expected > 10, "the disc is too small for a meaningful check"
    x, y = page.evaluate("window.formationViewer.toPixel(4.5, 3.0)")  # robot 2, alone
    row = np.abs(255 - pixels[round(y)]).sum(axis=1) > 120
    centre = round(x)
    assert row[centre]
    left = centre
    while row[left - 1]:
        left -= 1
    right = centre
    while row[right + 1]:
        right += 1
    drawn = (right - left + 1) / 2
    assert drawn == pytest.approx(expected, abs=1.0), (drawn, expected)


def test_invalid_input_gives_a_readable_message(page: Any) -> None:
    drop(page, [("bad.json", '{"start": {"points": [[0, 0], ')])
    page.wait_for_function("window.formationViewer.message() !== ''")
    message = page.evaluate("window.formationViewer.message()")
    assert message.startswith("bad.json is not valid JSON: "), message
    assert "error" in page.get_attribute("#message", "class")
    assert dataset(page)["status"] == ""

    drop(page, [("other.json", '{"hello": 1}')])
    page.wait_for_function("window.formationViewer.message().startsWith('other.json')")
    assert "neither a request" in page.evaluate("window.formationViewer.message()")

    bad_times = {"status": "ok", "times": [0, 1, 1], "waypoints": [[[0, 0]], [[1, 0]], [[2, 0]]]}
    drop(page, [("plan.json", json.dumps(bad_times))])
    page.wait_for_function("window.formationViewer.message().startsWith('plan.times')")


def test_a_3d_plan_is_seen_from_above_and_from_the_side(page: Any) -> None:
    spatial = {
        "status": "ok",
        "times": [0, 2],
        "waypoints": [[[0, 0, 1], [2, 0, 1.7]], [[2, 1, 1.5], [0, 1, 0.9]]],
    }
    request = {"robot": {"radius": 0.12, "height": 0.3}}
    page.evaluate("([p, r]) => window.formationViewer.load(p, r)", [spatial, request])
    page.evaluate("window.formationViewer.seek(1)")
    assert page.evaluate("window.formationViewer.dimension()") == 3
    top = page.evaluate("window.formationViewer.positions()")
    assert np.allclose(top, [[1.0, 0.5], [1.0, 0.5]])
    assert page.evaluate("window.formationViewer.closestPair()") is None  # not in a projection
    page.evaluate("window.formationViewer.setProjection('side')")
    side = page.evaluate("window.formationViewer.positions()")
    assert np.allclose(side, [[1.0, 1.25], [1.0, 1.3]])
    assert page.evaluate("window.formationViewer.time()") == pytest.approx(1.0)
    assert not page.is_disabled("#projection")


def test_invalid_request_shows_the_service_problem(page: Any) -> None:
    page.fill("#source", json.dumps({**REQUEST, "robot": {"radius": -1}}))
    page.click("#go")
    page.wait_for_function("window.formationViewer.message().startsWith('HTTP')")
    message = page.evaluate("window.formationViewer.message()")
    assert "422" in message and "robot.radius" in message, message


def horner_free(coefficients: np.ndarray, durations: np.ndarray, t: float) -> np.ndarray:
    """Positions (N, 2) of a trajectory at t by numpy's polyval (ascending coefficients)."""
    starts = np.concatenate([[0.0], np.cumsum(durations)])
    t = float(np.clip(t, 0.0, starts[-1]))
    p = int(np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(durations) - 1))
    tau = t - starts[p]
    return np.polynomial.polynomial.polyval(tau, coefficients[p].transpose(2, 0, 1))


def test_a_trajectory_is_evaluated_instead_of_the_waypoints(page: Any) -> None:
    rng = np.random.default_rng(14)
    durations = np.array([0.7, 1.3, 0.5])
    coefficients = rng.normal(size=(3, 4, 2, 4))  # P = 3 pieces, N = 4 robots, degree 3
    plan = {
        "status": "ok",
        "times": [0.0, 2.5],
        "waypoints": [[[0, 0], [1, 0], [2, 0], [3, 0]], [[0, 1], [1, 1], [2, 1], [3, 1]]],
        "trajectory": {"durations": durations.tolist(), "coefficients": coefficients.tolist()},
    }
    page.evaluate("(p) => window.formationViewer.load(p, null)", plan)
    data = dataset(page)
    assert data["motion"].startswith("trajectory")
    assert float(data["makespan"]) == pytest.approx(durations.sum(), abs=1e-12)
    for t in (0.0, 0.3, 0.7, 1.0, 2.0, 2.49, 2.5, 3.0):
        page.evaluate("(t) => window.formationViewer.seek(t)", t)
        got = np.asarray(page.evaluate("window.formationViewer.positions()"))
        assert np.abs(got - horner_free(coefficients, durations, t)).max() <= 1e-9, t
    assert "assumed" in page.inner_text("#summary")  # no request: R is not the plan's


def grid_plan(n_x: int = 40, n_y: int = 25, spacing: float = 0.5, k: int = 20) -> dict[str, Any]:
    """n_x * n_y robots on a grid, rotated by 90 degrees about its centre in k steps."""
    xs, ys = np.meshgrid(np.arange(n_x) * spacing, np.arange(n_y) * spacing)
    start = np.stack([xs.ravel(), ys.ravel()], axis=1)
    start -= start.mean(axis=0)
    angles = np.linspace(0, np.pi / 2, k + 1)
    rows = [start @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]]) for a in angles]
    return {
        "status": "ok",
        "case": 1,
        "times": np.linspace(0.0, 10.0, k + 1).tolist(),
        "waypoints": np.asarray(rows).tolist(),
        "goals": rows[-1].tolist(),
        "metrics": {"makespan": 10.0},
    }


def test_frame_time_at_n_1000_is_measured(page: Any) -> None:
    plan = grid_plan()
    request = {"start": {"points": plan["waypoints"][0]}, "target": {"points": plan["goals"]}}
    request["robot"] = {"radius": 0.1}
    load_ms = page.evaluate(
        """([p, r]) => {
            const t0 = performance.now();
            window.formationViewer.load(p, r);
            return performance.now() - t0;
        }""",
        [plan, request],
    )
    assert dataset(page)["robots"] == "1000"
    frame_ms = page.evaluate("window.formationViewer.frameTime(100)")
    fps = page.evaluate("window.formationViewer.measureFps(2000)")
    assert np.isfinite(frame_ms) and fps > 0
    page.evaluate("window.formationViewer.seek(3.3)")
    got = np.asarray(page.evaluate("window.formationViewer.positions()"))
    assert np.abs(got - expected_positions(plan, 3.3)).max() <= 1e-9
    print(
        f"\nviewer at n = 1000: {frame_ms:.2f} ms per frame (seek, closest pair and draw; mean "
        f"of 100, rasterised), {fps:.0f} frames/s while playing; load {load_ms:.0f} ms "
        "(separation sampled at 241 times)"
    )


#: Method 2's exact circle-to-line map at n = 200: a line about 3 km long of robots 0.1 m wide.
LONG_LINE: dict[str, Any] = {
    "start": {"polygon": {"n": 200, "radius": 4.14}},
    "target": {"mobius": {"map": "circle_to_line", "variant": "exact"}},
    "robot": {"radius": 0.05, "max_speed": 1.0, "max_accel": 2.0},
    "planner": {"time_limit_s": 60.0},
}


def test_the_plan_warnings_are_listed(page: Any) -> None:
    plan = {
        "status": "ok",
        "times": [0.0, 1.0],
        "waypoints": [[[0, 0], [1, 0]], [[0, 1], [1, 1]]],
        "warnings": ["the line is long", "the plan takes long"],
    }
    page.evaluate("(p) => window.formationViewer.load(p, null)", plan)
    assert page.evaluate("window.formationViewer.warnings()") == plan["warnings"]
    items = page.locator("#warnings li")
    assert items.count() == 2 and items.nth(0).is_visible()
    assert "the line is long" in items.nth(0).inner_text()
    page.evaluate("(p) => window.formationViewer.load(p, null)", {**plan, "warnings": []})
    assert page.evaluate("window.formationViewer.warnings()") == []
    assert not page.locator("#warnings").is_visible()


def test_a_planned_request_with_a_warning_says_so(page: Any) -> None:
    request = {**REQUEST, "start": {"polygon": {"n": 17, "radius": 1.0}}}
    request["robot"] = {**REQUEST["robot"], "radius": 0.05}
    page.fill("#source", json.dumps(request))
    page.click("#go")
    page.wait_for_function("document.documentElement.dataset.status !== ''", timeout=120_000)
    assert "1 warning" in page.evaluate("window.formationViewer.message()")
    (warning,) = page.evaluate("window.formationViewer.warnings()")
    assert "Möbius line" in warning
    assert warning == page.evaluate("window.formationViewer.plan()")["warnings"][0]


def test_wheel_zooms_about_the_cursor_drag_pans_double_click_fits(page: Any, server: str) -> None:
    plan = plan_of(server, APART)
    page.evaluate("([p, r]) => window.formationViewer.load(p, r)", [plan, APART])
    page.evaluate("(t) => window.formationViewer.seek(t)", plan["times"][-1])
    fit = page.evaluate("window.formationViewer.scale()")
    box = page.locator("#scene").bounding_box()
    x, y = page.evaluate("window.formationViewer.toPixel(4.5, 3.0)")  # robot 2
    # The cursor sits on whole CSS pixels of the page: the world point under it is the anchor.
    cursor = (round(box["x"] + x), round(box["y"] + y))
    anchor = (cursor[0] - box["x"], cursor[1] - box["y"])
    view = page.evaluate("window.formationViewer.view()")
    world = ((anchor[0] - view["ox"]) / fit, (view["oy"] - anchor[1]) / fit)
    page.mouse.move(*cursor)
    page.mouse.wheel(0, -300)
    page.wait_for_function(f"window.formationViewer.scale() > {fit * 1.5}")
    zoomed = page.evaluate("window.formationViewer.scale()")
    assert zoomed == pytest.approx(fit * np.exp(0.6), rel=1e-6)
    # The point under the cursor stays under it; robot 2, beside it, stays within a pixel.
    got = page.evaluate("([x, y]) => window.formationViewer.toPixel(x, y)", list(world))
    assert np.allclose(got, anchor, atol=1e-6)
    x, y = page.evaluate("window.formationViewer.toPixel(4.5, 3.0)")

    page.mouse.down()
    page.mouse.move(cursor[0] - 80, cursor[1] + 40, steps=5)
    page.mouse.up()
    moved = page.evaluate("window.formationViewer.toPixel(4.5, 3.0)")
    assert np.allclose(moved, [x - 80, y + 40], atol=0.5)
    assert page.evaluate("window.formationViewer.scale()") == zoomed  # panning keeps the zoom
    # The disc is drawn at the zoomed true radius where the robot now is.
    assert page.evaluate("window.formationViewer.robotPixelRadius()") == pytest.approx(
        0.25 * zoomed
    )

    page.mouse.dblclick(box["x"] + 100, box["y"] + 100)
    page.wait_for_function(f"window.formationViewer.scale() === {fit}")
    fitted = page.evaluate("window.formationViewer.view()")
    assert (fitted["ox"], fitted["oy"]) == (view["ox"], view["oy"])


def test_a_long_line_is_drawn_visibly_and_labelled_when_zoomed(page: Any, server: str) -> None:
    plan = plan_of(server, LONG_LINE)
    span = np.ptp(np.asarray(plan["goals"])[:, 0])
    assert span > 2000  # metres: the plan's extent dwarfs the robots
    page.evaluate("([p, r]) => window.formationViewer.load(p, r)", [plan, LONG_LINE])
    page.evaluate("(t) => window.formationViewer.seek(t)", plan["times"][-1])
    viewer = "window.formationViewer"
    true_radius = 0.05 * page.evaluate(f"{viewer}.scale()")
    assert true_radius < 0.05  # px: invisible at its true size
    assert page.evaluate(f"{viewer}.robotPixelRadius()") == 2.0  # drawn 4 px wide
    assert "enlarged" in page.inner_text("#zoom-note")
    assert page.evaluate(f"{viewer}.labels()") == []  # 200 labels on a 1 px line: none

    # Zoom in on robot 100 until the discs are wide: its label is drawn, far ones are not.
    gx, gy = plan["goals"][100]
    x, y = page.evaluate(f"{viewer}.toPixel({gx}, {gy})")
    for _ in range(40):
        if page.evaluate(f"{viewer}.robotPixelRadius()") >= 12:
            break
        page.evaluate(f"{viewer}.zoom(2, [{x}, {y}])")
    assert page.evaluate(f"{viewer}.robotPixelRadius()") >= 12
    assert page.evaluate(f"{viewer}.robotPixelRadius()") == pytest.approx(
        0.05 * page.evaluate(f"{viewer}.scale()")
    )
    labelled = page.evaluate(f"{viewer}.labels()")
    assert 100 in labelled and 0 < len(labelled) < 200
    assert np.allclose(page.evaluate(f"{viewer}.toPixel({gx}, {gy})"), [x, y], atol=0.5)

    page.evaluate(f"{viewer}.setLabels('off')")
    assert page.evaluate(f"{viewer}.labels()") == []
    page.evaluate(f"{viewer}.fit()")
    page.evaluate(f"{viewer}.setLabels('on')")
    assert page.evaluate(f"{viewer}.labels()") == list(range(200))
