"""The monitor's core: raw frames in, indicator records with health out (no transport, no
threads).

:class:`MonitorCore` decodes and validates a raw frame, checks that machine and sensor are
known, feeds the sensor's :class:`~service.windows.SensorStream` (reordering, gap detection,
window grid) and hands every complete window to its
:class:`~service.pipeline.records.RecordPipeline`, which returns the finished
:class:`~schemas.records.IndicatorRecord`\\ s with their bearing's health. Accepted frames
go to ``on_accepted`` and released records to ``on_records`` (the monitor's outputs) as well
as being returned. It keeps the
:class:`~service.monitor.counters.Counters`. Unit tests drive it directly.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from typing import Any

from schemas import keys
from schemas.frames import MAX_FRAME_BYTES, Frame, FrameError, decode_frame
from schemas.machine import MachineConfig
from schemas.records import (
    HealthReset,
    HealthResetReply,
    IndicatorRecord,
)
from service.analysis import AnalysisError, WindowAnalyzer
from service.health import MachineHealth
from service.monitor.counters import Counters
from service.pipeline.analyzers import sensor_stream
from service.pipeline.records import RecordPipeline
from service.pipeline.sizes import MIN_WINDOW_SAMPLES
from service.windows import (
    DEFAULT_HORIZON,
    DEFAULT_REORDER_TIMEOUT_S,
    TIME_TOLERANCE_NS,
    FrameDropped,
    GapDetected,
    SensorStream,
    WindowReady,
    WindowSkipped,
)

log = logging.getLogger(__name__)
#: Analyzers (one per sample rate) cached per sensor; least recently used ones are rebuilt.
MAX_ANALYZERS_PER_SENSOR = 4


class MonitorCore:
    """Raw frames in, indicator records out: validation, streams, windows, and the
    :class:`~service.pipeline.records.RecordPipeline` that turns each window into records.

    Parameters
    ----------
    machine : MachineConfig
        The machine this monitor watches; frames of other machines or unknown sensors are
        dropped (``unknown_machine``, ``unknown_sensor``).
    monitor_id : str
        Copied into every record.
    horizon : int
        Reorder horizon per sensor (frames).
    reorder_timeout_s : float
        Longest wait for a missing frame (s).
    max_frame_bytes : int
        Size limit of a frame.
    compute_indicators : bool
        False: windows are cut and counted (``windows_skipped["not_computed"]``) but not
        analysed (benchmarks of the ingest path, capture-only monitors).
    """

    def __init__(
        self,
        machine: MachineConfig,
        monitor_id: str = "monitor",
        *,
        horizon: int = DEFAULT_HORIZON,
        reorder_timeout_s: float = DEFAULT_REORDER_TIMEOUT_S,
        max_frame_bytes: int = MAX_FRAME_BYTES,
        compute_indicators: bool = True,
    ):
        self.machine = machine
        self.monitor_id = monitor_id
        self.compute_indicators = compute_indicators
        self.horizon = horizon
        self.reorder_timeout_s = reorder_timeout_s
        self.max_frame_bytes = max_frame_bytes
        self.counters = Counters()
        self._sensor_ids = {s.id for s in machine.sensors}
        self._streams: dict[str, SensorStream] = {}
        self._key_ids: dict[str, tuple[str, str]] = {}  # keys seen to match their frames
        self._max_analyzers = MAX_ANALYZERS_PER_SENSOR * max(1, len(self._sensor_ids))
        #: The step from a complete window to the records with health: the analyzer cache
        #: (bounded: a peer cycling through sample rates must not grow it without end), the
        #: multi-sensor join and the bearings' health (baseline, state, RUL).
        self.pipeline = RecordPipeline(machine, monitor_id, max_analyzers=self._max_analyzers)
        self.pipeline.on_skip = lambda reason, n: self.counters.skip(reason, n)
        #: Called with ``(reason, message)`` the first time a reason occurs in an interval.
        self.on_problem: Callable[[str, str], None] = lambda reason, msg: None
        #: Called with each window before it is analysed (the monitor keeps its samples for
        #: evidence snapshots).
        self.on_window: Callable[[WindowReady], None] = lambda w: None
        #: Called with each accepted frame and its raw bytes, before its windows (the monitor
        #: logs it).
        self.on_accepted: Callable[[bytes, Frame], None] = lambda raw, frame: None
        #: Called with the records of every call that released some, before they are
        #: returned (the monitor's outputs: log, history, Zenoh, historian).
        self.on_records: Callable[[list[IndicatorRecord]], None] = lambda records: None

    @property
    def health(self) -> MachineHealth:
        """The bearings' health (the pipeline's)."""
        health = self.pipeline.health
        assert health is not None
        return health

    @property
    def on_reset(self) -> Callable[[HealthReset], None]:
        """Called with each reset applied (the monitor logs it)."""
        return self.pipeline.on_reset

    @on_reset.setter
    def on_reset(self, fn: Callable[[HealthReset], None]) -> None:
        self.pipeline.on_reset = fn

    @property
    def sensors_seen(self) -> list[str]:
        """Sensors that sent at least one valid frame."""
        return sorted(self._streams)

    def analyzer(self, sensor: str, fs_hz: float) -> WindowAnalyzer:
        """The (cached) analyzer of a sensor at a sample rate.

        Raises
        ------
        AnalysisError
            If the machine cannot be analysed at that rate.
        """
        return self.pipeline.analyzers.get(sensor, fs_hz)

    def _drop(self, reason: str, msg: str) -> None:
        self.counters.drop(reason)
        self.on_problem(reason, msg)

    def handle(
        self, raw: bytes, key: str | None = None, now: float | None = None
    ) -> tuple[Frame | None, list[IndicatorRecord]]:
        """Process one raw frame.

        Parameters
        ----------
        raw : bytes
            The payload as received.
        key : str, optional
            The key it arrived on; when it is a ``clearmon/<machine>/<sensor>/frames`` key,
            it must name the frame's own machine and sensor (else ``key_mismatch``).
        now : float, optional
            Monotonic time (s), for the reorder timeout.

        Returns
        -------
        frame : Frame or None
            The frame when it was accepted (valid, known machine and sensor), else None.
        records : list of IndicatorRecord
            Records of the windows this frame completed.
        """
        self.counters.received()
        try:
            frame = decode_frame(raw, max_bytes=self.max_frame_bytes)
        except FrameError as exc:
            self._drop(exc.reason, str(exc))
            return None, []
        if frame.machine != self.machine.machine:
            self._drop("unknown_machine", f"frame of machine {frame.machine!r}")
            return None, []
        if frame.sensor not in self._sensor_ids:
            self._drop("unknown_sensor", f"frame of unknown sensor {frame.sensor!r}")
            return None, []
        if key is not None and self._key_ids.get(key) != (frame.machine, frame.sensor):
            parts = keys.split(key)
            if (
                len(parts) == 4
                and parts[0] == keys.ROOT
                and parts[3] == "frames"
                and (parts[1], parts[2]) != (frame.machine, frame.sensor)
            ):
                self._drop("key_mismatch", f"frame of {frame.sensor!r} arrived on {key}")
                return None, []
            if len(self._key_ids) >= 4 * self._max_analyzers:
                self._key_ids.clear()
            self._key_ids[key] = (frame.machine, frame.sensor)
        if (frame.sensor, frame.sample_rate_hz) not in self.pipeline.analyzers:
            try:
                self.analyzer(frame.sensor, frame.sample_rate_hz)
            except AnalysisError as exc:
                self._drop("unanalysable_rate", str(exc))
                return None, []
        self.counters.accepted()
        stream = self._streams.get(frame.sensor)
        if stream is None:
            stream = sensor_stream(self.machine, frame.sensor, self.horizon, self.reorder_timeout_s)
            self._streams[frame.sensor] = stream
        self.on_accepted(raw, frame)
        return frame, self._released(self._events(stream.push(frame, now)))

    def flush_stale(self, now: float | None = None) -> list[IndicatorRecord]:
        """Release frames that waited too long for a missing predecessor."""
        out: list[IndicatorRecord] = []
        for stream in self._streams.values():
            out.extend(self._events(stream.flush_stale(now)))
        return self._released(out)

    def close(self) -> list[IndicatorRecord]:
        """Release every held frame (at shutdown)."""
        out: list[IndicatorRecord] = []
        for stream in self._streams.values():
            out.extend(self._events(stream.close()))
        out.extend(self.pipeline.flush_records())
        return self._released(out)

    def _released(self, records: list[IndicatorRecord]) -> list[IndicatorRecord]:
        if records:
            self.on_records(records)
        return records

    def request_reset(self, req: HealthReset) -> HealthResetReply:
        """Queue a health reset of a bearing; it applies before the next window (any thread)."""
        if req.machine != self.machine.machine or req.bearing not in self.health.trackers:
            return HealthResetReply(
                monitor=self.monitor_id,
                machine=req.machine,
                bearing=req.bearing,
                applied=False,
                message=f"monitor {self.monitor_id} has no bearing {req.bearing!r} of machine "
                f"{req.machine!r}",
            )
        self.pipeline.queue_reset(req)
        return HealthResetReply(
            monitor=self.monitor_id,
            machine=req.machine,
            bearing=req.bearing,
            applied=True,
            message="baseline, state and age restart from the next window",
        )

    def resume(self, health: MachineHealth) -> None:
        """Continue from a health state read back from the logs."""
        self.pipeline.resume(health)

    def _events(self, events: Iterable[object]) -> list[IndicatorRecord]:
        out: list[IndicatorRecord] = []
        c = self.counters
        for ev in events:
            if isinstance(ev, WindowReady):
                out.extend(self._analyze(ev))
            elif isinstance(ev, WindowSkipped):
                c.skip(ev.reason, ev.count)
            elif isinstance(ev, FrameDropped):
                self._drop(ev.reason, f"sensor {ev.sensor}: frame {ev.seq} {ev.reason}")
            elif isinstance(ev, GapDetected):
                c.gap(ev.reason, ev.missing)
                self.on_problem(
                    f"gap:{ev.reason}",
                    f"sensor {ev.sensor}: {ev.reason} before frame {ev.seq}"
                    + (f" ({ev.missing} frames missing)" if ev.missing else ""),
                )
        return out

    def _analyze(self, w: WindowReady) -> list[IndicatorRecord]:
        c = self.counters
        if not self.compute_indicators:
            c.skip("not_computed")
            return []
        self.on_window(w)
        try:
            recs = self.pipeline.window(w)
        except AnalysisError as exc:
            c.skip("analysis_error")
            self.on_problem("analysis_error", f"sensor {w.sensor}: {exc}")
            return []
        c.computed(w.start_ns, len(recs))
        return recs

    def params(self) -> dict[str, Any]:
        """Algorithm parameters in force (for the info queryable and MCAP metadata)."""
        analyzers: dict[str, Any] = {}
        for s in self.machine.sensors:
            try:
                analyzers[s.id] = self.analyzer(s.id, s.sample_rate_hz).params()
            except AnalysisError as exc:
                analyzers[s.id] = {"error": str(exc)}
        return {
            "indicator": self.machine.indicator.model_dump(mode="json"),
            "reorder_horizon_frames": self.horizon,
            "reorder_timeout_s": self.reorder_timeout_s,
            "gap_tolerance": f"half a sample period + {TIME_TOLERANCE_NS} ns",
            "short_window_min_samples": MIN_WINDOW_SAMPLES,
            "max_frame_bytes": self.max_frame_bytes,
            "analyzers": analyzers,
        }
