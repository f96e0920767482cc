"""The monitor's counters: one lock, one method per thing counted.

:class:`Counters` is shared by the Zenoh callback thread (frames received, ``queue_full``
drops) and the worker (everything else); every change goes through a method that holds the
lock, and :meth:`Counters.snapshot` copies them all at once for the status and the logs.
"""

from __future__ import annotations

import threading
from collections import Counter
from typing import Any


class Counters:
    """The monitor's counters (thread-safe increments)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.frames_received = 0
        self.frames_accepted = 0
        self.frames_dropped: Counter[str] = Counter()
        self.windows_computed = 0
        self.windows_skipped: Counter[str] = Counter()
        self.gaps: Counter[str] = Counter()
        self.frames_missing = 0
        self.records = 0
        self.last_window_ns: int | None = None

    def drop(self, reason: str, n: int = 1) -> None:
        """Count ``n`` frames dropped for ``reason``."""
        with self._lock:
            self.frames_dropped[reason] += n

    def received(self) -> None:
        """Count one frame received."""
        with self._lock:
            self.frames_received += 1

    def accepted(self) -> None:
        """Count one frame accepted (valid, of a known machine and sensor)."""
        with self._lock:
            self.frames_accepted += 1

    def skip(self, reason: str, n: int = 1) -> None:
        """Count ``n`` windows not computed (or computed without health) for ``reason``."""
        with self._lock:
            self.windows_skipped[reason] += n

    def gap(self, reason: str, missing: int) -> None:
        """Count one gap of ``reason`` with ``missing`` frames lost in it."""
        with self._lock:
            self.gaps[reason] += 1
            self.frames_missing += missing

    def computed(self, start_ns: int, records: int) -> None:
        """Count one window computed (starting at ``start_ns``) and the records it released."""
        with self._lock:
            self.windows_computed += 1
            self.records += records
            self.last_window_ns = start_ns

    def snapshot(self) -> dict[str, Any]:
        """A copy of every counter."""
        with self._lock:
            return {
                "frames_received": self.frames_received,
                "frames_accepted": self.frames_accepted,
                "frames_dropped": dict(self.frames_dropped),
                "windows_computed": self.windows_computed,
                "windows_skipped": dict(self.windows_skipped),
                "gaps": dict(self.gaps),
                "frames_missing": self.frames_missing,
                "records": self.records,
                "last_window_ns": self.last_window_ns,
            }
