"""Dependencies point one way: the README's architecture table is the rule, and a walk over
every module's imports keeps the code and the table equal.

Each row of the table names packages (``service/dsp/``) or modules (``service/zenoh_io.py``) and
what they may import. A module belongs to the row of its longest matching path. It may import
the standard library, the modules of its own row and the entries its row lists (an entry
``service.dsp`` also allows ``service.dsp.trend``), nothing else; every entry is used by some
module of its row, so the table never allows more than the code needs. ``everything`` is not
checked.
"""

from __future__ import annotations

import ast
import importlib.util
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PROJECT = ("schemas", "service", "simulator", "dashboard_api", "clearmon")
EVERYTHING = "everything"
STDLIB = set(sys.stdlib_module_names) | {"__future__"}


@dataclass(frozen=True)
class Row:
    """One row of the architecture table: its paths and what its modules may import."""

    paths: tuple[str, ...]
    may_import: tuple[str, ...]

    @property
    def name(self) -> str:
        return ", ".join(self.paths)


def architecture_table(readme: str) -> list[Row]:
    """The rows of the first table under ``## Architecture`` in ``readme``."""
    section = readme.split("\n## Architecture\n", 1)[1].split("\n## ", 1)[0]
    lines = [ln for ln in section.splitlines() if ln.startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    assert header[-1] == "may import", header
    rows = []
    for ln in lines[2:]:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        paths = tuple(re.findall(r"`([^`]+)`", cells[0]))
        entries = tuple(e.strip() for e in cells[-1].split(",") if e.strip())
        assert paths and entries, f"README architecture row without paths or entries: {ln}"
        rows.append(Row(paths, entries))
    return rows


ROWS = architecture_table((REPO / "README.md").read_text(encoding="utf-8"))


def module_name(path: Path) -> str:
    """``service/dsp/trend.py`` -> ``service.dsp.trend``; ``pkg/__init__.py`` -> ``pkg``."""
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_project_module(name: str) -> bool:
    p = REPO.joinpath(*name.split("."))
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


def imports_of(path: Path) -> set[str]:
    """Every module ``path`` imports, at the top or inside functions, as absolute names.

    ``from a import b`` counts as ``a.b`` when ``a.b`` is a project module, else as ``a``;
    relative imports are resolved against ``path``'s package.
    """
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module_name(path) if path.name == "__init__.py" else module_name(path.parent)
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.add(sub if is_project_module(sub) else base)
    return out


def row_of(path: Path) -> Row | None:
    """The row whose path matches ``path`` longest (None: no row matches)."""
    rel = path.relative_to(REPO).as_posix()
    best: tuple[int, Row] | None = None
    for row in ROWS:
        for p in row.paths:
            if (rel == p or (p.endswith("/") and rel.startswith(p))) and (
                best is None or len(p) > best[0]
            ):
                best = (len(p), row)
    return None if best is None else best[1]


def project_modules() -> list[Path]:
    return sorted(f for pkg in PROJECT for f in (REPO / pkg).rglob("*.py"))


def members(row: Row) -> list[Path]:
    return [f for f in project_modules() if row_of(f) is row]


def covers(entry: str, name: str) -> bool:
    return name == entry or name.startswith(entry + ".")


def violations(path: Path, row: Row) -> dict[str, set[str]]:
    """``{"forbidden": imports outside the row's rule, "used": the row's entries it uses}``."""
    own = {module_name(f) for f in members(row)} | {module_name(path)}
    forbidden, used = set(), set()
    for name in imports_of(path):
        if name.split(".")[0] in STDLIB or name in own:
            continue
        hits = {e for e in row.may_import if covers(e, name)}
        used |= hits
        if not hits:
            forbidden.add(name)
    return {"forbidden": forbidden, "used": used}


def test_the_table_is_read():
    names = {p for row in ROWS for p in row.paths}
    assert {"schemas/", "service/", "service/dsp/", "simulator/physics/", "clearmon/"} <= names


def test_every_module_has_a_row():
    assert [str(f.relative_to(REPO)) for f in project_modules() if row_of(f) is None] == []


@pytest.mark.parametrize("row", ROWS, ids=lambda r: r.name)
def test_every_path_and_entry_exists(row: Row):
    for p in row.paths:
        assert (REPO / p).is_dir() if p.endswith("/") else (REPO / p).is_file(), p
        assert members(row), f"{p} holds no module of its own"
    for e in row.may_import:
        if e == EVERYTHING:
            continue
        if e.split(".")[0] in PROJECT:
            assert is_project_module(e), f"{row.name}: {e} is not a project module"
        else:
            assert importlib.util.find_spec(e) is not None, f"{row.name}: {e} is not installed"


@pytest.mark.parametrize("row", ROWS, ids=lambda r: r.name)
def test_modules_import_exactly_what_the_table_allows(row: Row):
    if row.may_import == (EVERYTHING,):
        return
    used: set[str] = set()
    for f in members(row):
        v = violations(f, row)
        assert not v["forbidden"], f"{f.relative_to(REPO)} imports {sorted(v['forbidden'])}"
        used |= v["used"]
    assert set(row.may_import) == used, (
        f"{row.name}: the README allows {sorted(set(row.may_import) - used)}, which no module uses"
    )


def test_the_walk_sees_nested_relative_and_from_imports(tmp_path, monkeypatch):
    pkg = tmp_path / "service" / "dsp"
    pkg.mkdir(parents=True)
    (tmp_path / "service" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "spectra.py").write_text("")
    bad = pkg / "bad.py"
    bad.write_text(
        "import numpy.typing\n"
        "from . import spectra\n"
        "from service import dsp\n"
        "def f():\n"
        "    import zenoh\n"
        "    from schemas.records import IndicatorRecord\n"
    )
    monkeypatch.setattr(sys.modules[__name__], "REPO", tmp_path)
    assert imports_of(bad) == {
        "numpy.typing",
        "service.dsp.spectra",
        "service.dsp",
        "zenoh",
        "schemas.records",
    }
    row = Row(("service/dsp/",), ("numpy", "scipy"))
    monkeypatch.setattr(sys.modules[__name__], "ROWS", [row])
    assert violations(bad, row) == {"forbidden": {"zenoh", "schemas.records"}, "used": {"numpy"}}
