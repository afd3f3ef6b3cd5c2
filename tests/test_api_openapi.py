"""The committed contract (openapi/openapi.json) is what the app serves."""

from __future__ import annotations

import json

from api.contract.schemas import CONTRACT_VERSION
from api.service.openapi import DEFAULT_PATH, main, openapi_document, render


def test_committed_file_matches_the_app() -> None:
    assert DEFAULT_PATH.read_text() == render(openapi_document()), (
        "openapi/openapi.json is out of date: run `python -m api.service.openapi`"
    )


def test_check_flag(tmp_path, capsys) -> None:
    stale = tmp_path / "openapi.json"
    stale.write_text("{}\n")
    assert main(["--check", "--out", str(stale)]) == 1
    assert main(["--out", str(stale)]) == 0
    assert main(["--check", "--out", str(stale)]) == 0


def test_document_carries_version_examples_and_problem_errors() -> None:
    doc = json.loads(DEFAULT_PATH.read_text())
    assert doc["info"]["version"] == CONTRACT_VERSION
    schemas = doc["components"]["schemas"]
    for name in ("TransformRequest", "PlanResponse", "ValidateRequest", "FormationResponse"):
        assert schemas[name].get("examples"), name
    assert set(doc["paths"]) >= {"/transform", "/formations", "/validate", "/healthz", "/version"}
    for path in ("/transform", "/formations", "/validate"):
        responses = doc["paths"][path]["post"]["responses"]
        for code in ("400", "413", "422"):
            assert list(responses[code]["content"]) == ["application/problem+json"], (path, code)
    text = json.dumps(doc)
    assert "HTTPValidationError" not in text  # every 422 is documented as a problem
