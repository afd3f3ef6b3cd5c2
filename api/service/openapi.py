"""Write the service's OpenAPI document to ``openapi/openapi.json`` (``make openapi``), or with
``--check`` fail when the committed file and the app disagree (CI and ``tests/test_api_openapi``).

    python -m api.service.openapi [--check] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any

from api.contract.schemas import CONTRACT_VERSION
from api.service.app import create_app
from api.service.settings import Settings

log = logging.getLogger(__name__)

DEFAULT_PATH = Path(__file__).resolve().parents[2] / "openapi" / "openapi.json"


def openapi_document() -> dict[str, Any]:
    """The app's OpenAPI schema with ``info.version`` = the contract version."""
    # Fixed settings so the document does not depend on the environment of whoever exports it.
    document = create_app(Settings(pool_size=1)).openapi()
    document["info"]["version"] = CONTRACT_VERSION
    return document


def render(document: dict[str, Any]) -> str:
    return json.dumps(document, indent=2, sort_keys=True, ensure_ascii=False) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m api.service.openapi", description=__doc__)
    parser.add_argument("--check", action="store_true", help="fail if the file is out of date")
    parser.add_argument("--out", type=Path, default=DEFAULT_PATH, help="the OpenAPI file")
    args = parser.parse_args(argv)
    text = render(openapi_document())
    if args.check:
        current = args.out.read_text() if args.out.exists() else ""
        if current != text:
            sys.stderr.write(
                f"{args.out} is out of date with the app: run `python -m api.service.openapi`\n"
            )
            return 1
        sys.stdout.write(f"{args.out} is up to date (contract {CONTRACT_VERSION})\n")
        return 0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    sys.stdout.write(f"wrote {args.out} (contract {CONTRACT_VERSION})\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
