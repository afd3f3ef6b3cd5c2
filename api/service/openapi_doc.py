"""The service's OpenAPI document, corrected to say what the service really answers: every error
is problem+json (FastAPI would also list application/json, and document validation errors as its
own HTTPValidationError, which the handlers in :mod:`api.service.problems` replace)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi import FastAPI

from api.service.middleware import OPEN_PATHS
from api.service.problems import PROBLEM_JSON
from api.service.settings import Settings

#: The one security scheme: ``Authorization: Bearer <token>``, a token of FORMATION_API_TOKENS.
BEARER_SCHEME = {
    "bearer": {
        "type": "http",
        "scheme": "bearer",
        "description": (
            "One of the service's FORMATION_API_TOKENS. Required on every route but /healthz "
            "and the documentation when the service has tokens; a service without tokens "
            "accepts requests with or without it."
        ),
    }
}


def _enforced_limits(document: dict[str, Any], settings: Settings) -> None:
    """Write the limits this service enforces into the schema (the models allow the largest any
    service may be configured with): robots, time limit, requests per job."""
    schemas = document.get("components", {}).get("schemas", {})

    def prop(model: str, name: str) -> dict[str, Any]:
        return schemas.get(model, {}).get("properties", {}).get(name, {})

    prop("PointsSpec", "points")["maxItems"] = settings.max_robots
    prop("PolygonParams", "n")["maximum"] = settings.max_robots
    prop("PlannerSpec", "time_limit_s")["maximum"] = settings.max_time_limit_s
    jobs = document.get("paths", {}).get("/jobs", {}).get("post", {})
    body = jobs.get("requestBody", {}).get("content", {}).get("application/json", {})
    requests = body.get("schema", {}).get("properties", {}).get("requests")
    if requests is not None:
        requests.update({"minItems": 1, "maxItems": settings.jobs_max_requests})
        body["schema"]["additionalProperties"] = False


def _problem(description: str) -> dict[str, Any]:
    return {
        "description": description,
        "content": {PROBLEM_JSON: {"schema": {"$ref": "#/components/schemas/ProblemDetails"}}},
    }


#: Answers any route can give at the door (middleware), documented on every operation.
DOOR_ANSWERS = {
    "401": _problem("A valid bearer token is required (FORMATION_API_TOKENS is set)"),
    "500": _problem("A server bug: `error_id` names the logged error"),
    "503": _problem("Too many requests in flight, or no planning process free; see Retry-After"),
}
BODY_ANSWERS = {"415": _problem("The body is not JSON (application/json)")}


def _is_open(route: str) -> bool:
    return any(route == p or route.startswith(p + "/") for p in OPEN_PATHS)


def _security(document: dict[str, Any], settings: Settings) -> None:
    """Declare the bearer scheme and put it on every guarded operation: required when this
    service has tokens, else optional (``{}``, no authentication, is the other choice)."""
    document.setdefault("components", {}).setdefault("securitySchemes", {}).update(BEARER_SCHEME)
    requirement: list[dict[str, list[str]]] = [{"bearer": []}]
    if not settings.tokens():
        requirement.append({})
    for route, path in document.get("paths", {}).items():
        if _is_open(route):
            continue
        for operation in path.values():
            operation["security"] = [dict(r) for r in requirement]


def problem_only_openapi(app: FastAPI, settings: Settings) -> Callable[[], dict[str, Any]]:
    """``app.openapi`` with every error answer documented as problem+json only, the answers of
    the middleware on every operation, the bearer scheme, and the limits of ``settings``."""
    build = app.openapi
    problem_ref = {"$ref": "#/components/schemas/ProblemDetails"}

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            document = build()
            for route, path in document.get("paths", {}).items():
                for method, operation in path.items():
                    answers = operation.setdefault("responses", {})
                    if route != "/healthz":
                        for code, doc in DOOR_ANSWERS.items():
                            answers.setdefault(code, doc)
                    if method == "post":
                        for code, doc in BODY_ANSWERS.items():
                            answers.setdefault(code, doc)
                    for code, answer in operation.get("responses", {}).items():
                        content = answer.get("content", {})
                        if code.startswith("4") and PROBLEM_JSON in content:
                            content.pop("application/json", None)
                        schema = content.get("application/json", {}).get("schema", {})
                        if code == "422" and schema.get("$ref", "").endswith("HTTPValidationError"):
                            answer["description"] = "Invalid request: `errors` names each field"
                            answer["content"] = {PROBLEM_JSON: {"schema": problem_ref}}
            schemas = document.get("components", {}).get("schemas", {})
            for name in ("HTTPValidationError", "ValidationError"):
                schemas.pop(name, None)
            _enforced_limits(document, settings)
            _security(document, settings)
            app.openapi_schema = document
        return app.openapi_schema

    return openapi
