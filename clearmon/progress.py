"""A small progress bar for long work (synthesis, replay), written to stderr.

It draws only when stderr is a terminal, and otherwise logs a line every 10 %, so that
service logs and CI output stay plain text.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Iterable, Iterator, Sized
from typing import TypeVar

T = TypeVar("T")
log = logging.getLogger(__name__)


def progress(items: Iterable[T], total: int | None = None, desc: str = "") -> Iterator[T]:
    """Yield ``items`` while showing progress.

    Parameters
    ----------
    items : iterable
        The work items.
    total : int, optional
        Number of items (default: ``len(items)`` when available).
    desc : str
        Label shown before the bar.
    """
    if total is None and isinstance(items, Sized):
        total = len(items)
    tty = sys.stderr.isatty()
    t0 = time.monotonic()
    last_decile = -1
    n = 0
    for n, item in enumerate(items, start=1):
        yield item
        elapsed = time.monotonic() - t0
        if total:
            frac = n / total
            if tty:
                width = 30
                bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
                eta = elapsed / frac - elapsed if frac > 0 else 0.0
                sys.stderr.write(f"\r{desc} [{bar}] {n}/{total} {elapsed:5.1f}s eta {eta:5.1f}s")
                sys.stderr.flush()
            else:
                decile = int(10 * frac)
                if decile != last_decile:
                    last_decile = decile
                    log.info("%s %d/%d (%.0f%%) %.1fs", desc, n, total, 100 * frac, elapsed)
    if tty and total:
        sys.stderr.write("\n")
    log.debug("%s done: %d items in %.1fs", desc, n, time.monotonic() - t0)
