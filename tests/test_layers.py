"""The package's layers: every import inside wireframe_fair stays in its own package or
points to a lower layer (docs/architecture.md), so no two packages read each other and a
module's place in the tree says what it may use; and no module imports another's
private names."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "wireframe_fair"

#: lowest first; a package (or top-level module) imports from itself and lower layers only
LAYERS = (
    ("errors", "tolerances", "modes", "jit", "files", "__version__"),
    ("curves",),
    ("model",),
    ("step",),
    ("quality", "flows"),
    ("constraints", "fitting"),
    ("report",),
    ("pipeline",),
    ("batching", "demo", "__init__"),
    ("commands",),
    ("cli",),
)
RANK = {name: i for i, layer in enumerate(LAYERS) for name in layer}


def _imports(path: Path) -> list[tuple[str, int]]:
    """``(imported package, line)`` for every import of wireframe_fair in ``path``."""
    rel = path.relative_to(ROOT).parts
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                if not (node.module or "").startswith("wireframe_fair"):
                    continue
                parts = node.module.split(".")[1:]
            else:
                here = list(rel[:-1])
                parts = here[:len(here) - (node.level - 1)] + (node.module or "").split(".")
                parts = [p for p in parts if p]
            names = parts[:1] or [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name.split(".")[1] for a in node.names
                     if a.name.startswith("wireframe_fair.")]
        else:
            continue
        out += [(n, node.lineno) for n in names]
    return out


def _package(path: Path) -> str:
    rel = path.relative_to(ROOT).parts
    return rel[0] if len(rel) > 1 else rel[0][:-3]


MODULES = sorted(ROOT.rglob("*.py"))


def test_every_package_has_a_layer():
    assert sorted({_package(p) for p in MODULES} - set(RANK)) == []


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_point_down(path):
    own = _package(path)
    upward = [f"line {line}: {name}" for name, line in _imports(path)
              if name in RANK and name != own and RANK[name] >= RANK[own]]
    assert upward == [], f"{path.relative_to(ROOT)} imports from its own or a higher layer"


def _private_imports(path: Path) -> list[str]:
    """Private names (``_x``) ``path`` imports from other wireframe_fair modules."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith(
                "wireframe_fair")):
            out += [f"line {node.lineno}: {a.name}" for a in node.names
                    if a.name.startswith("_") and not a.name.startswith("__")]
    return out


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_private_name_is_imported_across_modules(path):
    assert _private_imports(path) == []


def test_the_check_sees_a_private_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("from ._ocp import (edge_kind,\n    _flat_knots)\nfrom os import _exit\n")
    assert _private_imports(bad) == ["line 1: _flat_knots"]


def test_the_check_sees_an_upward_or_sideways_import(tmp_path, monkeypatch):
    root = tmp_path / "wireframe_fair"
    for pkg in ("curves", "quality"):
        (root / pkg).mkdir(parents=True)
    (root / "curves" / "bad.py").write_text("from ..pipeline import fairing\nfrom . import bspline\n")
    (root / "quality" / "side.py").write_text("import wireframe_fair.flows.stack\n")
    monkeypatch.setattr(f"{__name__}.ROOT", root)
    assert _imports(root / "curves" / "bad.py") == [("pipeline", 1), ("curves", 2)]
    for bad in (root / "curves" / "bad.py", root / "quality" / "side.py"):
        with pytest.raises(AssertionError, match="higher layer"):
            test_imports_point_down(bad)
