"""The architecture: planner/ is a pure core (importing it, and planning with it, brings no web,
plotting or I/O), sim/ imports planner/ only, the client imports none of ours, and no module of
the product (planner, sim, api, formation_client) imports itself through others."""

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


#: The product's packages: no import circle anywhere among them.
PRODUCT = ("planner", "sim", "api", "formation_client")


def _graph(*tops: str) -> dict[str, set[str]]:
    """Module -> the modules of ``tops`` it imports: module-level, function-level and
    ``TYPE_CHECKING`` imports alike (a lazy import does not make a circle go away, it hides it).
    An edge to a package is an edge to its ``__init__`` only."""
    modules = {}
    for top in tops:
        for path in sorted((ROOT / top).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            modules[name] = path
    return {
        name: {m for m in _imports(path, name) if m in modules and m != name}
        for name, path in modules.items()
    }


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One circle (``[a, b, ..., a]``) through each strongly connected set of modules that has
    one (Tarjan's algorithm, iterative), sorted so a failure reads the same every run."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[set[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                    if member == node:
                        break
                if len(component) > 1:
                    components.append(component)
    return sorted(_walk_circle(graph, component) for component in components)


def _walk_circle(graph: dict[str, set[str]], component: set[str]) -> list[str]:
    """A shortest circle from the first module of ``component`` back to itself (breadth first)."""
    start = min(component)
    came_from: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for nxt in sorted(graph[node] & component):
                if nxt == start:
                    trail = [node]
                    while trail[-1] != start:
                        trail.append(came_from[trail[-1]])
                    return [start, *reversed(trail[:-1]), start] if node != start else [start]
                if nxt not in came_from:
                    came_from[nxt] = node
                    following.append(nxt)
        frontier = following
    raise AssertionError(f"no circle in the component {sorted(component)}")


def test_the_circle_finder_finds_a_circle_and_only_a_circle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"d"}}
    assert _circles(graph) == [["a", "b", "c", "a"]]
    assert _circles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_no_import_circle_anywhere_in_the_product() -> None:
    graph = _graph(*PRODUCT)
    assert len(graph) > 100  # the whole product was read
    circles = _circles(graph)
    assert not circles, "import circles: " + "; ".join(" -> ".join(c) for c in circles)


def test_sim_imports_only_planner_and_the_client_nothing_of_ours() -> None:
    for top, allowed in (("sim", {"planner", "sim"}), ("formation_client", {"formation_client"})):
        ours = {"api", "planner", "sim", "formation_client", "bench"}
        for path in (ROOT / top).rglob("*.py"):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            used = {m.split(".")[0] for m in _imports(path, name)} & ours
            assert used <= allowed, f"{name} imports {sorted(used - allowed)}"
