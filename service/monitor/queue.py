"""The bounded frame queue between the Zenoh callback and the monitor's worker."""

from __future__ import annotations

import queue
import time


class FrameQueue:
    """The bounded queue between the Zenoh callback and the worker.

    A C ``SimpleQueue`` with a size check in front: put and get cost a fraction of a
    microsecond, several times less than ``queue.Queue`` (whose locks and conditions are
    Python code), which matters at tens of thousands of frames per second. The bound is
    exact with one producer thread and can be passed by one item per further producer.

    Parameters
    ----------
    maxsize : int
        Items held at most (>= 1).
    """

    def __init__(self, maxsize: int):
        if maxsize < 1:
            raise ValueError(f"queue size must be >= 1, got {maxsize}")
        self.maxsize = int(maxsize)
        self._q: queue.SimpleQueue[tuple[float, str, bytes]] = queue.SimpleQueue()

    def put(self, item: tuple[float, str, bytes], block_s: float) -> bool:
        """Add ``item``, waiting up to ``block_s`` (s) for room; False if there was none."""
        q = self._q
        if q.qsize() >= self.maxsize:
            deadline = time.monotonic() + block_s
            while q.qsize() >= self.maxsize:
                if time.monotonic() >= deadline:
                    return False
                time.sleep(0.001)
        q.put(item)
        return True

    def get(self, timeout: float) -> tuple[float, str, bytes] | None:
        """The oldest item, or None after ``timeout`` (s) without one."""
        try:
            return self._q.get(timeout=timeout)
        except queue.Empty:
            return None

    def qsize(self) -> int:
        """Items held now."""
        return self._q.qsize()

    def empty(self) -> bool:
        """Whether no item is held."""
        return self._q.empty()
