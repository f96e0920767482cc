"""The monitor: frames from Zenoh in, indicator records, trends, status and MCAP logs out.

Two layers:

- :class:`MonitorCore` (no transport, no threads): decodes and validates a raw frame, checks
  that machine and sensor are known, feeds the sensor's :class:`~service.windows.SensorStream`
  (reordering, gap detection, window grid) and turns every complete window into
  :class:`~schemas.records.IndicatorRecord`\\ s with :class:`service.analysis.WindowAnalyzer`.
  It keeps the counters. Unit tests drive it directly.
- :class:`Monitor`: one Zenoh node (:mod:`service.zenoh_io`), a subscriber whose callback only
  puts ``(receipt time, key, bytes)`` on a bounded queue (waiting up to ``queue_block_s`` when
  it is full, then dropping as ``queue_full``), one worker thread that runs the core, publishes
  each record on ``clearmon/<machine>/<bearing>/indicators``, stores it in a
  :class:`~service.history.TrendHistory` served by one queryable per bearing, writes frames
  and records to MCAP (:mod:`service.storage.logger`), and publishes :class:`MonitorStatus` every
  status interval. It also serves an info queryable and holds a liveliness token (keys in
  :mod:`schemas.keys`). At start it rebuilds the trend history from its MCAP logs.

Malformed frames are counted per reason and dropped (a warning per reason per status
interval); nothing a peer sends can stop the worker. A storage failure is reported in the
status (``storage_ok``/``storage_error``) and the monitor keeps serving from memory.

:func:`run_monitor` is what ``clearmon monitor`` calls: it runs until SIGTERM/SIGINT or a stop
event, and always closes the MCAP files and the Zenoh session.
"""

from __future__ import annotations

import json
import logging
import math
import queue
import re
import signal
import socket
import threading
import time
from collections import Counter, OrderedDict
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from schemas import keys
from schemas.frames import MAX_FRAME_BYTES, Frame, FrameError, decode_frame
from schemas.ids import MAX_ID_LENGTH, PART_ID_CHARS
from schemas.machine import MachineConfig, machine_to_toml
from schemas.records import (
    RESET_REFUSED,
    BearingIndicators,
    HealthReset,
    HealthResetReply,
    IndicatorRecord,
    MonitorStatus,
)
from schemas.version import software_version
from service.analysis import MIN_WINDOW_SAMPLES, AnalysisError, BearingPlan, WindowAnalyzer
from service.health import (
    META_HEALTH,
    META_HEALTH_RESET,
    MachineHealth,
    WindowJoin,
    health_from_metadata,
)
from service.history import TrendHistory, TrendQueryError, parse_trend_query
from service.prognostics.signal_check import signal_fault
from service.storage.logger import McapLogger
from service.storage.reader import iter_records, load_history, read_metadata
from service.windows import (
    DEFAULT_HORIZON,
    DEFAULT_REORDER_TIMEOUT_S,
    TIME_TOLERANCE_NS,
    FrameDropped,
    GapDetected,
    SensorStream,
    WindowReady,
    WindowSizes,
    WindowSkipped,
)
from service.zenoh_io import Node, QueryRequest, TransportOptions

log = logging.getLogger(__name__)
#: Trend points kept in memory per bearing by default: 76 MB a bearing at most, 116 days of
#: one sensor at a 10 s hop.
DEFAULT_HISTORY_POINTS = 1_000_000

_NOT_ID_RE = re.compile(f"[^{PART_ID_CHARS}]+")
#: Analyzers (one per sample rate) cached per sensor; least recently used ones are rebuilt.
MAX_ANALYZERS_PER_SENSOR = 4


def default_monitor_id() -> str:
    """A monitor id from the host name (``[A-Za-z0-9_.-]``, at most 64 characters)."""
    host = _NOT_ID_RE.sub("-", socket.gethostname()).strip("-.") or "monitor"
    return host[:MAX_ID_LENGTH]


# ---- the core ---------------------------------------------------------------------------------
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


class MonitorCore:
    """Raw frames in, indicator records out: validation, streams, windows and analysis.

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
        # bounded: a peer cycling through sample rates must not grow them without end
        self._analyzers: OrderedDict[tuple[str, float], WindowAnalyzer] = OrderedDict()
        self._bad_rates: OrderedDict[tuple[str, float], str] = OrderedDict()
        # (bearing, fs) -> plan, shared by the analyzers of all sensors
        self._plans: dict[tuple[str, float], BearingPlan] = {}
        self._key_ids: dict[str, tuple[str, str]] = {}  # keys seen to match their frames
        self._max_analyzers = MAX_ANALYZERS_PER_SENSOR * max(1, len(self._sensor_ids))
        #: Called with ``(reason, message)`` the first time a reason occurs in an interval.
        self.on_problem: Callable[[str, str], None] = lambda reason, msg: None
        #: Bearing health (baseline, state, RUL), fused over the sensors of each window.
        self.health = MachineHealth(machine)
        hop_ns = round(machine.indicator.hop_s * 1e9)
        self._joins: dict[str, WindowJoin[tuple[IndicatorRecord, str | None]]] = {
            b: WindowJoin(sensors, tolerance_ns=max(1, hop_ns // 2))
            for b, sensors in self.health.sensors_of.items()
        }
        self._resets: list[HealthReset] = []
        self._resets_lock = threading.Lock()
        self._resumed: set[str] = set()
        #: Called with each reset applied (the monitor logs it).
        self.on_reset: Callable[[HealthReset], None] = lambda req: None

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
        key = (sensor, fs_hz)
        an = self._analyzers.get(key)
        if an is None:
            if key in self._bad_rates:
                raise AnalysisError(self._bad_rates[key])
            try:
                if len(self._plans) > 64 * max(1, len(self.machine.bearings)):
                    self._plans.clear()  # a peer cycling through sample rates
                an = WindowAnalyzer(self.machine, sensor, fs_hz, self._plans)
            except AnalysisError as exc:
                self._bad_rates[key] = str(exc)
                if len(self._bad_rates) > self._max_analyzers:
                    self._bad_rates.popitem(last=False)
                raise
            self._analyzers[key] = an
            if len(self._analyzers) > self._max_analyzers:
                self._analyzers.popitem(last=False)  # least recently used
        else:
            self._analyzers.move_to_end(key)
        return an

    def _sizes(self, sensor: str) -> Callable[[float], WindowSizes]:
        def sizes(fs: float) -> WindowSizes:
            an = self.analyzer(sensor, fs)
            return WindowSizes(an.window_samples, an.hop_samples, MIN_WINDOW_SAMPLES)

        return sizes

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
        if (frame.sensor, frame.sample_rate_hz) not in self._analyzers:
            try:
                self.analyzer(frame.sensor, frame.sample_rate_hz)
            except AnalysisError as exc:
                self._drop("unanalysable_rate", str(exc))
                return None, []
        with self.counters._lock:
            self.counters.frames_accepted += 1
        stream = self._streams.get(frame.sensor)
        if stream is None:
            stream = SensorStream(
                frame.sensor, self._sizes(frame.sensor), self.horizon, self.reorder_timeout_s
            )
            self._streams[frame.sensor] = stream
        return frame, self._events(stream.push(frame, now))

    def flush_stale(self, now: float | None = None) -> list[IndicatorRecord]:
        """Release frames that waited too long for a missing predecessor."""
        out: list[IndicatorRecord] = []
        for stream in self._streams.values():
            out.extend(self._events(stream.flush_stale(now)))
        return out

    def close(self) -> list[IndicatorRecord]:
        """Release every held frame (at shutdown)."""
        out: list[IndicatorRecord] = []
        for stream in self._streams.values():
            out.extend(self._events(stream.close()))
        for b, join in self._joins.items():
            for start_ns, group in join.flush():
                out.extend(self._with_health(b, start_ns, group))
        return out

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
        with self._resets_lock:
            self._resets.append(req)
        return HealthResetReply(
            monitor=self.monitor_id,
            machine=req.machine,
            bearing=req.bearing,
            applied=True,
            message="baseline, state and age restart from the next window",
        )

    def _apply_resets(self) -> None:
        with self._resets_lock:
            todo, self._resets = self._resets, []
        for req in todo:
            self.health.reset(req.bearing, req.age_at_start_h * 3600.0)
            log.warning(
                "health of bearing %s reset (by %s, as claimed): %s",
                req.bearing,
                req.by,
                req.reason,
            )
            self.on_reset(req)

    def resume(self, health: MachineHealth) -> None:
        """Continue from a health state read back from the logs."""
        self.health = health
        self._resumed = set(health.last_t)

    def _with_health(
        self, bearing: str, start_ns: int, group: dict[str, tuple[IndicatorRecord, str | None]]
    ) -> list[IndicatorRecord]:
        t = start_ns / 1e9
        if t <= self.health.last_t.get(bearing, -math.inf):
            if bearing in self._resumed:
                # data older than the resumed state: another run replayed, not a continuation
                log.warning(
                    "bearing %s: window at %.3f s precedes the resumed health state (%.3f s): "
                    "health restarts from a new baseline",
                    bearing,
                    t,
                    self.health.last_t[bearing],
                )
                self.health.reset(bearing)
                self.health.last_t.pop(bearing, None)
            else:
                # a window released after a later one (a lagging sensor): logged without
                # health rather than feeding the tracker time backwards
                with self.counters._lock:
                    self.counters.windows_skipped["health_out_of_order"] += 1
                self._resumed.discard(bearing)
                return [rec for rec, _ in group.values()]
        self._resumed.discard(bearing)
        h = self.health.update(
            bearing,
            start_ns / 1e9,
            {s: rec.indicators for s, (rec, _) in group.items()},
            {s: fault for s, (_, fault) in group.items()},
            next(iter(group.values()))[0].rpm,
        )
        return [rec.model_copy(update={"health": h}) for rec, _ in group.values()]

    def _events(self, events: Iterable[object]) -> list[IndicatorRecord]:
        out: list[IndicatorRecord] = []
        c = self.counters
        for ev in events:
            if isinstance(ev, WindowReady):
                out.extend(self._analyze(ev))
            elif isinstance(ev, WindowSkipped):
                with c._lock:
                    c.windows_skipped[ev.reason] += ev.count
            elif isinstance(ev, FrameDropped):
                self._drop(ev.reason, f"sensor {ev.sensor}: frame {ev.seq} {ev.reason}")
            elif isinstance(ev, GapDetected):
                with c._lock:
                    c.gaps[ev.reason] += 1
                    c.frames_missing += ev.missing
                self.on_problem(
                    f"gap:{ev.reason}",
                    f"sensor {ev.sensor}: {ev.reason} before frame {ev.seq}"
                    + (f" ({ev.missing} frames missing)" if ev.missing else ""),
                )
        return out

    def _analyze(self, w: WindowReady) -> list[IndicatorRecord]:
        c = self.counters
        if not self.compute_indicators:
            with c._lock:
                c.windows_skipped["not_computed"] += 1
            return []
        try:
            result: dict[str, BearingIndicators] = self.analyzer(w.sensor, w.fs_hz).analyze(
                w.x, w.rpm
            )
        except (AnalysisError, ValueError, FloatingPointError) as exc:
            with c._lock:
                c.windows_skipped["analysis_error"] += 1
            self.on_problem("analysis_error", f"sensor {w.sensor}: {exc}")
            return []
        rpm = w.rpm if w.rpm is not None else self.machine.reference_speed_rpm
        if self._resets:
            self._apply_resets()
        fault = signal_fault(w.x)
        partial = [
            IndicatorRecord(
                machine=self.machine.machine,
                sensor=w.sensor,
                bearing=bearing,
                window_start_ns=w.start_ns,
                window_s=w.x.shape[0] / w.fs_hz,
                rpm=rpm,
                first_seq=w.first_seq,
                last_seq=w.last_seq,
                monitor=self.monitor_id,
                indicators=ind,
            )
            for bearing, ind in result.items()
        ]
        recs: list[IndicatorRecord] = []
        for rec in partial:
            for start_ns, group in self._joins[rec.bearing].add(w.sensor, w.start_ns, (rec, fault)):
                recs.extend(self._with_health(rec.bearing, start_ns, group))
        with c._lock:
            c.windows_computed += 1
            c.records += len(recs)
            c.last_window_ns = w.start_ns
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


# ---- storage adapter ------------------------------------------------------------------------
class Storage(Protocol):
    """What the monitor needs of its log writer (``service.storage.logger.McapLogger``)."""

    ok: bool
    error: str | None

    # what the writes answer (whether the message was logged) is not used
    def write_frame(self, raw: bytes, frame: Frame) -> object: ...
    def write_record(self, rec: IndicatorRecord) -> object: ...
    def write_event(self, name: str, data: dict[str, str]) -> bool: ...
    def maybe_flush(self) -> None: ...
    def close(self) -> None: ...


class NullStorage:
    """No logging (no ``--log-dir``, or the writer could not be opened: ``error`` says why)."""

    def __init__(self, error: str | None = None):
        self.ok = error is None
        self.error = error

    def write_frame(self, raw: bytes, frame: Frame) -> None:
        """Discard a frame."""

    def write_record(self, rec: IndicatorRecord) -> None:
        """Discard a record."""

    def write_event(self, name: str, data: dict[str, str]) -> bool:
        """Discard an event."""
        return False

    def maybe_flush(self) -> None:
        """Nothing to flush."""

    def close(self) -> None:
        """Nothing to close."""


def open_storage(
    log_dir: Path | None,
    machine: MachineConfig,
    params: dict[str, Any],
    settings: MonitorSettings,
    extra_metadata: Callable[[], dict[str, dict[str, str]]] | None = None,
) -> Storage:
    """Open the MCAP writer, or a :class:`NullStorage` carrying the reason it is unavailable."""
    if log_dir is None:
        return NullStorage()
    kwargs: dict[str, Any] = {
        "flush_s": settings.flush_s,
        "monitor_id": settings.monitor_id,
        "extra_metadata": extra_metadata,
    }
    if settings.rotate_bytes is not None:
        kwargs["rotate_bytes"] = settings.rotate_bytes
    if settings.rotate_s is not None:
        kwargs["rotate_s"] = settings.rotate_s
    try:
        return McapLogger(log_dir, machine, params, **kwargs)
    except Exception as exc:
        log.error("cannot open MCAP logs in %s: %s", log_dir, exc)
        return NullStorage(f"cannot open logs: {exc}")


def resume_health(log_dir: Path, machine: MachineConfig) -> MachineHealth | None:
    """The health state at the end of the machine's latest log file that carries one.

    The file's starting state (its ``clearmon.health`` metadata) advanced over the file's own
    records: no earlier file is read. None when there is no such file, or when its state was
    written with another ``[health]`` configuration (logged; the baseline then starts again).
    """
    mdir = Path(log_dir) / machine.machine
    if not mdir.is_dir():
        return None
    for path in sorted(mdir.glob("*.mcap"), reverse=True):
        try:
            mh = health_from_metadata(machine, read_metadata(path))
        except ValueError as exc:
            log.warning("health state of %s not resumed: %s", path, exc)
            return None
        except Exception as exc:
            log.warning("cannot read %s: %s", path, exc)
            continue
        if mh is None:
            continue
        n = 0
        try:
            n = sum(1 for _ in mh.replay(iter_records(path)))
        except Exception as exc:
            log.warning("records of %s not replayed into the health state: %s", path, exc)
        log.info("health state resumed from %s (%d windows after its start)", path.name, n)
        return mh
    return None


def load_logged_history(log_dir: Path, machine_id: str) -> list[IndicatorRecord]:
    """Indicator records of earlier runs, from the MCAP logs (empty when none or unreadable)."""
    try:
        return list(load_history(log_dir, machine_id))
    except Exception as exc:
        log.error("rebuilding the trend history from %s failed: %s", log_dir, exc)
        return []


# ---- the Zenoh monitor ----------------------------------------------------------------------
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


@dataclass(frozen=True)
class MonitorSettings:
    """Everything about a monitor except the machine and the transport.

    Attributes
    ----------
    monitor_id : str
        Id in keys and records (``[A-Za-z0-9_.-]+``).
    log_dir : Path, optional
        MCAP log directory; None disables logging and history recovery.
    sensors : str, optional
        Sensor pattern (``acc*``) or full key expression of the frames to subscribe to;
        default every sensor of the machine.
    status_interval_s : float
        Period of status messages and counter logs (s).
    queue_size : int
        Frames held between the Zenoh callback and the worker.
    queue_block_s : float
        How long the callback waits for room before dropping (``queue_full``) (s). Blocking
        there holds up the Zenoh receive path, so with congestion control BLOCK the publisher
        is throttled instead of frames being lost.
    horizon, reorder_timeout_s, max_frame_bytes
        See :class:`MonitorCore`.
    flush_s, rotate_bytes, rotate_s
        MCAP writer settings (None: the writer's defaults).
    history_max_points : int, optional
        Most trend points kept per bearing in memory (default ``DEFAULT_HISTORY_POINTS``,
        76 bytes each; None: no limit). The MCAP logs keep every record.
    load_history : bool
        Rebuild the trend history from ``log_dir`` at start.
    compute_indicators : bool
        False: cut windows but do not analyse them (benchmarks of the ingest path).
    allow_reset : bool
        Apply the health resets asked on its health-reset key (``clearmon monitor
        --allow-reset``). Off by default: the queryable then answers every reset with an error
        reply that begins with :data:`schemas.records.RESET_REFUSED`, which the API turns into
        403. Zenoh tells a queryable nothing authenticated about the querier, so in a plain
        plant anyone on Zenoh could reset a bearing of a monitor that allows it; in a secured
        plant the access control lets only the API send resets.
    """

    monitor_id: str = "monitor"
    log_dir: Path | None = None
    sensors: str | None = None
    status_interval_s: float = 5.0
    queue_size: int = 4096
    queue_block_s: float = 1.0
    horizon: int = DEFAULT_HORIZON
    reorder_timeout_s: float = DEFAULT_REORDER_TIMEOUT_S
    max_frame_bytes: int = MAX_FRAME_BYTES
    flush_s: float = 5.0
    rotate_bytes: int | None = None
    rotate_s: float | None = None
    history_max_points: int | None = DEFAULT_HISTORY_POINTS
    load_history: bool = True
    compute_indicators: bool = True
    allow_reset: bool = False

    def frames_key(self, machine: str) -> str:
        """Key expression of the subscription."""
        if not self.sensors:
            return keys.frames(machine, "*")
        if "/" in self.sensors:
            return self.sensors
        return keys.frames(machine, self.sensors)


class Monitor:
    """A running monitor: Zenoh in and out, a worker thread, trend history and MCAP logs.

    Parameters
    ----------
    machine : MachineConfig
        The machine to watch.
    transport : TransportOptions
        How to join Zenoh (``serve=True`` for the default listener).
    settings : MonitorSettings
        Ids, intervals, queue, storage.

    Examples
    --------
    ``with Monitor(machine, opts, MonitorSettings(monitor_id="m1")) as mon: ...`` starts it and
    always stops it.
    """

    def __init__(
        self,
        machine: MachineConfig,
        transport: TransportOptions,
        settings: MonitorSettings | None = None,
    ):
        self.machine = machine
        self.transport = transport
        self.settings = settings or MonitorSettings()
        s = self.settings
        self.core = MonitorCore(
            machine,
            s.monitor_id,
            horizon=s.horizon,
            reorder_timeout_s=s.reorder_timeout_s,
            max_frame_bytes=s.max_frame_bytes,
            compute_indicators=s.compute_indicators,
        )
        self.core.on_problem = self._problem
        self.history = TrendHistory(machine.machine, s.history_max_points)
        self.started_ns = time.time_ns()
        self._queue = FrameQueue(s.queue_size)
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None
        self._node: Node | None = None
        self._info_bytes: bytes | None = None
        self._storage: Storage = NullStorage()
        self._ind_pubs: dict[str, Any] = {}
        self._status_pub: Any = None
        #: Problem reasons already logged this interval; the Zenoh callback thread and the
        #: worker both report problems, so every access holds ``_logged_lock``.
        self._logged: set[str] = set()
        self._logged_lock = threading.Lock()
        self._lag_s = 0.0
        self._busy = False
        self._params: dict[str, Any] = {}
        self._stopped = False
        self._drain_deadline = 0.0
        self._storage_error: str | None = None
        #: Monotonic time of the first frame received (None before), for benchmarks.
        self.first_frame_at: float | None = None
        #: Monotonic time the worker last finished a frame.
        self.last_done_at: float | None = None

    # -- lifecycle
    def __enter__(self) -> Monitor:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> None:
        """Rebuild history, open logs and the Zenoh node, declare everything, start the worker."""
        s, m = self.settings, self.machine
        self._params = self.core.params()
        if s.log_dir is not None and s.load_history:
            t0 = time.monotonic()
            recs = load_logged_history(s.log_dir, m.machine)
            n = self.history.extend(recs)
            log.info(
                "trend history rebuilt from %s: %d records (%d new) in %.2f s",
                s.log_dir,
                len(recs),
                n,
                time.monotonic() - t0,
            )
        if s.log_dir is not None and s.load_history:
            resumed = resume_health(s.log_dir, m)
            if resumed is not None:
                self.core.resume(resumed)
        self._storage = open_storage(
            s.log_dir,
            m,
            self._info_params(),
            s,
            extra_metadata=lambda: {META_HEALTH: self.core.health.header_metadata()},
        )
        self.core.on_reset = self._log_reset
        try:
            node = Node(self.transport)
        except BaseException:  # interrupted while waiting for a router, or cannot connect
            self._storage.close()
            raise
        self._node = node
        try:
            for b in m.bearings:
                self._ind_pubs[b.id] = node.publisher(keys.indicators(m.machine, b.id), block=False)
                node.queryable(keys.trend(m.machine, b.id), self._trend_handler(b.id))
            self._status_pub = node.publisher(keys.status(m.machine, s.monitor_id), block=False)
            node.queryable(keys.monitor_info(m.machine, s.monitor_id), self._info_handler)
            node.queryable(keys.health_reset(m.machine, s.monitor_id), self._reset_handler)
            node.liveliness_token(keys.alive(m.machine, s.monitor_id))
            self._worker = threading.Thread(target=self._run, name="monitor-worker", daemon=True)
            self._worker.start()
            node.subscribe(s.frames_key(m.machine), self._on_frame)
        except BaseException:
            self._stop.set()
            node.close()
            self._storage.close()
            raise
        log.info(
            "monitor %s watching %s on %s (log dir %s)",
            s.monitor_id,
            m.machine,
            s.frames_key(m.machine),
            s.log_dir,
        )

    def stop(self, drain_s: float = 10.0) -> None:
        """Stop receiving, finish the queued frames (up to ``drain_s``), close logs and node."""
        if self._stopped:
            return
        self._stopped = True
        self._drain_deadline = time.monotonic() + drain_s
        self._stop.set()
        if self._worker is not None:
            self._worker.join(timeout=drain_s + 5.0)
        try:
            self._publish_status()
        except Exception:
            log.debug("final status not published", exc_info=True)
        try:
            self._storage.close()
        except Exception as exc:
            log.error("closing the MCAP logs failed: %s", exc)
        if self._node is not None:
            self._node.close()
        log.info("monitor %s stopped: %s", self.settings.monitor_id, self._counter_line())

    # -- callback (Zenoh thread): no work here
    def _on_frame(self, key: str, payload: bytes) -> None:
        if self._stop.is_set():
            return
        t = time.monotonic()
        if self.first_frame_at is None:
            self.first_frame_at = t
        if not self._queue.put((t, key, payload), self.settings.queue_block_s):
            self.core.counters.received()
            self.core.counters.drop("queue_full")
            self._problem("queue_full", f"queue full ({self._queue.maxsize}): frame on {key}")

    # -- worker
    def _run(self) -> None:
        s = self.settings
        next_status = time.monotonic() + s.status_interval_s
        next_stale = time.monotonic() + 0.2
        self._publish_status()
        while True:
            stopping = self._stop.is_set()
            if stopping and (self._queue.empty() or time.monotonic() > self._drain_deadline):
                break
            item = self._queue.get(0.1)
            if item is not None:
                t_recv, key, raw = item
                self._busy = True
                try:
                    self._process(raw, key)
                except Exception:  # never let one frame stop the monitor
                    log.exception("processing a frame failed")
                    self.core.counters.drop("internal_error")
                now = self.last_done_at = time.monotonic()
                self._lag_s = now - t_recv
                self._busy = False
            else:
                now = time.monotonic()
            if now >= next_stale:
                next_stale = now + 0.2
                self._emit(self.core.flush_stale(now))
                self._storage_call(self._storage.maybe_flush)
            if now >= next_status:
                next_status = now + s.status_interval_s
                self._periodic()
        self._emit(self.core.close())

    def _process(self, raw: bytes, key: str) -> None:
        frame, records = self.core.handle(raw, key)
        if frame is not None and not isinstance(self._storage, NullStorage):
            self._storage_call(self._storage.write_frame, raw, frame)
        if records:
            self._emit(records)

    def _emit(self, records: list[IndicatorRecord]) -> None:
        for rec in records:
            self.history.add(rec)
            self._storage_call(self._storage.write_record, rec)
            pub = self._ind_pubs.get(rec.bearing)
            if pub is not None:
                try:
                    pub.put(rec.model_dump_json().encode())
                except Exception:
                    log.warning("publishing a record failed", exc_info=True)

    def _storage_call(self, fn: Callable[..., object], *args: Any) -> None:
        try:
            fn(*args)
        except Exception as exc:  # a writer must not raise, but never crash on it
            if not isinstance(self._storage, NullStorage):
                log.error("storage error: %s", exc)
            self._storage_error = str(exc)

    def _periodic(self) -> None:
        with self._logged_lock:
            self._logged.clear()
        log.info("counters: %s", self._counter_line())
        self._publish_status()

    def _counter_line(self) -> str:
        c = self.core.counters.snapshot()
        return (
            f"frames received {c['frames_received']} accepted {c['frames_accepted']} "
            f"dropped {c['frames_dropped']} windows {c['windows_computed']} "
            f"skipped {c['windows_skipped']} gaps {c['gaps']} missing {c['frames_missing']} "
            f"queue {self._queue.qsize()} lag {self._lag_s:.3f}s "
            f"history {self.history.count()} storage {'ok' if self.storage_ok else 'ERROR'}"
        )

    def _problem(self, reason: str, msg: str) -> None:
        with self._logged_lock:
            first = reason not in self._logged
            self._logged.add(reason)
        if first:
            log.warning("%s (further %s are counted, not logged, this interval)", msg, reason)

    # -- status and queries
    @property
    def storage_ok(self) -> bool:
        """Whether the log writer works."""
        return bool(getattr(self._storage, "ok", True)) and self._storage_error is None

    def status(self) -> MonitorStatus:
        """The current status (what is published on the status key)."""
        c = self.core.counters.snapshot()
        err = getattr(self._storage, "error", None) or self._storage_error
        return MonitorStatus(
            monitor=self.settings.monitor_id,
            machine=self.machine.machine,
            started_ns=self.started_ns,
            updated_ns=time.time_ns(),
            sensors=self.core.sensors_seen,
            bearings=[b.id for b in self.machine.bearings],
            frames_received=c["frames_received"],
            frames_dropped=c["frames_dropped"],
            windows_computed=c["windows_computed"],
            windows_skipped=c["windows_skipped"],
            queue_depth=self._queue.qsize(),
            lag_s=self._lag_s if (self._busy or not self._queue.empty()) else 0.0,
            storage_ok=self.storage_ok,
            storage_error=err,
            last_window_ns=c["last_window_ns"],
        )

    def _publish_status(self) -> None:
        if self._status_pub is not None:
            self._status_pub.put(self.status().model_dump_json().encode())

    def idle(self) -> bool:
        """Whether every received frame has been processed."""
        return self._queue.empty() and not self._busy

    def _info_params(self) -> dict[str, Any]:
        return {"software_version": software_version(), **self._params}

    def info(self) -> dict[str, Any]:
        """What the info queryable replies (JSON-able)."""
        return {
            "monitor": self.settings.monitor_id,
            "machine": self.machine.machine,
            "software_version": software_version(),
            "started_ns": self.started_ns,
            "frames_key": self.settings.frames_key(self.machine.machine),
            "machine_toml": machine_to_toml(self.machine),
            "params": self._params,
        }

    def _reset_handler(self, req: QueryRequest) -> tuple[bool, bytes | str]:
        """A :class:`HealthReset` as the query's JSON payload; refused without ``allow_reset``."""
        if not self.settings.allow_reset:
            return False, (
                f"{RESET_REFUSED}: monitor {self.settings.monitor_id} does not accept health "
                "resets (start it with --allow-reset)"
            )
        if not req.payload or len(req.payload) > 65536:
            return False, "a health reset needs a HealthReset JSON payload (at most 64 KiB)"
        try:
            reset = HealthReset.model_validate_json(req.payload)
        except ValueError as exc:
            return False, f"bad health reset: {exc}"
        return True, self.core.request_reset(reset).model_dump_json()

    def _log_reset(self, req: HealthReset) -> None:
        """Worker thread: write the reset into the log, which then starts a new file.

        ``by`` is logged as ``by_claimed``: it is what the caller wrote, and Zenoh gives the
        monitor no authenticated identity of the querier to check it against.
        """
        data = {k: str(v) for k, v in req.model_dump().items()}
        data["by_claimed"] = data.pop("by")
        data["monitor"] = self.settings.monitor_id
        data["applied_ns"] = str(time.time_ns())
        try:
            self._storage.write_event(META_HEALTH_RESET, data)
        except Exception as exc:
            log.error("health reset not logged: %s", exc)

    def _info_handler(self, req: QueryRequest) -> tuple[bool, bytes | str]:
        if self._info_bytes is None:  # the info never changes while a monitor runs
            self._info_bytes = json.dumps(self.info()).encode()
        return True, self._info_bytes

    def _trend_handler(self, bearing: str) -> Callable[[QueryRequest], tuple[bool, bytes | str]]:
        def handler(req: QueryRequest) -> tuple[bool, bytes | str]:
            try:
                q = parse_trend_query(req.as_dict())
            except TrendQueryError as exc:
                return False, str(exc)
            return True, self.history.query_json(bearing, q)

        return handler


def run_monitor(
    machine: MachineConfig,
    transport: TransportOptions,
    settings: MonitorSettings,
    stop_event: threading.Event | None = None,
) -> int:
    """Run a monitor until SIGTERM/SIGINT (or ``stop_event``); return the exit code.

    Parameters
    ----------
    machine : MachineConfig
    transport : TransportOptions
    settings : MonitorSettings
    stop_event : threading.Event, optional
        Set it to stop (in-process use); signals are handled only in the main thread.
    """
    stop = stop_event or threading.Event()
    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        started = threading.Event()

        def _handler(signum: int, _frame: Any) -> None:
            log.info("signal %d: stopping", signum)
            stop.set()
            if not started.is_set():  # still joining the network: abandon the start
                raise KeyboardInterrupt

        for sig in (signal.SIGTERM, signal.SIGINT):
            previous[sig] = signal.signal(sig, _handler)
    try:
        mon = Monitor(machine, transport, settings)
        try:
            mon.start()
        except KeyboardInterrupt:
            log.info("stopped while joining the Zenoh network")
            return 0
        if previous:
            started.set()
        try:
            while not stop.wait(0.5):
                pass
        finally:
            mon.stop()
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)
    return 0
