"""Shared fixtures, and the CI rule on skips (hooks in ``_ci.py``)."""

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
