"""The shared helpers of the tests and benchmarks: one ``wait_for`` whose answer every caller
asserts, and one way to stop a child process (``clearmon.processes.stop_process``)."""

from __future__ import annotations

import ast
import signal
import subprocess
import sys
import time
from pathlib import Path

from _util import wait_for

from clearmon.processes import stop_process

REPO = Path(__file__).resolve().parents[1]


class TestWaitFor:
    def test_returns_the_answer_once_true(self) -> None:
        answers = iter([0, [], None, [7]])
        assert wait_for(lambda: next(answers), timeout=5.0, step=0.001) == [7]

    def test_returns_the_false_answer_at_the_timeout(self) -> None:
        t = time.monotonic()
        assert wait_for(lambda: [], timeout=0.1, step=0.01) == []
        assert 0.1 <= time.monotonic() - t < 2.0

    def test_asks_at_least_once(self) -> None:
        assert wait_for(lambda: "ready", timeout=0.0) == "ready"


def test_one_wait_for_and_no_caller_drops_its_answer():
    defined, dropped = [], []
    for f in sorted([*REPO.glob("tests/*.py"), *REPO.glob("bench/*.py")]):
        tree = ast.parse(f.read_text(encoding="utf-8"))
        for n in ast.walk(tree):
            if isinstance(n, ast.FunctionDef) and n.name == "wait_for":
                defined.append(f.name)
            if (
                isinstance(n, ast.Expr)
                and isinstance(n.value, ast.Call)
                and isinstance(n.value.func, ast.Name)
                and n.value.func.id == "wait_for"
            ):
                dropped.append(f"{f.name}:{n.lineno}")
    assert defined == ["_util.py"]
    assert dropped == [], "a timeout would pass silently: assert wait_for(...)"


def _child(code: str) -> subprocess.Popen[str]:
    p = subprocess.Popen(
        [sys.executable, "-c", f"import signal, sys, time\n{code}\nprint('up', flush=True)\n"
         "time.sleep(60)"],
        stdout=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    assert p.stdout is not None and p.stdout.readline() == "up\n"
    return p


class TestStopProcess:
    def test_a_process_that_handles_the_signal_exits_with_its_code(self) -> None:
        with _child("signal.signal(signal.SIGINT, lambda *a: sys.exit(3))") as p:
            assert stop_process(p, signal.SIGINT, timeout_s=10.0) == 3

    def test_default_sigterm(self) -> None:
        with _child("") as p:
            assert stop_process(p, timeout_s=10.0) == -signal.SIGTERM

    def test_one_that_ignores_it_is_killed_after_the_timeout(self, caplog) -> None:
        with _child("signal.signal(signal.SIGTERM, signal.SIG_IGN)") as p:
            t = time.monotonic()
            assert stop_process(p, timeout_s=0.3, name="stubborn") == -signal.SIGKILL
            assert 0.3 <= time.monotonic() - t < 5.0
        assert "stubborn did not stop" in caplog.text

    def test_an_exited_process_only_gives_its_code(self) -> None:
        p = subprocess.Popen([sys.executable, "-c", "raise SystemExit(5)"])
        p.wait()
        assert stop_process(p, timeout_s=0.0) == 5


def test_the_longest_files_run_first_and_exist():
    """Every name in conftest's LONGEST_FIRST is a test file (a renamed one would silently
    lose its place), and the collection hook puts them first, in that order."""
    import conftest

    here = Path(__file__).resolve().parent
    assert all((here / name).is_file() for name in conftest.LONGEST_FIRST)

    class Item:
        def __init__(self, name: str) -> None:
            self.path = here / name

    items = [Item(n) for n in ("test_a.py", "test_dashboard.py", "test_b.py", "test_demo.py")]
    conftest.pytest_collection_modifyitems(items)  # type: ignore[arg-type]
    assert [i.path.name for i in items] == [
        "test_demo.py", "test_dashboard.py", "test_a.py", "test_b.py",
    ]  # fmt: skip
