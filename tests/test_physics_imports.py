"""simulator.physics imports only numpy, scipy, numba and the standard library."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import simulator.physics

ALLOWED = {"numpy", "scipy", "numba"}
PKG = Path(simulator.physics.__file__).parent


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module)
    return out


def test_only_allowed_imports():
    files = sorted(PKG.rglob("*.py"))
    assert len(files) >= 8
    bad = {}
    for f in files:
        for mod in _imports(f):
            top = mod.split(".")[0]
            if mod.startswith("simulator.physics") or top == "__future__":
                continue
            if top in ALLOWED or top in sys.stdlib_module_names:
                continue
            bad.setdefault(f.name, []).append(mod)
    assert not bad, bad


def test_no_print_in_library_code():
    for f in PKG.rglob("*.py"):
        tree = ast.parse(f.read_text())
        calls = [
            n
            for n in ast.walk(tree)
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "print"
        ]
        assert not calls, f.name
