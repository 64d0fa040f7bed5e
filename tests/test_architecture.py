"""The package's structure: one-way layers, no import cycles, no private names across modules."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "qpguide"


def test_import_linter_contracts_are_kept() -> None:
    """The layers contract of pyproject.toml: an upward import fails here and in CI."""
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-c", "import sys; from importlinter.cli import lint_imports_command; "
         "sys.exit(lint_imports_command())", str(ROOT / "pyproject.toml"),
         "--no-cache"], capture_output=True, text=True, cwd=ROOT, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 broken" in done.stdout


def _strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's algorithm (iterative): the strongly connected components of ``graph``."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                comp = []
                while True:
                    m = stack.pop()
                    on_stack.discard(m)
                    comp.append(m)
                    if m == node:
                        break
                out.append(comp)
    return out


def test_no_module_imports_itself_through_others() -> None:
    """No cycle in the module import graph (every import, also inside functions)."""
    grimp = pytest.importorskip("grimp")
    g = grimp.build_graph("qpguide")
    graph = {m: set(g.find_modules_directly_imported_by(m)) for m in g.modules}
    cycles = [sorted(c) for c in _strongly_connected(graph) if len(c) > 1]
    assert cycles == []
    # The check sees a cycle when there is one.
    assert _strongly_connected({"a": {"b"}, "b": {"a"}, "c": set()})[0] in (["b", "a"],
                                                                            ["a", "b"])


PUBLIC_UNDERSCORE = frozenset({"os._exit"})
"""Documented public functions whose names start with an underscore."""


def test_no_private_names_are_used_across_modules() -> None:
    """No ``from qpguide.x import _y``; no ``obj._attr`` on anything but ``self``/``cls``."""
    found = []
    for f in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(f.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("qpguide"):
                found += [f"{f.name}:{node.lineno} import {a.name}" for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")]
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and not node.attr.startswith("__")
                    and ast.unparse(node) not in PUBLIC_UNDERSCORE
                    and not (isinstance(node.value, ast.Name)
                             and node.value.id in ("self", "cls"))):
                found.append(f"{f.name}:{node.lineno} {ast.unparse(node)}")
    assert found == []
