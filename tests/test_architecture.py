"""The package's imports go down the layers and never in a circle (docs/architecture.md).

Every import counts, at module level or inside a function (the commands import lazily, and a
lazy import is a dependency all the same).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "impplan_cli"
SHARED = ("errors", "naming", "memory", "outputs", "jitcache")
"""Top-level modules every layer may use; they use nothing but each other."""

MAY_IMPORT: dict[str, set[str]] = {
    "shared": {"shared"},
    "core": {"core", "shared"},
    "logs": {"logs", "core", "shared"},
    "files": {"files", "logs", "core", "shared"},
    "signals": {"signals", "logs", "files", "core", "shared"},
    "report": {"report", "signals", "logs", "files", "core", "shared"},
    "api": {"api", "report", "signals", "logs", "files", "core", "shared"},
    "cli": {"cli", "api", "report", "signals", "logs", "files", "core", "shared"},
    "package": {"cli", "shared"},
}
"""For each layer, the layers its modules may import (docs/architecture.md)."""

TYPE_ONLY: dict[str, set[str]] = {"report": {"api"}}
"""Layers whose result types a layer may name in annotations only (under ``TYPE_CHECKING``):
the figures take the commands' results, and import nothing of ``api`` when they run."""


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def layer(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1 or parts[1] in ("__main__",):
        return "package"
    return "shared" if parts[1] in SHARED else parts[1]


def _type_checking_blocks(tree: ast.AST) -> set[int]:
    """ids of the nodes inside ``if TYPE_CHECKING:`` blocks."""
    inside: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            inside |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return inside


def imports(module: str, *, type_only: bool = False) -> set[str]:
    """The package's modules that ``module`` imports when it runs (``from pkg import mod``
    names the module; ``from mod import name`` the module that holds the name); with
    ``type_only``, those it imports under ``TYPE_CHECKING`` instead."""
    path = MODULES[module]
    found: set[str] = set()
    tree = ast.parse(path.read_text(encoding="utf-8"))
    typing_only = _type_checking_blocks(tree)
    for node in ast.walk(tree):
        if (id(node) in typing_only) != type_only:
            continue
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")[: -node.level + (path.name == "__init__.py")]
                source = ".".join([*base, *([node.module] if node.module else [])])
            else:
                source = node.module or ""
            found |= {f"{source}.{alias.name}" for alias in node.names} | {source}
    known = set()
    for name in found:
        while name and name not in MODULES:
            name = name.rpartition(".")[0]
        if name and name != module and not module.startswith(f"{name}."):
            known.add(name)
    return known


GRAPH = {module: imports(module) for module in MODULES}
TYPE_GRAPH = {module: imports(module, type_only=True) for module in MODULES}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_the_walk_sees_the_imports() -> None:
    assert len(MODULES) > 80
    assert "impplan_cli.signals.profile" in GRAPH["impplan_cli.signals.extract"]
    assert "impplan_cli.core.planning.online" in GRAPH["impplan_cli.core.planning"]
    # a lazy import inside a function counts
    assert "impplan_cli.api.errors" in GRAPH["impplan_cli.cli.errors_cmd"]


def test_no_import_circles() -> None:
    assert cycles(GRAPH) == []


def test_cycle_finder_finds_a_circle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]


@pytest.mark.parametrize("name", sorted(MAY_IMPORT))
def test_imports_go_down_the_layers(name: str) -> None:
    wrong = [
        f"{module} imports {target}"
        for module, targets in GRAPH.items()
        if layer(module) == name
        for target in sorted(targets)
        if layer(target) not in MAY_IMPORT[name]
    ]
    wrong += [
        f"{module} names {target} in annotations"
        for module, targets in TYPE_GRAPH.items()
        if layer(module) == name
        for target in sorted(targets)
        if layer(target) not in MAY_IMPORT[name] | TYPE_ONLY.get(name, set())
    ]
    assert not wrong, "; ".join(wrong)


def test_every_folder_says_what_it_holds_and_may_import() -> None:
    for init in PACKAGE.rglob("__init__.py"):
        if init.parent == PACKAGE or "cli" in init.parts or "api" in init.parts:
            continue
        doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"))) or ""
        assert "May import" in doc or "may import" in doc, f"{init} does not say what it may import"


def test_no_folder_is_a_heap() -> None:
    """About a dozen modules at most per folder, as the style guide asks."""
    for folder in [PACKAGE, *(p for p in PACKAGE.rglob("*") if p.is_dir())]:
        if folder.name == "__pycache__":
            continue
        count = len([p for p in folder.glob("*.py") if p.name != "__init__.py"])
        assert count <= 14, f"{folder} holds {count} modules"


def test_architecture_doc_names_every_folder() -> None:
    """docs/architecture.md draws every folder of the package, and only folders that exist."""
    import re

    doc = (PACKAGE.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    drawing = doc.split("```")[1]
    drawn = set(re.findall(r"^\s*(?:\|\s*)?([a-z_]+)/", drawing, flags=re.M))
    folders = {p.name for p in PACKAGE.rglob("*") if p.is_dir() and (p / "__init__.py").exists()}
    assert drawn == folders
    for module in SHARED:
        assert f"{module}.py" in drawing
