"""Shared pytest hooks: the schemathesis run reports its count of cases in the summary."""

from __future__ import annotations

from typing import Any


def pytest_terminal_summary(terminalreporter: Any) -> None:
    from tests import test_schemathesis

    counts = getattr(test_schemathesis, "COUNTS", None)
    if counts and counts["cases"]:
        terminalreporter.write_line(
            f"schemathesis: {counts['cases']} generated cases against a real server, "
            f"{counts['failures']} failures"
        )
