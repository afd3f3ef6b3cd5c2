"""``GET /docs`` (Swagger UI) and ``GET /redoc`` (ReDoc): the interactive documentation, from the
copies of both that the fastapi-offline package ships (served under ``/static-offline-docs``).

Offline means the browser loads nothing from anywhere else, which the bundles alone do not
promise: Swagger UI shows a badge image from validator.swagger.io for a service not on a local
address, and ReDoc's side menu an image from cdn.redoc.ly. So Swagger UI's validator is off,
and both pages carry a Content-Security-Policy that allows only the service itself (and
``data:``/``blob:`` URLs the bundles make): a browser refuses any other load, whatever the
bundles' code tries.

The routes are not part of the contract (``include_in_schema=False``).
"""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.openapi.docs import (
    get_redoc_html,
    get_swagger_ui_html,
    get_swagger_ui_oauth2_redirect_html,
)
from fastapi.responses import HTMLResponse

#: Where fastapi-offline mounts its copies of Swagger UI and ReDoc.
STATIC = "/static-offline-docs"
#: Swagger UI's options: no online validator (its badge is an image from validator.swagger.io).
SWAGGER_PARAMETERS = {"validatorUrl": None}
#: Everything from the service itself; the inline bootstrap scripts and styles of both pages,
#: and the data:/blob: URLs the bundles make (fonts, icons, ReDoc's search worker).
CONTENT_SECURITY_POLICY = "; ".join(
    (
        "default-src 'self'",
        "script-src 'self' 'unsafe-inline'",
        "style-src 'self' 'unsafe-inline'",
        "img-src 'self' data:",
        "font-src 'self' data:",
        "worker-src 'self' blob:",
        "connect-src 'self'",
        "frame-ancestors 'self'",
    )
)

router = APIRouter(include_in_schema=False)


def _offline(page: HTMLResponse) -> HTMLResponse:
    page.headers["content-security-policy"] = CONTENT_SECURITY_POLICY
    return page


def _root(request: Request) -> str:
    return str(request.scope.get("root_path") or "")


@router.get("/docs")
async def swagger_ui(request: Request) -> HTMLResponse:
    """Swagger UI for the service's OpenAPI document (Authorize takes the bearer token)."""
    root = _root(request)
    app = request.app
    return _offline(
        get_swagger_ui_html(
            openapi_url=f"{root}{app.openapi_url}",
            title=f"{app.title} - Swagger UI",
            oauth2_redirect_url=f"{root}{app.swagger_ui_oauth2_redirect_url}",
            swagger_js_url=f"{root}{STATIC}/swagger-ui-bundle.js",
            swagger_css_url=f"{root}{STATIC}/swagger-ui.css",
            swagger_favicon_url=f"{root}{STATIC}/favicon.png",
            swagger_ui_parameters=SWAGGER_PARAMETERS,
        )
    )


@router.get("/docs/oauth2-redirect")
async def swagger_ui_redirect() -> HTMLResponse:
    return _offline(get_swagger_ui_oauth2_redirect_html())


@router.get("/redoc")
async def redoc(request: Request) -> HTMLResponse:
    """ReDoc for the service's OpenAPI document."""
    root = _root(request)
    app = request.app
    return _offline(
        get_redoc_html(
            openapi_url=f"{root}{app.openapi_url}",
            title=f"{app.title} - ReDoc",
            redoc_js_url=f"{root}{STATIC}/redoc.standalone.js",
            redoc_favicon_url=f"{root}{STATIC}/favicon.png",
            with_google_fonts=False,
        )
    )


__all__ = ["CONTENT_SECURITY_POLICY", "router"]
