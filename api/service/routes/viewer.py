"""``GET /viewer``: the plan viewer, a static page (``api/service/static/viewer/``, shipped in the
package) that plans a pasted or dropped request through ``POST /transform`` and animates the plan
on a canvas. No CDN: the page and its two assets are served from here, and ``formation view``
inlines the same files into one offline HTML file (:func:`standalone_html`).

The routes are not part of the contract (``include_in_schema=False``): they serve files, not JSON.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Any

from fastapi import APIRouter, HTTPException
from fastapi.responses import HTMLResponse, Response

VIEWER_DIR = Path(__file__).resolve().parent.parent / "static" / "viewer"

#: The assets the page loads, by name, with their media types: nothing else is served.
ASSETS = {
    "viewer.js": "text/javascript; charset=utf-8",
    "viewer.css": "text/css; charset=utf-8",
}

#: Markers in index.html that :func:`standalone_html` replaces with the inlined files and data.
CSS_LINK = '<link rel="stylesheet" href="viewer/viewer.css">'
JS_SCRIPT = '<script src="viewer/viewer.js"></script>'
DATA_SCRIPT = '<script id="formation-data" type="application/json"></script>'

router = APIRouter(tags=["viewer"], include_in_schema=False)


@lru_cache
def viewer_file(name: str) -> str:
    """The text of ``index.html`` or one of :data:`ASSETS` (read once)."""
    return (VIEWER_DIR / name).read_text(encoding="utf-8")


def embed_json(data: Any) -> str:
    """``data`` as JSON safe inside a ``<script>`` element: no ``<``, ``>`` or ``&`` characters
    (escaped as ``\\u003c`` ...), so no ``</script>`` in a string can end the element early."""
    text = json.dumps(data, allow_nan=False, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def standalone_html(plan: dict[str, Any], request: dict[str, Any] | None) -> str:
    """One self-contained HTML file that shows ``plan`` (a plan response) for ``request`` (a
    request, optional): the viewer's JS and CSS inlined and the data embedded; opens offline."""
    page = viewer_file("index.html")
    for marker in (CSS_LINK, JS_SCRIPT, DATA_SCRIPT):
        if marker not in page:
            raise RuntimeError(f"the viewer's index.html lost its marker {marker!r}")
    data = embed_json({"plan": plan, "request": request})
    script = viewer_file("viewer.js")
    if "</script" in script.lower():
        raise RuntimeError("viewer.js contains '</script' and cannot be inlined")
    page = page.replace(CSS_LINK, "<style>\n" + viewer_file("viewer.css") + "</style>")
    page = page.replace(DATA_SCRIPT, DATA_SCRIPT.replace("></", ">" + data + "</"))
    return page.replace(JS_SCRIPT, "<script>\n" + script + "</script>")


@router.get("/viewer", response_class=HTMLResponse)
def viewer_page() -> HTMLResponse:
    """The viewer page; its assets are under ``/viewer/``."""
    return HTMLResponse(viewer_file("index.html"))


@router.get("/viewer/{name}")
def viewer_asset(name: str) -> Response:
    """``viewer.js`` or ``viewer.css``; any other name is 404."""
    media_type = ASSETS.get(name)
    if media_type is None:
        raise HTTPException(404, f"no viewer asset {name!r}")
    return Response(viewer_file(name), media_type=media_type)


__all__ = ["router", "standalone_html", "viewer_file"]
