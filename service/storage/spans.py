"""What a file of the split layout holds: its ``clearmon.spans`` metadata, written and read.

At the end of every file of the split layout the logger writes one ``META_SPANS`` entry per
sensor (and ``records`` for a records file): the first and end times (ns since the epoch) of
what the file holds, its message count, and the run anchor of its first frame (the start time
and sample offset of the run of contiguous frames it belongs to, cut as the window grid cuts
runs, docs/CONTRACTS.md). Retention reads the times to decide what a removal takes away; the
audit reads the anchors to restart a sensor's window grid after a removed file.

==================== ========================================================================
:class:`FrameRuns`   the logger's per-sensor run of contiguous frames: each frame's span
:class:`FileSpans`   one open file's spans, grown by every message written
:func:`parse_span`   one entry of ``META_SPANS`` as a :class:`SpanEntry`
==================== ========================================================================
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

#: The fields of one ``META_SPANS`` entry, in the order :class:`FileSpans` keeps them.
SPAN_FIELDS = ("first_ns", "end_ns", "frames", "anchor_ns", "offset_samples")


@dataclass(frozen=True)
class SpanEntry:
    """One ``META_SPANS`` entry: times in ns since the epoch, the offset in samples."""

    first_ns: int
    end_ns: int
    frames: int
    anchor_ns: int
    offset_samples: int


#: A frame's span: (sensor, start_ns, end_ns, run anchor_ns, offset in samples in the run).
FrameSpan = tuple[str, int, int, int, int]


def parse_span(text: str) -> SpanEntry:
    """One ``META_SPANS`` value (JSON) as a :class:`SpanEntry`.

    Raises
    ------
    ValueError, KeyError, TypeError
        If the text is not JSON or lacks a field (the caller decides what that costs).
    """
    d = json.loads(text)
    return SpanEntry(*(int(d[k]) for k in SPAN_FIELDS))


class FrameRuns:
    """Per sensor, the run of contiguous frames logged so far (the window grid's rule).

    A frame continues its sensor's run when its sequence number follows, its channel count
    and rate are the same, and it starts where the run ends (within half a sample plus 1 ms);
    a frame that ``end_of_record`` closes the run.
    """

    def __init__(self) -> None:
        #: per sensor: [anchor_ns, samples, next seq, rate (Hz), channels]
        self._runs: dict[str, list[Any]] = {}

    def span(self, frame: Any) -> FrameSpan:
        """The span of a decoded frame (:class:`schemas.frames.Frame`), updating its run."""
        sensor, start, fs = str(frame.sensor), int(frame.start_ns), float(frame.sample_rate_hz)
        n, nch, seq = int(frame.n_samples), int(frame.n_channels), int(frame.seq)
        run = self._runs.get(sensor)
        if run is not None:
            expected = run[0] + round(run[1] / fs * 1e9) if fs == run[3] else None
            tol = 0.5e9 / fs + 1_000_000
            if expected is None or seq != run[2] or nch != run[4] or abs(start - expected) > tol:
                run = None
        if run is None:
            run = self._runs[sensor] = [start, 0, seq, fs, nch]
        anchor, offset = int(run[0]), int(run[1])
        run[1] += n
        run[2] = seq + 1
        if frame.end_of_record:
            del self._runs[sensor]
        return sensor, start, start + round(n / fs * 1e9), anchor, offset


class FileSpans:
    """The spans of one open file, per sensor (or ``records``), written at its end."""

    def __init__(self) -> None:
        #: per key: [first_ns, end_ns, messages, anchor_ns, offset_samples] (SPAN_FIELDS)
        self.spans: dict[str, list[int]] = {}

    def add(self, span: FrameSpan | None, log_time: int) -> None:
        """Count one message: a frame's ``span``, or (None) a record logged at ``log_time``."""
        key, lo, hi = (span[0], span[1], span[2]) if span else ("records", log_time, log_time)
        got = self.spans.get(key)
        if got is None:
            self.spans[key] = [lo, hi, 1, span[3] if span else lo, span[4] if span else 0]
        else:
            got[0], got[1], got[2] = min(got[0], lo), max(got[1], hi), got[2] + 1

    def metadata(self) -> dict[str, str]:
        """The ``META_SPANS`` metadata record: one JSON object per key."""
        return {
            k: json.dumps(dict(zip(SPAN_FIELDS, v, strict=True))) for k, v in self.spans.items()
        }
