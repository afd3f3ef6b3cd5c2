"""formation_client stands alone: it imports nothing of the service, and works in a project that
has its own ``api`` package (which shadows ours), against the REAL service in a subprocess."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.requests import POLYGON_TO_LINE
from tests.servers import running_server

ROOT = Path(__file__).resolve().parent.parent
#: Top-level modules the client must not import (the service's packages and its web stack).
FORBIDDEN = ["api", "planner", "sim", "pydantic", "pydantic_core", "fastapi", "starlette"]


def user_env() -> dict[str, str]:
    """The environment of a user's process: this venv's packages, nothing put on PYTHONPATH."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


@pytest.fixture(scope="module")
def base_url() -> Iterator[str]:
    with running_server(pool_size="1", max_time_limit_s="60") as url:
        yield url


def run_python(args: list[str], cwd: Path) -> dict:
    """Run ``python *args`` in ``cwd``; its last stdout line is JSON."""
    cmd = [sys.executable, *args]
    done = subprocess.run(cmd, cwd=cwd, env=user_env(), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f"exit {done.returncode}\n{done.stdout}\n{done.stderr}"
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_import_pulls_in_nothing_of_the_service(tmp_path: Path) -> None:
    code = textwrap.dedent(
        f"""
        import json, sys
        import formation_client
        from formation_client import AsyncClient, Client, InvalidRequest, TransformPlan
        loaded = sorted({{name.split(".")[0] for name in sys.modules}} & set({FORBIDDEN!r}))
        print(json.dumps({{"loaded": loaded, "file": formation_client.__file__}}))
        """
    )
    out = run_python(["-c", code], cwd=tmp_path)
    assert out["loaded"] == []
    assert Path(out["file"]).resolve() == ROOT / "formation_client" / "__init__.py"


def test_a_project_with_its_own_api_package_uses_the_client(tmp_path: Path, base_url: str) -> None:
    project = tmp_path / "userproject"
    (project / "api").mkdir(parents=True)
    (project / "api" / "__init__.py").write_text('NAME = "user\'s api"\n')
    (project / "api" / "client.py").write_text("raise ImportError('the user\\'s api.client')\n")
    (project / "request.json").write_text(json.dumps(POLYGON_TO_LINE))
    (project / "main.py").write_text(
        textwrap.dedent(
            """
            import json, sys
            import api
            assert api.NAME == "user's api", api.__file__
            from formation_client import Client

            with open("request.json") as f:
                request = json.load(f)
            with Client(sys.argv[1]) as client:
                plan = client.transform(request)
            print(json.dumps({
                "api_name": sys.modules["api"].NAME,
                "api_file": api.__file__,
                "service_modules": sorted({"planner", "sim"} & set(sys.modules)),
                "status": plan.status,
                "ok": plan.ok,
                "times": len(plan.times),
                "waypoints": list(plan.waypoints.shape),
                "goals": list(plan.goals.shape),
            }))
            """
        )
    )
    out = run_python(["main.py", base_url], cwd=project)
    assert out["api_name"] == "user's api"
    assert Path(out["api_file"]).resolve() == (project / "api" / "__init__.py").resolve()
    assert out["service_modules"] == []
    assert out["status"] == "ok" and out["ok"] is True
    assert out["times"] >= 2
    assert out["waypoints"] == [out["times"], 6, 2]
    assert out["goals"] == [6, 2]
