"""Putting one sensor's frames back in sequence order: :class:`Reorderer`.

The rules are those of ``docs/CONTRACTS.md`` ("Window grid"): frames are released in
sequence order within a small horizon; a frame older than the horizon or already seen is
dropped (``late_or_duplicate``, ``duplicate``); a sequence number far behind that the stream
neither released nor gave up is a publisher restart (``seq_reset``); when the horizon fills
up, or a frame has waited longer than a timeout, the missing numbers are given up
(``missing_seq``). :mod:`service.windows` chains it with the window grid.
"""

from __future__ import annotations

import time
from collections import OrderedDict, deque

from schemas.frames import Frame

__all__ = [
    "DEFAULT_HORIZON",
    "DEFAULT_REORDER_TIMEOUT_S",
    "RECENT_FRAMES",
    "RECENT_GAPS",
    "Reorderer",
]

#: Default reorder horizon (frames).
DEFAULT_HORIZON = 8
#: Default time a frame may wait for a missing predecessor (s, wall clock).
DEFAULT_REORDER_TIMEOUT_S = 1.0
#: Released frames a :class:`Reorderer` remembers (seq -> start time), to tell a late or
#: duplicate frame far behind from a publisher restart.
RECENT_FRAMES = 1024
#: Ranges of given-up sequence numbers a :class:`Reorderer` remembers.
RECENT_GAPS = 64


class Reorderer:
    """Release frames in sequence order, waiting at most ``horizon`` frames for a missing one.

    Parameters
    ----------
    horizon : int
        Most frames held while a predecessor is missing (>= 1).
    timeout_s : float
        Longest wall time a frame is held waiting (s), applied by :meth:`flush_stale`.

    Notes
    -----
    Until the stream has started, frames are held until sequence number 0 arrives (a fresh
    publisher) or the horizon is full (a monitor joining a running stream), so that the very
    first frames may arrive out of order too. :meth:`push` and the flush methods return
    ``(frame, gap_reason, missing)`` tuples in release order; ``gap_reason`` is None for a
    frame that follows its predecessor directly.

    A frame more than ``horizon`` behind is a publisher restart (``seq_reset``) unless this
    stream has already accounted for its number: a number given up as missing (the frame
    arrives after the reorderer stopped waiting for it) or a recently released frame with the
    same start time (a duplicate). Those are dropped as ``late_or_duplicate``, so one stray
    frame cannot break the run. The last :data:`RECENT_FRAMES` released frames and
    :data:`RECENT_GAPS` given-up ranges are remembered.
    """

    def __init__(
        self, horizon: int = DEFAULT_HORIZON, timeout_s: float = DEFAULT_REORDER_TIMEOUT_S
    ):
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        self.horizon = int(horizon)
        self.timeout_s = float(timeout_s)
        self.next_seq: int | None = None
        self._pending: dict[int, tuple[Frame, float]] = {}
        self._released: OrderedDict[int, int] = OrderedDict()  # seq -> start_ns
        self._given_up: deque[tuple[int, int]] = deque(maxlen=RECENT_GAPS)  # [lo, hi)

    @property
    def pending(self) -> int:
        """Frames held back."""
        return len(self._pending)

    def push(
        self, frame: Frame, now: float | None = None
    ) -> tuple[list[tuple[Frame, str | None, int]], str | None]:
        """Add a frame; return the released frames and a drop reason for this frame (or None)."""
        now = time.monotonic() if now is None else now
        s = frame.seq
        out: list[tuple[Frame, str | None, int]] = []
        if self.next_seq is None:
            # not started: frames may arrive out of order from the very first one, so hold
            # them until seq 0 (a fresh publisher) or a full horizon (joining a running stream)
            if s in self._pending:
                return out, "duplicate"
            self._pending[s] = (frame, now)
            if s == 0 or len(self._pending) >= self.horizon:
                self.next_seq = min(self._pending)
                out.extend(self._drain())
            return out, None
        if s < self.next_seq:
            if self.next_seq - s <= self.horizon or self._accounted_for(frame):
                return out, "late_or_duplicate"
            # far behind and never seen: the publisher restarted its numbering
            out.extend(self.flush_all())
            self._released.clear()
            self._given_up.clear()
            self.next_seq = s + 1
            self._released[s] = frame.start_ns
            out.append((frame, "seq_reset", 0))
            return out, None
        if self.accept_next(frame):
            out.append((frame, None, 0))
            return out, None
        if s in self._pending:
            return out, "duplicate"
        self._pending[s] = (frame, now)
        out.extend(self._drain())
        while len(self._pending) > self.horizon:
            out.extend(self._skip_to_oldest())
        return out, None

    def _accounted_for(self, frame: Frame) -> bool:
        """Whether a frame far behind was given up as missing, or is a recent duplicate."""
        s = frame.seq
        if self._released.get(s) == frame.start_ns:
            return True
        return any(lo <= s < hi for lo, hi in self._given_up)

    def _drain(
        self, gap: str | None = None, missing: int = 0
    ) -> list[tuple[Frame, str | None, int]]:
        out = []
        while self.next_seq in self._pending:
            frame, _ = self._pending.pop(self.next_seq)
            self._release(frame)
            out.append((frame, gap, missing))
            gap, missing = None, 0
            self.next_seq += 1
        return out

    def accept_next(self, frame: Frame) -> bool:
        """Release ``frame`` at once if it is the next one expected and nothing is held (the
        usual case); False leaves everything as it was (use :meth:`push`)."""
        if frame.seq != self.next_seq or self._pending:
            return False
        self._release(frame)
        self.next_seq = frame.seq + 1
        return True

    def _release(self, frame: Frame) -> None:
        released = self._released
        released[frame.seq] = frame.start_ns
        if len(released) > RECENT_FRAMES:
            released.popitem(last=False)

    def _skip_to_oldest(self) -> list[tuple[Frame, str | None, int]]:
        first = min(self._pending)
        if self.next_seq is None:  # the start of the stream: nothing is missing
            self.next_seq = first
            return self._drain()
        missing = first - self.next_seq
        if missing > 0:
            self._given_up.append((self.next_seq, first))
        self.next_seq = first
        return self._drain("missing_seq", missing)

    def flush_stale(self, now: float | None = None) -> list[tuple[Frame, str | None, int]]:
        """Give up on missing frames when the oldest held frame waited longer than the timeout."""
        now = time.monotonic() if now is None else now
        out: list[tuple[Frame, str | None, int]] = []
        while self._pending and now - min(t for _, t in self._pending.values()) > self.timeout_s:
            out.extend(self._skip_to_oldest())
        return out

    def flush_all(self) -> list[tuple[Frame, str | None, int]]:
        """Release every held frame (at shutdown or on a sequence reset)."""
        out: list[tuple[Frame, str | None, int]] = []
        while self._pending:
            out.extend(self._skip_to_oldest())
        return out
