"""The service's OpenAPI document, corrected to say what the service really answers: every error
is problem+json (FastAPI would also list application/json, and document validation errors as its
own HTTPValidationError, which the handlers in :mod:`api.service.problems` replace)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi import FastAPI

from api.service.problems import PROBLEM_JSON


def problem_only_openapi(app: FastAPI) -> Callable[[], dict[str, Any]]:
    """``app.openapi`` with every error answer documented as problem+json only."""
    build = app.openapi
    problem_ref = {"$ref": "#/components/schemas/ProblemDetails"}

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            document = build()
            for path in document.get("paths", {}).values():
                for operation in path.values():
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
            app.openapi_schema = document
        return app.openapi_schema

    return openapi
