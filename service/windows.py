"""Streaming state of one sensor: reordering, gap detection and the window grid.

No transport and no maths here: frames go in (already decoded and validated), events come out.
The rules are those of ``docs/CONTRACTS.md`` ("Window grid"), shared with ``clearmon analyze``:

- :class:`~service.reorder.Reorderer` (:mod:`service.reorder`) puts frames back in sequence
  order within a small horizon (default 8 frames) and says which were dropped or given up.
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

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from schemas.frames import Frame
from service.reorder import (
    DEFAULT_HORIZON,
    DEFAULT_REORDER_TIMEOUT_S,
    RECENT_FRAMES,
    RECENT_GAPS,
    Reorderer,
)

__all__ = [
    "DEFAULT_HORIZON",
    "DEFAULT_REORDER_TIMEOUT_S",
    "MAX_CACHED_RATES",
    "RECENT_FRAMES",
    "RECENT_GAPS",
    "TIME_TOLERANCE_NS",
    "Event",
    "FrameDropped",
    "GapDetected",
    "Reorderer",
    "RunWindower",
    "SensorStream",
    "WindowReady",
    "WindowSizes",
    "WindowSkipped",
]

#: Tolerance on a frame's start time beyond half a sample period (ns).
TIME_TOLERANCE_NS = 1_000_000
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
