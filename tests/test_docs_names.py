"""The documents cite only code that exists: every repository path in backticks (``planner/
smooth/``, ``sim/fig5.py``), every dotted name of the product (``planner.smooth.smooth_plan``)
resolves, every backticked name in the parentheses after a module path (```planner/geometry.py`
(`closest_approach`)``) is defined in it (at module level or in one of its classes), and every
backticked CamelCase name (``Trajectory``, ``MobiusResult.invert``) is a class or function of the
product. Renaming or moving one without the documents fails here."""

from __future__ import annotations

import ast
import importlib
import re
from functools import cache
from pathlib import Path

import pytest

from api.contract import schemas as s

ROOT = Path(__file__).resolve().parent.parent
DOCS = ("README.md", "docs/model.md", "docs/contract.md")
PACKAGES = ("planner", "sim", "api", "formation_client", "bench")
PATH = re.compile(r"`((?:planner|sim|api|formation_client|bench|tests|docs|openapi)/[^`\s]*)`")
DOTTED = re.compile(r"`((?:planner|sim|api|formation_client|bench)(?:\.\w+)+)`")
PATH_THEN_NAMES = re.compile(r"`((?:planner|sim|api|formation_client|bench)/[^`\s]*)` \(")
CAMEL = re.compile(r"`([A-Z][a-z0-9]+[A-Z]\w*(?:\.\w+)?)`")
IDENTIFIER = re.compile(r"[A-Za-z_]\w*(?:\.\w+)?")


@cache
def definitions() -> dict[str, frozenset[str]]:
    """File (relative path) -> the names it defines at module level, and ``Class.member`` for
    its classes' methods and annotated fields."""
    out: dict[str, frozenset[str]] = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            names: set[str] = set()
            for node in ast.parse(path.read_text(encoding="utf-8")).body:
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                    names.add(node.name)
                if isinstance(node, ast.ClassDef):
                    for member in node.body:
                        if isinstance(member, ast.FunctionDef | ast.AsyncFunctionDef):
                            names.add(f"{node.name}.{member.name}")
                        elif isinstance(member, ast.AnnAssign) and isinstance(
                            member.target, ast.Name
                        ):
                            names.add(f"{node.name}.{member.target.id}")
                targets = node.targets if isinstance(node, ast.Assign) else []
                if isinstance(node, ast.AnnAssign):
                    targets = [node.target]
                names.update(t.id for t in targets if isinstance(t, ast.Name))
            out[path.relative_to(ROOT).as_posix()] = frozenset(names)
    return out


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    if parts[0] == "planner" and parts[1] in s.PlannerSpec.model_fields:
        return True  # a request field (`planner.smoothness`), not a module
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        try:
            for attr in parts[k:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return False
        return True
    return False


def _groups(text: str) -> list[tuple[str, str]]:
    """Each module path followed by a parenthesis, and the parenthesis' text (nesting kept)."""
    out = []
    for match in PATH_THEN_NAMES.finditer(text):
        depth, end = 1, match.end()
        while end < len(text) and depth:
            depth += {"(": 1, ")": -1}.get(text[end], 0)
            end += 1
        out.append((match.group(1).rstrip("/"), text[match.end() : end - 1]))
    return out


def missing(text: str) -> list[str]:
    """What ``text`` (a document) cites that the code does not have, one line each."""
    found = definitions()
    everything = frozenset().union(*found.values())
    paths = [p for p in PATH.findall(text) if "<" not in p]  # `planner/targets/<kind>.py`
    gone = [f"path {p}" for p in paths if not (ROOT / p.rstrip("/")).exists()]
    gone += [f"name {name}" for name in DOTTED.findall(text) if not _resolves(name)]
    for base, group in _groups(text):
        files = [f for f in found if f == base or f.startswith(base + "/")]
        names = frozenset().union(*(found[f] for f in files))
        names |= {name.rpartition(".")[2] for name in names}  # `body_radius` of a class there
        for token in re.findall(r"`([^`]+)`", group):
            if token.endswith(".py"):
                if not any(f.startswith(base) and f.endswith("/" + token) for f in found):
                    gone.append(f"file {token} in {base}")
            elif IDENTIFIER.fullmatch(token) and token not in names:
                gone.append(f"name {token} in {base}")
    gone += [f"name {name}" for name in CAMEL.findall(text) if name not in everything]
    return sorted(set(gone))


@pytest.mark.parametrize("doc", DOCS)
def test_every_code_name_a_document_cites_exists(doc: str) -> None:
    assert missing((ROOT / doc).read_text(encoding="utf-8")) == []


def test_the_check_finds_what_is_gone_and_nothing_else() -> None:
    text = (
        "See `planner/smooth/gone.py`, `planner.smooth.no_such_function`, `planner/geometry.py`"
        " (`closest_approach`, `no_such_helper`), `planner/trajectory/` (`gone.py`, `auto.py`)"
        " and `NoSuchClass`; but `planner.smooth.smooth_plan`, `Trajectory`,"
        " `MobiusResult.invert` and the request field `planner.method` exist."
    )
    assert missing(text) == [
        "file gone.py in planner/trajectory",
        "name NoSuchClass",
        "name no_such_helper in planner/geometry.py",
        "name planner.smooth.no_such_function",
        "path planner/smooth/gone.py",
    ]
