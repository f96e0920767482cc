"""Dependencies point one way: a walk over every module's imports keeps it so."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PROJECT = {"schemas", "service", "simulator", "dashboard_api", "clearmon"}
NUMERIC = {"numpy", "scipy", "numba"}


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module)
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            out.add("<relative>")
    return out


def modules(package: str) -> list[Path]:
    return sorted((REPO / package).rglob("*.py"))


def top(name: str) -> str:
    return name.split(".")[0]


def test_schemas_imports_nothing_of_the_project():
    for f in modules("schemas"):
        bad = {m for m in imports_of(f) if top(m) in PROJECT - {"schemas"}}
        assert not bad, f"{f.relative_to(REPO)} imports {bad}"


@pytest.mark.parametrize("package", ["service/dsp", "service/prognostics", "simulator/physics"])
def test_pure_maths_imports_only_numerics_and_stdlib(package):
    import sys

    stdlib = set(sys.stdlib_module_names)
    files = modules(package)
    assert files, f"{package} has no modules"
    for f in files:
        for m in imports_of(f):
            t = top(m)
            own = m.startswith(package.replace("/", ".")) or m == "<relative>"
            assert own or t in NUMERIC or t in stdlib or t == "__future__", (
                f"{f.relative_to(REPO)} imports {m}"
            )


def test_service_never_imports_simulator_or_api():
    for f in modules("service"):
        bad = {m for m in imports_of(f) if top(m) in {"simulator", "dashboard_api", "clearmon"}}
        assert not bad, f"{f.relative_to(REPO)} imports {bad}"


def test_transport_and_storage_stay_at_the_edges():
    allowed = {
        "zenoh": {"service/zenoh_io.py", "dashboard_api/zenoh_client.py"},
        "mcap": {"service/mcap_log.py", "service/mcap_read.py"},
    }
    for package in ("schemas", "service", "simulator", "dashboard_api"):
        for f in modules(package):
            rel = str(f.relative_to(REPO))
            for m in imports_of(f):
                for lib, homes in allowed.items():
                    if top(m) == lib:
                        assert rel in homes, f"{rel} imports {lib}"
