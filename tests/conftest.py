"""Shared fixtures, the CI rule on skips (hooks in ``_ci.py``), and the order of the test
files (the longest first)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from _ci import (  # noqa: F401 - the hooks are registered from here
    pytest_make_collect_report,
    pytest_runtest_makereport,
    require,
)

REPO = Path(__file__).resolve().parents[1]
# The real datasets: ../shared/data beside the repository, or CLEARMON_SHARED_DATA.
SHARED_DATA = Path(os.environ.get("CLEARMON_SHARED_DATA") or REPO.parent / "shared" / "data")


@pytest.fixture
def shared_data() -> Path:
    """The real datasets; skips when absent (a user's clone), fails under ``CI=true``."""
    require(SHARED_DATA.is_dir(), f"the datasets are not present ({SHARED_DATA})")
    return SHARED_DATA


# The test files that take longest (`pytest --durations=20`), run first: under `make test`'s
# two processes (pytest-xdist, --dist loadfile --no-loadscope-reorder: files handed out in
# collection order, not by their number of tests) the last files to finish are then short
# ones, not a minute-long one started near the end (tests/test_helpers.py: each is a file).
LONGEST_FIRST = (
    "test_demo_browser.py",
    "test_reliability_faults.py",
    "test_evaluate.py",
    "test_synth_table11.py",
    "test_femto_health.py",
    "test_demo.py",
    "test_physics_response.py",
    "test_dashboard.py",
    "test_scaleout_secure.py",
    "test_scaleout.py",
    "test_types.py",
    "test_reliability_load.py",
    "test_femto_replay.py",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Put the files of :data:`LONGEST_FIRST` first, in that order (a stable sort: the tests of
    each file, and the other files, keep theirs)."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(LONGEST_FIRST)))
