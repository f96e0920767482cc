"""Helpers shared by the tests: a free loopback port and polling."""

from __future__ import annotations

import time
from collections.abc import Callable

from service.zenoh_io import free_local_port as free_port

__all__ = ["free_port", "wait_for"]


def wait_for(pred: Callable[[], object], timeout: float = 20.0, step: float = 0.05) -> bool:
    """Poll ``pred`` every ``step`` seconds until it is true or ``timeout`` seconds pass."""
    t = time.monotonic()
    while time.monotonic() - t < timeout:
        if pred():
            return True
        time.sleep(step)
    return False
