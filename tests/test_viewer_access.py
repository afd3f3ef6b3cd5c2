"""A service with ``FORMATION_API_TOKENS`` set, in a real headless Chromium: the viewer plans
with a token typed into the page (sent as ``Authorization: Bearer``, kept in the tab's
sessionStorage, never in a URL), /docs offers Swagger UI's Authorize button from the bearer
scheme the OpenAPI document declares, and /docs and /redoc load nothing from outside the service.

The service is reached under a host name (``formation.test``, mapped to 127.0.0.1 by Chromium's
host resolver), not ``127.0.0.1``: Swagger UI and ReDoc treat local addresses specially, and a
deployed service is not on one.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any
from urllib.parse import urlsplit

import httpx
import pytest

from tests.servers import running_server
from tests.test_viewer import CHROMIUM_ARGS, REQUEST, VIEWPORT, dataset, require_chromium

TOKEN = "s3cret-viewer-token"
HOST = "formation.test"


@pytest.fixture(scope="module")
def guarded() -> Iterator[str]:
    """The base URL (``http://127.0.0.1:PORT``) of a service that requires :data:`TOKEN`."""
    with running_server(pool_size="1", api_tokens=TOKEN) as url:
        yield url


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="the playwright package is missing (pip install -e .[dev])"
    )
    executable = require_chromium()
    args = [*CHROMIUM_ARGS, f"--host-resolver-rules=MAP {HOST} 127.0.0.1"]
    with sync_api.sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=executable, args=args)
        try:
            yield chromium
        finally:
            chromium.close()


class Tab:
    """A page whose every request is recorded; requests to anywhere but the service are
    aborted (and recorded in ``outside``), so a test can say nothing left the service."""

    def __init__(self, browser: Any, base: str) -> None:
        self.base = base
        self.context = browser.new_context(viewport=VIEWPORT, device_scale_factor=1)
        self.requests: list[Any] = []
        self.outside: list[str] = []
        self.errors: list[str] = []
        origin = urlsplit(base).netloc

        def route(r: Any) -> None:
            url = r.request.url
            if url.startswith(("data:", "blob:")) or urlsplit(url).netloc == origin:
                r.continue_()
            else:
                self.outside.append(url)
                r.abort()

        self.context.route("**/*", route)
        self.page = self.context.new_page()
        self.page.on("request", self.requests.append)
        self.page.on("pageerror", lambda exc: self.errors.append(str(exc)))

    def close(self) -> None:
        self.context.close()


@pytest.fixture
def tab(browser: Any, guarded: str) -> Iterator[Tab]:
    port = urlsplit(guarded).port
    t = Tab(browser, f"http://{HOST}:{port}")
    yield t
    t.close()
    assert not t.errors, t.errors


def plan_from_page(page: Any) -> None:
    page.fill("#source", json.dumps(REQUEST))
    page.click("#go")


def test_viewer_plans_with_a_token_kept_in_the_tab(tab: Tab) -> None:
    page = tab.page
    page.goto(tab.base + "/viewer")
    page.wait_for_function("window.formationViewer !== undefined")

    # No token: the service's 401, and the page says where the token goes.
    plan_from_page(page)
    page.wait_for_function("window.formationViewer.message().startsWith('HTTP')", timeout=60_000)
    message = page.evaluate("window.formationViewer.message()")
    assert "401" in message and "token" in message.lower(), message
    assert dataset(page)["status"] == ""

    # With the token typed in: planned, sent as a bearer header.
    page.fill("#token", TOKEN)
    plan_from_page(page)
    page.wait_for_function("document.documentElement.dataset.status !== ''", timeout=120_000)
    assert dataset(page)["status"] == "ok", page.evaluate("window.formationViewer.message()")
    posts = [r for r in tab.requests if r.method == "POST" and r.url.endswith("/transform")]
    assert len(posts) == 2
    assert "authorization" not in posts[0].headers
    assert posts[1].headers["authorization"] == f"Bearer {TOKEN}"

    # Kept in this tab only (sessionStorage), never in a URL or localStorage.
    assert TOKEN not in page.url
    assert all(TOKEN not in r.url for r in tab.requests)
    assert page.evaluate("JSON.stringify(localStorage)") == "{}"
    assert TOKEN in page.evaluate("JSON.stringify(sessionStorage)")
    assert page.get_attribute("#token", "type") == "password"

    # A reload in the same tab keeps it; planning again needs no typing.
    page.reload()
    page.wait_for_function("window.formationViewer !== undefined")
    assert page.input_value("#token") == TOKEN
    plan_from_page(page)
    page.wait_for_function("document.documentElement.dataset.status === 'ok'", timeout=120_000)

    # Forgetting it: cleared field, nothing stored, 401 again.
    page.fill("#token", "")
    assert TOKEN not in page.evaluate("JSON.stringify(sessionStorage)")
    assert not tab.outside, tab.outside


def test_a_new_tab_starts_without_the_token(browser: Any, guarded: str) -> None:
    first = Tab(browser, guarded)
    second = Tab(browser, guarded)
    try:
        first.page.goto(guarded + "/viewer")
        first.page.fill("#token", TOKEN)
        second.page.goto(guarded + "/viewer")
        second.page.wait_for_function("window.formationViewer !== undefined")
        assert second.page.input_value("#token") == ""
    finally:
        first.close()
        second.close()


def test_openapi_declares_the_bearer_scheme_on_the_guarded_routes(guarded: str) -> None:
    doc = httpx.get(guarded + "/openapi.json").json()
    schemes = doc["components"]["securitySchemes"]
    assert schemes["bearer"]["type"] == "http" and schemes["bearer"]["scheme"] == "bearer"
    for path, item in doc["paths"].items():
        for method, operation in item.items():
            security = operation.get("security")
            if path == "/healthz":
                assert security is None, (path, method)
            else:
                # This service requires the token: no anonymous alternative ({}).
                assert security == [{"bearer": []}], (path, method)
                assert "401" in operation["responses"], (path, method)
    # The same routes really are guarded, and /healthz and the docs are not.
    assert httpx.post(guarded + "/transform", json=REQUEST).status_code == 401
    for open_path in ("/healthz", "/docs", "/redoc", "/openapi.json"):
        assert httpx.get(guarded + open_path).status_code == 200, open_path


def test_committed_openapi_marks_the_token_optional() -> None:
    """The committed contract is made without tokens: the scheme is declared and each guarded
    route accepts it or nothing (``{}``), as a service without FORMATION_API_TOKENS does."""
    from api.service.openapi import DEFAULT_PATH

    doc = json.loads(DEFAULT_PATH.read_text())
    assert doc["components"]["securitySchemes"]["bearer"]["scheme"] == "bearer"
    assert doc["paths"]["/transform"]["post"]["security"] == [{"bearer": []}, {}]
    assert "security" not in doc["paths"]["/healthz"]["get"]


def test_docs_have_an_authorize_button_and_load_nothing_from_outside(tab: Tab) -> None:
    page = tab.page
    page.goto(tab.base + "/docs")
    page.wait_for_selector("button.authorize", timeout=30_000)
    page.wait_for_selector("text=/transform", timeout=30_000)
    page.wait_for_load_state("networkidle")
    # The Authorize dialog offers the bearer scheme.
    page.click("button.authorize")
    page.wait_for_selector("text=bearer (http, Bearer)", timeout=10_000)
    assert not tab.outside, tab.outside


def test_redoc_loads_nothing_from_outside(tab: Tab) -> None:
    page = tab.page
    page.goto(tab.base + "/redoc")
    page.wait_for_selector("text=Formation planner", timeout=30_000)
    page.wait_for_selector("text=/transform", timeout=30_000)
    page.wait_for_load_state("networkidle")
    assert not tab.outside, tab.outside
