"""Evidence snapshots in the monitor: taken when a bearing's state changes to watch or alarm,
or asked for, kept in memory, handed to the log writer, served on a queryable.

:class:`EvidenceKeeper` holds, per sensor, the samples of its last :data:`KEEP_WINDOWS`
windows (the records of a window are released by the join over the bearing's sensors, a
window or so after its samples; a queued job takes its window's samples along), and per
bearing its last :data:`KEEP_SNAPSHOTS` snapshots (encoded, as logged). The monitor's worker
calls :meth:`~EvidenceKeeper.keep_window` for every window and
:meth:`~EvidenceKeeper.observe` for every record: a record whose health state
differs from the bearing's previous one and is ``watch`` or ``alarm`` queues a job (bearing,
sensor, window) on a bounded queue; one daemon thread computes it (~80-90 ms for a 10 s window
at 25.6 kHz), so ingest never waits for a diagnosis. A full queue drops the job
(``dropped["queue_full"]``), a window whose samples are gone drops it too (``no_samples``).
Finished snapshots wait in a bounded outbox until the worker writes them to MCAP
(:meth:`~EvidenceKeeper.drain`): the log writer is used from the worker thread only.

The queryable (:meth:`~EvidenceKeeper.handler`, key :func:`schemas.keys.evidence`) answers the
bearing's latest snapshot; ``time_ns=T`` the latest at or before ``T``; ``latest`` the snapshot
of the bearing's latest window, computed then (in the query's thread, one at a time) unless
one of that window is held, so repeated queries cost one computation per window; ``summary``
only the latest diagnosis (:class:`~schemas.evidence.EvidenceSummary`). Without a snapshot the
reply is an error starting with :data:`schemas.evidence.NO_EVIDENCE`.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import Counter, OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from schemas.evidence import NO_EVIDENCE, EvidenceRecord, EvidenceSummary
from schemas.machine import MachineConfig
from schemas.records import IndicatorRecord
from service.evidence import evidence_record
from service.windows import WindowReady
from service.zenoh_io import QueryRequest

log = logging.getLogger(__name__)

#: Windows of samples kept per sensor (float32: 1 MB each for 10 s at 25.6 kHz).
KEEP_WINDOWS = 4
#: Snapshots kept in memory per bearing (~0.13 MB each); older ones are in the MCAP logs.
KEEP_SNAPSHOTS = 16
#: Jobs waiting for the evidence thread; more are dropped (counted).
QUEUE_SIZE = 8
#: Finished snapshots waiting to be logged; more are dropped from the log (counted).
OUTBOX_SIZE = 64
#: States whose onset triggers a snapshot.
TRIGGER_STATES = ("watch", "alarm")


@dataclass(frozen=True)
class _Window:
    x: np.ndarray
    fs_hz: float


@dataclass(frozen=True)
class _Held:
    record: EvidenceRecord
    data: bytes


@dataclass(frozen=True)
class _Job:
    bearing: str
    sensor: str
    start_ns: int
    rpm: float
    trigger: str
    state: str | None
    window: _Window | None = None  # a queued job carries its samples (bounded by the queue)


class EvidenceKeeper:
    """Samples, snapshots and the evidence thread of one monitor (see the module docstring).

    Parameters
    ----------
    machine : MachineConfig
    monitor_id : str
    keep_windows, keep_snapshots, queue_size : int
        Bounds (defaults :data:`KEEP_WINDOWS`, :data:`KEEP_SNAPSHOTS`, :data:`QUEUE_SIZE`).
    """

    def __init__(
        self,
        machine: MachineConfig,
        monitor_id: str,
        *,
        keep_windows: int = KEEP_WINDOWS,
        keep_snapshots: int = KEEP_SNAPSHOTS,
        queue_size: int = QUEUE_SIZE,
    ):
        self.machine = machine
        self.monitor_id = monitor_id
        self.keep_windows = max(1, int(keep_windows))
        self._lock = threading.Lock()
        self._compute_lock = threading.Lock()
        self._windows: dict[str, OrderedDict[int, _Window]] = {}
        self._snapshots: dict[str, deque[_Held]] = {
            b.id: deque(maxlen=max(1, int(keep_snapshots))) for b in machine.bearings
        }
        self._state: dict[str, str] = {}
        self._latest: dict[str, _Job] = {}  # latest window of each bearing (a "request" job)
        self._outbox: deque[EvidenceRecord] = deque()
        self._jobs: queue.Queue[_Job | None] = queue.Queue(max(1, int(queue_size)))
        self._thread: threading.Thread | None = None
        #: Snapshots computed, by trigger; jobs dropped, by reason.
        self.computed: Counter[str] = Counter()
        self.dropped: Counter[str] = Counter()
        #: Seconds of CPU per snapshot computed (the latest), for the status log.
        self.last_cost_s = 0.0

    # -- lifecycle
    def start(self) -> None:
        """Start the evidence thread."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="monitor-evidence", daemon=True)
            self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Finish the queued jobs (up to ``timeout_s``) and stop the thread."""
        if self._thread is None:
            return
        try:
            self._jobs.put(None, timeout=timeout_s)
        except queue.Full:
            pass
        self._thread.join(timeout_s)
        self._thread = None

    # -- the worker's side
    def keep_window(self, w: WindowReady) -> None:
        """Keep a window's samples (the last ``keep_windows`` per sensor)."""
        with self._lock:
            ring = self._windows.setdefault(w.sensor, OrderedDict())
            ring[w.start_ns] = _Window(w.x, float(w.fs_hz))
            while len(ring) > self.keep_windows:
                ring.popitem(last=False)

    def observe(self, rec: IndicatorRecord) -> None:
        """Follow a bearing's state; queue a snapshot when it changes to watch or alarm."""
        if rec.bearing not in self._snapshots:
            return
        state = rec.health.state if rec.health is not None else None
        rpm = rec.rpm if rec.rpm is not None else self.machine.reference_speed_rpm
        job = _Job(rec.bearing, rec.sensor, rec.window_start_ns, rpm, "request", state)
        with self._lock:
            old = self._latest.get(rec.bearing)
            if old is not None and old.start_ns == rec.window_start_ns:
                return  # another sensor's record of the same window: one snapshot a bearing
            self._latest[rec.bearing] = job
            prev = self._state.get(rec.bearing)
            if state is not None:
                self._state[rec.bearing] = state
        if state in TRIGGER_STATES and state != prev:
            w = self._samples(rec.sensor, rec.window_start_ns)
            if w is None:
                self.dropped["no_samples"] += 1
                log.warning("evidence of %s at %d: samples not held", rec.bearing, job.start_ns)
                return
            try:
                self._jobs.put_nowait(
                    _Job(rec.bearing, rec.sensor, rec.window_start_ns, rpm, state, state, w)
                )
            except queue.Full:
                self.dropped["queue_full"] += 1
                log.warning(
                    "evidence of %s at %d dropped: %d snapshots queued already",
                    rec.bearing,
                    rec.window_start_ns,
                    self._jobs.maxsize,
                )

    def idle(self) -> bool:
        """Whether no snapshot is queued or being computed."""
        return self._jobs.unfinished_tasks == 0

    def drain(self) -> list[EvidenceRecord]:
        """Snapshots finished since the last call, for the log writer (oldest first)."""
        with self._lock:
            out = list(self._outbox)
            self._outbox.clear()
        return out

    # -- computing
    def _samples(self, sensor: str, start_ns: int) -> _Window | None:
        with self._lock:
            ring = self._windows.get(sensor)
            return None if ring is None else ring.get(start_ns)

    def _compute(self, job: _Job) -> _Held | None:
        w = job.window or self._samples(job.sensor, job.start_ns)
        if w is None:
            self.dropped["no_samples"] += 1
            log.warning(
                "evidence of %s at %d: the window's samples are no longer held",
                job.bearing,
                job.start_ns,
            )
            return None
        t0 = time.process_time()
        rec = evidence_record(
            self.machine,
            job.sensor,
            job.bearing,
            w.x,
            w.fs_hz,
            job.rpm,
            monitor=self.monitor_id,
            window_start_ns=job.start_ns,
            trigger=job.trigger,
            state=job.state,
        )
        self.last_cost_s = time.process_time() - t0
        held = _Held(rec, rec.model_dump_json().encode())
        with self._lock:
            self._snapshots[job.bearing].append(held)
            if len(self._outbox) < OUTBOX_SIZE:
                self._outbox.append(rec)
            else:
                self.dropped["outbox_full"] += 1
        self.computed[job.trigger] += 1
        return held

    def _run(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                self._jobs.task_done()
                return
            try:
                self._compute(job)
            except Exception:  # a window the diagnosis cannot take must not stop the thread
                self.dropped["error"] += 1
                log.exception("evidence of %s at %d failed", job.bearing, job.start_ns)
            finally:
                self._jobs.task_done()

    # -- queries
    def held(self, bearing: str) -> list[EvidenceRecord]:
        """The snapshots held for ``bearing``, oldest first."""
        with self._lock:
            return [h.record for h in self._snapshots.get(bearing, ())]

    def _find(self, bearing: str, time_ns: int | None = None) -> _Held | None:
        with self._lock:
            held = list(self._snapshots.get(bearing, ()))
        if time_ns is not None:
            held = [h for h in held if h.record.window_start_ns <= time_ns]
        return max(held, key=lambda h: h.record.window_start_ns, default=None)

    def latest(self, bearing: str) -> tuple[bool, bytes | str]:
        """The snapshot of the bearing's latest window, computed now unless one is held."""
        with self._lock:
            job = self._latest.get(bearing)
        if job is None:
            return False, f"{NO_EVIDENCE}: no window of bearing {bearing} yet"
        with self._compute_lock:
            for h in reversed(self._snapshots_of(bearing)):
                if h.record.window_start_ns == job.start_ns:
                    return True, h.data
            held = self._compute(job)
        if held is None:
            return False, f"{NO_EVIDENCE}: the samples of the latest window are no longer held"
        return True, held.data

    def _snapshots_of(self, bearing: str) -> list[_Held]:
        with self._lock:
            return list(self._snapshots.get(bearing, ()))

    def handler(self, bearing: str) -> Callable[[QueryRequest], tuple[bool, bytes | str]]:
        """The queryable handler of one bearing (runs on a Zenoh thread)."""

        def handle(req: QueryRequest) -> tuple[bool, bytes | str]:
            params = req.as_dict()
            unknown = set(params) - {"time_ns", "latest", "summary"}
            if unknown:
                return False, f"unknown evidence parameter(s): {', '.join(sorted(unknown))}"
            if "latest" in params:
                return self.latest(bearing)
            time_ns: int | None = None
            if "time_ns" in params:
                try:
                    time_ns = int(params["time_ns"])
                except ValueError:
                    return False, f"time_ns must be an integer (ns), got {params['time_ns'][:40]!r}"
            h = self._find(bearing, time_ns)
            if h is None:
                when = "" if time_ns is None else f" at or before {time_ns} ns"
                return False, f"{NO_EVIDENCE}: monitor {self.monitor_id} holds no snapshot of " + (
                    f"bearing {bearing}{when}"
                )
            if "summary" in params:
                d = h.record.evidence.diagnosis
                return True, EvidenceSummary(
                    machine=h.record.machine,
                    bearing=bearing,
                    fault=str(d.get("fault", "none")),
                    confidence=float(d.get("confidence") or 0.0),
                    window_start_ns=h.record.window_start_ns,
                    trigger=h.record.trigger,
                ).model_dump_json()
            return True, h.data

        return handle
