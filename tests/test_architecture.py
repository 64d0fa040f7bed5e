"""What lint-imports (run by CI) does not check: cycles through a package, private names."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "qpguide"


def test_no_module_imports_itself_through_others() -> None:
    """No cycle in the module import graph, every import counted (also inside functions).

    lint-imports' ``acyclic_siblings`` contract sees cycles between siblings only; this
    also sees a package and its own submodule importing each other
    (``qpguide.sim`` -> ``qpguide.sim.batch`` -> ``qpguide.sim``).
    """
    grimp = pytest.importorskip("grimp")
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = grimp.build_graph("qpguide")
    modules = sorted(g.modules)
    index = {m: i for i, m in enumerate(modules)}
    edges = [(index[a], index[b]) for a in modules
             for b in g.find_modules_directly_imported_by(a)]
    rows, cols = zip(*edges, strict=True)
    adjacency = coo_matrix(([1] * len(edges), (rows, cols)), shape=(len(modules),) * 2)
    _, labels = connected_components(adjacency, directed=True, connection="strong")
    members: dict[int, list[str]] = {}
    for m, label in zip(modules, labels, strict=True):
        members.setdefault(int(label), []).append(m)
    assert [c for c in members.values() if len(c) > 1] == []


PUBLIC_UNDERSCORE = frozenset({"os._exit", "struct._address"})
"""Documented public functions whose names start with an underscore, and the MuJoCo
bindings' address of a C struct (no public name), read in one place
(``qpguide.sim.plants.mujoco_model.struct_address``)."""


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
