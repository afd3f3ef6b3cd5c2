"""The architecture: planner/ is a pure core (importing it, and planning with it, brings no web,
plotting or I/O), sim/ imports planner/ only, the client imports none of ours, and api/ has no
import circle."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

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


ROOT = Path(__file__).resolve().parent.parent


def _imports(path: Path, module: str) -> set[str]:
    """Every module ``module`` (at ``path``) imports, at any depth of the file (lazy ones too)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return found


def _graph(top: str) -> dict[str, set[str]]:
    modules = {}
    for path in sorted((ROOT / top).rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        modules[name] = path
    return {
        name: {m for m in _imports(path, name) if m in modules and m != name}
        for name, path in modules.items()
    }


def test_no_import_circle_inside_api() -> None:
    graph = _graph("api")
    # Packages re-export their modules; an edge to a package is an edge to its __init__ only.
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = trail[trail.index(nxt) :] + [nxt] if nxt in trail else [node, nxt]
                raise AssertionError("import circle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt, [*trail, nxt])
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])


def test_sim_imports_only_planner_and_the_client_nothing_of_ours() -> None:
    for top, allowed in (("sim", {"planner", "sim"}), ("formation_client", {"formation_client"})):
        ours = {"api", "planner", "sim", "formation_client", "bench"}
        for path in (ROOT / top).rglob("*.py"):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            used = {m.split(".")[0] for m in _imports(path, name)} & ours
            assert used <= allowed, f"{name} imports {sorted(used - allowed)}"
