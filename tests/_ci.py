"""Skips that CI does not accept.

A test that needs something outside Python (Chromium, node with ``@mcap/core``, root to mount a
tmpfs, the datasets in ``../shared/data``) asks for it with :func:`require`. On a developer's
machine a missing requirement skips the test; under ``CI=true`` it fails it, so CI cannot pass
by skipping what it was meant to run. The two hooks below (registered by ``conftest.py``) are
the safety net: under ``CI=true`` every other skip fails too, except in tests marked
``may_skip`` (the ``docker compose`` check: CI has no Docker engine).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

__all__ = [
    "CI_VALUES",
    "MAY_SKIP",
    "in_ci",
    "pytest_make_collect_report",
    "pytest_runtest_makereport",
    "require",
    "tmpfs",
]

CI_VALUES = frozenset({"1", "true", "yes"})
MAY_SKIP = "may_skip"


def in_ci() -> bool:
    """True when the environment variable ``CI`` is ``true`` (or ``1``, ``yes``)."""
    return os.environ.get("CI", "").strip().lower() in CI_VALUES


def require(ok: object, reason: str) -> None:
    """Skip the test when ``ok`` is false, or fail it under ``CI=true``.

    Parameters
    ----------
    ok
        The requirement holds when truthy.
    reason
        What is missing, e.g. ``"chromium is not installed"``.
    """
    if ok:
        return
    if in_ci():
        pytest.fail(f"CI=true requires this test to run, but {reason}", pytrace=False)
    pytest.skip(reason)


@contextmanager
def tmpfs(mnt: Path, size: str = "1m") -> Iterator[Path]:
    """A tmpfs of ``size`` mounted on the existing directory ``mnt``, unmounted on exit.

    Mounting needs root (CI runs as root); without it the test skips, or fails under ``CI=true``.
    """
    mount = shutil.which("mount")
    require(mount, "no mount command")
    r = subprocess.run(
        [mount, "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)],
        capture_output=True,
        text=True,
    )
    require(r.returncode == 0, f"cannot mount a tmpfs (needs root): {r.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def _skip_reason(report: pytest.TestReport | pytest.CollectReport) -> str:
    longrepr = report.longrepr
    reason = longrepr[2] if isinstance(longrepr, tuple) and len(longrepr) == 3 else longrepr
    return str(reason).removeprefix("Skipped: ")


def _fail_skip(report: pytest.TestReport | pytest.CollectReport) -> None:
    report.outcome = "failed"
    report.longrepr = (
        f"skipped under CI=true: {_skip_reason(report)}\n"
        f"(CI must run every test; mark a test '{MAY_SKIP}' only if CI cannot provide "
        "what it needs)"
    )


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]):
    """Under ``CI=true`` a skipped test fails, unless it is marked ``may_skip``."""
    report = yield
    if (
        report.skipped
        and not hasattr(report, "wasxfail")
        and in_ci()
        and item.get_closest_marker(MAY_SKIP) is None
    ):
        _fail_skip(report)
    return report


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector: pytest.Collector):
    """Under ``CI=true`` a module that skips itself at import fails to collect."""
    report = yield
    if report.skipped and in_ci():
        _fail_skip(report)
    return report
