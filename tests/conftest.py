"""Shared pytest hooks: the schemathesis run reports its count of cases in the summary, and the
tests listed in ``tests/slow_tests.txt`` (each took a second or more, or is in a file listed
whole) are marked ``slow``, so ``make test-fast`` (``-m "not slow"``) runs the rest.

``pytest --write-slow-list`` rewrites that list from the run's own durations (setup, call and
teardown of each test summed); run it on the whole suite (``make slow-list``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

SLOW_LIST = Path(__file__).with_name("slow_tests.txt")
#: A test that takes this long (s, setup and teardown included) or more is slow.
SLOW_S = 1.0

_durations: dict[str, float] = {}


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--write-slow-list",
        action="store_true",
        help=f"rewrite {SLOW_LIST.name} with the tests of this run that took {SLOW_S:g} s or more",
    )


def slow_tests() -> set[str]:
    """The entries of ``tests/slow_tests.txt``, one a line (``#`` starts a comment): a test's
    node id, or a file (every test in it is slow)."""
    if not SLOW_LIST.exists():
        return set()
    lines = (line.split("#", 1)[0].strip() for line in SLOW_LIST.read_text().splitlines())
    return {line for line in lines if line}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    slow = slow_tests()
    for item in items:
        if item.nodeid in slow or item.nodeid.split("::", 1)[0] in slow:
            item.add_marker(pytest.mark.slow)


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    _durations[report.nodeid] = _durations.get(report.nodeid, 0.0) + report.duration


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if not session.config.getoption("--write-slow-list") or not _durations:
        return
    slow = sorted(node for node, took in _durations.items() if took >= SLOW_S)
    header = (
        f"# Tests that took {SLOW_S:g} s or more (setup, call and teardown), marked slow by\n"
        "# tests/conftest.py; written by `make slow-list` (pytest --write-slow-list).\n"
    )
    SLOW_LIST.write_text(header + "".join(f"{node}\n" for node in slow))


def pytest_terminal_summary(terminalreporter: Any) -> None:
    from tests import test_schemathesis

    counts = getattr(test_schemathesis, "COUNTS", None)
    if counts and counts["cases"]:
        terminalreporter.write_line(
            f"schemathesis: {counts['cases']} generated cases against a real server, "
            f"{counts['failures']} failures"
        )
