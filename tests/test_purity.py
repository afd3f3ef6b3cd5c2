"""planner/ is a pure core: importing it (and planning with it) brings no web, plotting or I/O."""

from __future__ import annotations

import subprocess
import sys

FORBIDDEN = [
    "fastapi",
    "pydantic",
    "matplotlib",
    "uvicorn",
    "httpx",
    "dask",
    "sqlite3",
    "api",
    "sim",
]


def test_planner_imports_nothing_from_the_edges():
    code = (
        "import sys, planner, planner.transformation, planner.trajectory as t\n"
        "t.load_planners()\n"
        f"bad = [m for m in {FORBIDDEN!r} if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"planner pulled in: {out.stdout.strip()}"
