"""Streaming state of one sensor: reordering, gap detection and the window grid.

No transport and no maths here: frames go in (already decoded and validated), events come out.
The rules are those of ``docs/CONTRACTS.md`` ("Window grid"), shared with ``clearmon analyze``:

- :class:`Reorderer` puts frames back in sequence order within a small horizon (default 8
  frames). A frame older than the horizon or already seen is dropped (``late_or_duplicate``,
  ``duplicate``); a sequence number far behind the expected one that the stream neither
  released nor gave up is a publisher restart (``seq_reset``); when the horizon fills up, or
  a frame has waited longer than a timeout, the missing numbers are given up
  (``missing_seq``).
- :class:`RunWindower` cuts windows ``[k*hop, k*hop + window)`` over a *run* of contiguous
  samples. A run ends at every gap: a sequence gap from the reorderer, a frame start time off by
  more than half a sample period plus 1 ms (``time_jump`` forwards, ``time_backwards``), a
  change of sample rate (``rate_change``) or channel count (``channel_change``). Windows that
  had started when the run broke are skipped and counted as ``gap``. At ``END_OF_RECORD`` a run
  that produced no window but holds at least ``min_samples`` is analysed as one shorter window;
  otherwise the rest of the record is dropped.
- :class:`SensorStream` chains the two for one sensor.

Only channel 0 of a frame is windowed (one accelerometer axis per sensor id).
"""

from __future__ import annotations

import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from schemas.frames import Frame

#: Default reorder horizon (frames).
DEFAULT_HORIZON = 8
#: Default time a frame may wait for a missing predecessor (s, wall clock).
DEFAULT_REORDER_TIMEOUT_S = 1.0
#: Tolerance on a frame's start time beyond half a sample period (ns).
TIME_TOLERANCE_NS = 1_000_000
#: Released frames a :class:`Reorderer` remembers (seq -> start time), to tell a late or
#: duplicate frame far behind from a publisher restart.
RECENT_FRAMES = 1024
#: Ranges of given-up sequence numbers a :class:`Reorderer` remembers.
RECENT_GAPS = 64
#: Sample rates whose window sizes one :class:`RunWindower` caches.
MAX_CACHED_RATES = 16


# ---- events ---------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class WindowReady:
    """A complete window of one sensor, ready for the analyzer.

    Attributes
    ----------
    sensor : str
    x : numpy.ndarray
        1-D float32 samples of channel 0.
    start_ns : int
        Start of the window (ns since the epoch), on the run's grid.
    fs_hz : float
    rpm : float or None
        Mean ``rpm`` of the frames overlapping the window that carry one, else None.
    first_seq, last_seq : int
        Sequence numbers of the first and last frame overlapping the window.
    index : int
        ``k`` of the window within its run.
    short : bool
        A record shorter than one window, analysed whole.
    """

    sensor: str
    x: np.ndarray
    start_ns: int
    fs_hz: float
    rpm: float | None
    first_seq: int
    last_seq: int
    index: int
    short: bool = False


@dataclass(frozen=True)
class WindowSkipped:
    """``count`` windows were not computed, for ``reason`` (``gap``, ``too_short``)."""

    sensor: str
    reason: str
    count: int = 1


@dataclass(frozen=True)
class FrameDropped:
    """A valid frame was dropped by the stream (``duplicate``, ``late_or_duplicate``)."""

    sensor: str
    reason: str
    seq: int


@dataclass(frozen=True)
class GapDetected:
    """The run broke before this frame; ``missing`` frames were never received (if known)."""

    sensor: str
    reason: str
    seq: int
    missing: int = 0


Event = WindowReady | WindowSkipped | FrameDropped | GapDetected


# ---- reordering -----------------------------------------------------------------------------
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


# ---- windowing ------------------------------------------------------------------------------
@dataclass(frozen=True)
class WindowSizes:
    """Window grid in samples for one sample rate."""

    window: int
    hop: int
    min_samples: int

    def __post_init__(self) -> None:
        if self.window < 1 or self.hop < 1 or self.min_samples < 1:
            raise ValueError(f"window sizes must be >= 1: {self}")


class RunWindower:
    """Cut windows over runs of contiguous samples of one sensor.

    Parameters
    ----------
    sensor : str
        Sensor id (copied into events).
    sizes : callable
        ``sizes(fs_hz) -> WindowSizes``; called when a run starts at a new sample rate.
    """

    def __init__(self, sensor: str, sizes: Callable[[float], WindowSizes]):
        self.sensor = sensor
        self._sizes_for = sizes
        self._sizes_cache: dict[float, WindowSizes] = {}
        self._active = False
        # run state
        self._fs = 0.0
        self._tol_ns = 0.0
        self._ch = 0
        self._start_ns = 0
        self._total = 0  # samples in the run so far
        self._k = 0  # next window index
        self._windows = 0  # windows emitted in this run
        self._sz = WindowSizes(1, 1, 1)
        # chunks: (run offset, samples of channel 0, seq, rpm)
        self._chunks: list[tuple[int, np.ndarray, int, float | None]] = []
        self._resume: tuple[int, int] | None = None

    def resume_at(self, anchor_ns: int, offset_samples: int) -> None:
        """Start the next run as the continuation of one that began at ``anchor_ns`` with
        ``offset_samples`` samples before the next frame (the audit of the frames kept after
        removed ones: the window grid of the monitor's run, windows started before skipped)."""
        self._resume = (int(anchor_ns), int(offset_samples))

    def at(self, anchor_ns: int, offset_samples: int) -> bool:
        """Whether the open run began at ``anchor_ns`` and holds ``offset_samples`` samples."""
        return self._active and self._start_ns == anchor_ns and self._total == offset_samples

    @property
    def active(self) -> bool:
        """Whether a run is open."""
        return self._active

    def _sizes(self, fs: float) -> WindowSizes:
        sz = self._sizes_cache.get(fs)
        if sz is None:
            sz = self._sizes_for(fs)
            if len(self._sizes_cache) >= MAX_CACHED_RATES:  # a peer cycling through rates
                self._sizes_cache.clear()
            self._sizes_cache[fs] = sz
        return sz

    def expected_start_ns(self) -> int:
        """Start time the next frame of the open run should have (ns)."""
        return self._start_ns + round(self._total / self._fs * 1e9)

    def break_reason(self, frame: Frame) -> str | None:
        """Why ``frame`` cannot continue the open run (None if it can, or no run is open)."""
        if not self._active:
            return None
        if frame.sample_rate_hz != self._fs:
            return "rate_change"
        if frame.samples.shape[1] != self._ch:
            return "channel_change"
        dt = frame.start_ns - (self._start_ns + round(self._total / self._fs * 1e9))
        tol = self._tol_ns
        if dt > tol:
            return "time_jump"
        if dt < -tol:
            return "time_backwards"
        return None

    def end_run(self) -> list[Event]:
        """Close the open run at a gap: windows already started are skipped (``gap``)."""
        out: list[Event] = []
        if self._active:
            started = (
                0
                if self._total <= self._k * self._sz.hop
                else (-(-(self._total - self._k * self._sz.hop) // self._sz.hop))
            )
            if started:
                out.append(WindowSkipped(self.sensor, "gap", started))
        self._reset()
        return out

    def _reset(self) -> None:
        self._active = False
        self._chunks = []
        self._total = 0
        self._k = 0
        self._windows = 0

    def _start(self, frame: Frame) -> None:
        self._reset()
        self._active = True
        self._fs = frame.sample_rate_hz
        self._tol_ns = 0.5e9 / self._fs + TIME_TOLERANCE_NS
        self._ch = frame.n_channels
        self._start_ns = frame.start_ns
        self._sz = self._sizes(self._fs)
        resume, self._resume = self._resume, None
        if resume is not None and resume[1] > 0 and resume[0] < frame.start_ns:
            self._start_ns, self._total = resume
            self._k = -(-self._total // self._sz.hop)
            self._windows = self._k  # not a short record's only window

    def update(self, frame: Frame, gap: str | None = None) -> list[Event]:
        """Append one in-order frame; return gap, skip and window events.

        Parameters
        ----------
        frame : Frame
            The next frame of this sensor in sequence order.
        gap : str, optional
            A sequence gap the reorderer saw before this frame (``missing_seq``...).
        """
        out: list[Event] = []
        reason = gap if gap is not None else self.break_reason(frame)
        if reason is not None and self._active:
            out.append(GapDetected(self.sensor, reason, frame.seq))
            out.extend(self.end_run())
        elif reason is not None:
            out.append(GapDetected(self.sensor, reason, frame.seq))
        if not self._active:
            self._start(frame)
        x = frame.samples[:, 0]
        self._chunks.append((self._total, x, frame.seq, frame.rpm))
        self._total += x.shape[0]
        out.extend(self._cut())
        if frame.end_of_record:
            out.extend(self._end_record())
        return out

    def _window(self, lo: int, hi: int, index: int, short: bool) -> WindowReady:
        parts = []
        seqs = []
        rpms = []
        for off, x, seq, rpm in self._chunks:
            end = off + x.shape[0]
            if end <= lo or off >= hi:
                continue
            parts.append(x[max(lo - off, 0) : min(hi, end) - off])
            seqs.append(seq)
            if rpm is not None:
                rpms.append(rpm)
        samples = parts[0].copy() if len(parts) == 1 else np.concatenate(parts)
        return WindowReady(
            sensor=self.sensor,
            x=samples,
            start_ns=self._start_ns + round(lo / self._fs * 1e9),
            fs_hz=self._fs,
            rpm=float(np.mean(rpms)) if rpms else None,
            first_seq=seqs[0],
            last_seq=seqs[-1],
            index=index,
            short=short,
        )

    def _cut(self) -> list[Event]:
        out: list[Event] = []
        win, hop = self._sz.window, self._sz.hop
        while self._total >= self._k * hop + win:
            lo = self._k * hop
            out.append(self._window(lo, lo + win, self._k, False))
            self._k += 1
            self._windows += 1
            keep_from = self._k * hop
            while self._chunks and self._chunks[0][0] + self._chunks[0][1].shape[0] <= keep_from:
                self._chunks.pop(0)
        return out

    def _end_record(self) -> list[Event]:
        out: list[Event] = []
        if self._windows == 0:
            if self._total >= self._sz.min_samples:
                out.append(self._window(0, self._total, 0, True))
            else:
                out.append(WindowSkipped(self.sensor, "too_short", 1))
        self._reset()
        return out


class SensorStream:
    """Reordering and windowing of one sensor's frames.

    Parameters
    ----------
    sensor : str
        Sensor id.
    sizes : callable
        ``sizes(fs_hz) -> WindowSizes``.
    horizon : int
        Reorder horizon (frames).
    timeout_s : float
        Longest wait for a missing frame (s).
    """

    def __init__(
        self,
        sensor: str,
        sizes: Callable[[float], WindowSizes],
        horizon: int = DEFAULT_HORIZON,
        timeout_s: float = DEFAULT_REORDER_TIMEOUT_S,
    ):
        self.sensor = sensor
        self.reorderer = Reorderer(horizon, timeout_s)
        self.windower = RunWindower(sensor, sizes)

    def _feed(self, released: list[tuple[Frame, str | None, int]]) -> list[Event]:
        out: list[Event] = []
        for frame, gap, missing in released:
            events = self.windower.update(frame, gap)
            if gap is not None and missing and events and isinstance(events[0], GapDetected):
                events[0] = GapDetected(self.sensor, gap, frame.seq, missing)
            out.extend(events)
        return out

    def push(self, frame: Frame, now: float | None = None) -> list[Event]:
        """Add one frame (any order); return the events it caused."""
        r = self.reorderer
        if r.accept_next(frame):  # the usual case, without the lists of the general one
            return self.windower.update(frame)
        released, dropped = r.push(frame, now)
        out: list[Event] = []
        if dropped is not None:
            out.append(FrameDropped(self.sensor, dropped, frame.seq))
        out.extend(self._feed(released))
        return out

    def flush_stale(self, now: float | None = None) -> list[Event]:
        """Release frames that waited too long for a missing predecessor."""
        return self._feed(self.reorderer.flush_stale(now))

    def close(self) -> list[Event]:
        """Release every held frame (at shutdown); the open run keeps its partial window."""
        return self._feed(self.reorderer.flush_all())
