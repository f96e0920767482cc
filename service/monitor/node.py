"""The monitor on Zenoh: :class:`Monitor` (one node, a worker thread).

:class:`Monitor` is one Zenoh node (:mod:`service.zenoh_io`), a subscriber whose callback only
puts ``(receipt time, key, bytes)`` on a bounded :class:`~service.monitor.queue.FrameQueue`
(waiting up to ``queue_block_s`` when it is full, then dropping as ``queue_full``), the
worker thread (:mod:`service.monitor.worker`) that runs the
:class:`~service.monitor.core.MonitorCore`, whose frames and records go to the outputs
(:mod:`service.monitor.outputs`: MCAP, the :class:`~service.history.TrendHistory` served by one
trend queryable per bearing (:mod:`service.monitor.trend`), the indicator publishers
``clearmon/<machine>/<bearing>/indicators``, the historian), and :class:`MonitorStatus`
published every status interval. It also serves an info queryable, a health-reset
queryable, an evidence queryable per bearing (:mod:`service.monitor.evidence`) and holds a
liveliness token (keys in :mod:`schemas.keys`). At start it rebuilds the trend history and the
health state from its MCAP logs.

:func:`~service.monitor.run.run_monitor` (``clearmon monitor``) runs one until a signal.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from schemas import keys
from schemas.machine import MachineConfig, machine_to_toml
from schemas.records import RESET_REFUSED, HealthReset, MonitorStatus
from schemas.version import software_version
from service.health import META_HEALTH, META_HEALTH_RESET
from service.historian.buffered import BufferedHistorianWriter
from service.historian.model import Historian
from service.historian.url import open_historian
from service.history import TrendHistory
from service.monitor.core import MonitorCore
from service.monitor.evidence import EvidenceKeeper
from service.monitor.outputs import MonitorOutputs
from service.monitor.persistence import (
    historian_changes,
    load_historian_history,
    load_logged_history,
    open_storage,
    resume_health,
)
from service.monitor.queue import FrameQueue
from service.monitor.settings import MonitorSettings
from service.monitor.trend import trend_handler
from service.monitor.worker import Worker
from service.storage.errors import LogReadError
from service.storage.retention import Retention, RetentionPolicy
from service.zenoh_io import Node, QueryRequest, TransportOptions

log = logging.getLogger(__name__)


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
        #: Evidence snapshots: taken at watch/alarm onsets, served, logged by the worker.
        self.evidence = EvidenceKeeper(machine, s.monitor_id)
        self.core.on_window = self.evidence.keep_window
        self.history = TrendHistory(machine.machine, s.history_max_points)
        #: Where frames and records go (log, history, evidence, Zenoh, historian).
        self.outputs = MonitorOutputs(self.history, self.evidence)
        self.core.on_accepted = self.outputs.frame
        self.core.on_records = self.outputs.records
        self.started_ns = time.time_ns()
        self._queue = FrameQueue(s.queue_size)
        self._stop = threading.Event()
        self._worker: Worker | None = None
        self._node: Node | None = None
        self._info_bytes: bytes | None = None
        self._status_pub: Any = None
        #: Problem reasons already logged this interval; the Zenoh callback thread and the
        #: worker both report problems, so every access holds ``_logged_lock``.
        self._logged: set[str] = set()
        self._logged_lock = threading.Lock()
        self._params: dict[str, Any] = {}
        self._stopped = False
        #: Monotonic time of the first frame received (None before), for benchmarks.
        self.first_frame_at: float | None = None

    @property
    def historian(self) -> BufferedHistorianWriter | None:
        """The historian writer (``settings.historian_url``), None without a historian."""
        return self.outputs.historian

    @property
    def retention(self) -> Retention | None:
        """The retention of frames and records in force, None without a limit."""
        return self.outputs.retention

    @property
    def last_done_at(self) -> float | None:
        """Monotonic time the worker last finished a frame (None before), for benchmarks."""
        return None if self._worker is None else self._worker.last_done_at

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
        from_historian = False
        if s.historian_url is not None and s.load_history:
            t0 = time.monotonic()
            got = load_historian_history(
                s.historian_url, m, self.history, s.history_max_points, s.history_reload_s
            )
            if got is not None:
                from_historian = True
                log.info(
                    "trend history rebuilt from the historian: %d records (%d new) in %.2f s",
                    got,
                    got,
                    time.monotonic() - t0,
                )
        if s.log_dir is not None and s.load_history and not from_historian:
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
        out = self.outputs
        policy = RetentionPolicy.from_config(
            m.retention, s.raw_max_age_h, s.raw_max_bytes, keep_raw=s.keep_raw
        )
        if s.log_dir is not None and (policy.limits_raw or policy.records_max_age_s is not None):
            ret = out.retention = Retention(Path(s.log_dir) / m.machine, policy)
            ret.window_ns = round(m.indicator.window_s * 1e9)
            try:
                if ret.machine_dir.is_dir():
                    t0 = time.monotonic()
                    known = (
                        historian_changes(s.historian_url, m)
                        if from_historian and s.historian_url is not None
                        else None
                    )
                    if known is not None:
                        ret.observe_changes(known[0])
                    read, skipped = ret.observe_logs(None if known is None else known[1])
                    log.info(
                        "retention: state changes read from %s%d record file(s) (%d skipped: "
                        "no frames file they could keep%s) in %.2f s",
                        "the historian and " if known is not None else "",
                        read,
                        skipped,
                        ", or in the historian" if known is not None else "",
                        time.monotonic() - t0,
                    )
            except (LogReadError, OSError) as exc:
                log.error("retention: the logged state changes cannot be read: %s", exc)
        out.storage = open_storage(
            s.log_dir,
            m,
            self._info_params(),
            s,
            extra_metadata=lambda: {META_HEALTH: self.core.health.header_metadata()},
            on_frames_closed=((lambda _p: out.apply_retention()) if policy.limits_raw else None),
            frames_rotate_s=m.retention.frames_file_s,
        )
        out.apply_retention()
        self.core.on_reset = self._log_reset
        if s.historian_url is not None:
            url = s.historian_url
            out.historian = BufferedHistorianWriter(
                lambda: open_historian(url),
                max_records=s.historian_max_records,
                maintain=self._historian_pruner(policy.records_max_age_s),
                maintain_every_s=s.historian_prune_every_s,
            )
        try:
            node = Node(self.transport)
        except BaseException:  # interrupted while waiting for a router, or cannot connect
            out.storage.close()
            self._close_historian()
            raise
        self._node = node
        try:
            for b in m.bearings:
                out.publishers[b.id] = node.publisher(keys.indicators(m.machine, b.id), block=False)
                node.queryable(keys.trend(m.machine, b.id), trend_handler(self.history, b.id))
                node.queryable(keys.evidence(m.machine, b.id), self.evidence.handler(b.id))
            self.evidence.start()
            self._status_pub = node.publisher(keys.status(m.machine, s.monitor_id), block=False)
            node.queryable(keys.monitor_info(m.machine, s.monitor_id), self._info_handler)
            node.queryable(keys.health_reset(m.machine, s.monitor_id), self._reset_handler)
            node.liveliness_token(keys.alive(m.machine, s.monitor_id))
            self._worker = Worker(
                self._queue,
                self.core,
                out,
                s.status_interval_s,
                self._periodic,
                self._publish_status,
                self._stop,
            )
            self._worker.start()
            node.subscribe(s.frames_key(m.machine), self._on_frame)
        except BaseException:
            self._stop.set()
            node.close()
            out.storage.close()
            self._close_historian()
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
        if self._worker is not None:
            self._worker.drain_deadline = time.monotonic() + drain_s
        self._stop.set()
        if self._worker is not None:
            self._worker.join(timeout=drain_s + 5.0)
        self.evidence.stop()
        self.outputs.write_evidence()  # the worker has stopped: this thread is the writer now
        try:
            self._publish_status()
        except Exception:
            log.debug("final status not published", exc_info=True)
        try:
            self.outputs.storage.close()
        except Exception as exc:
            log.error("closing the MCAP logs failed: %s", exc)
        self._close_historian()
        if self._node is not None:
            self._node.close()
        log.info("monitor %s stopped: %s", self.settings.monitor_id, self._counter_line())

    def _historian_pruner(self, max_age_s: float | None) -> Callable[[Historian], object] | None:
        """What the historian writer runs periodically: delete this machine's windows older
        than ``records_max_age_d`` (None: records kept forever)."""
        if max_age_s is None:
            return None
        machine, age_ns = self.machine.machine, round(max_age_s * 1e9)
        return lambda h: h.prune(time.time_ns() - age_ns, machine=machine)

    def _close_historian(self) -> None:
        """Write what the historian writer holds (up to ``historian_close_s``), then close it."""
        w = self.historian
        if w is None:
            return
        try:
            w.close(self.settings.historian_close_s)
        except Exception as exc:  # closing must never fail the stop
            log.error("closing the historian writer failed: %s", exc)
        st = w.status()
        log.info("historian: %d record(s) written, %d lost", st.written, st.lost)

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

    def _periodic(self) -> None:
        self.outputs.apply_retention()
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
            f"queue {self._queue.qsize()} lag {self._lag():.3f}s "
            f"history {self.history.count()} storage {'ok' if self.storage_ok else 'ERROR'}"
            + self._historian_line()
        )

    def _historian_line(self) -> str:
        if self.historian is None:
            return ""
        st = self.historian.status()
        state = "ok" if st.ok else "ERROR"
        return f" historian {state} queued {st.queued} written {st.written} lost {st.lost}"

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
        return self.outputs.storage_ok

    def _lag(self) -> float:
        return 0.0 if self._worker is None else self._worker.lag_s

    def _busy(self) -> bool:
        return self._worker is not None and self._worker.busy

    def status(self) -> MonitorStatus:
        """The current status (what is published on the status key)."""
        c = self.core.counters.snapshot()
        err = getattr(self.outputs.storage, "error", None) or self.outputs.storage_error
        hist: dict[str, Any] = {}
        if self.historian is not None:
            hs = self.historian.status()
            hist = {
                "historian_ok": hs.ok,
                "historian_error": hs.error[:500] if hs.error else None,
                "historian_queued": hs.queued,
                "historian_lost": hs.lost,
            }
        if self.retention is not None:
            hist["retention_removed_files"] = self.retention.removed_files
            hist["retention_removed_bytes"] = self.retention.removed_bytes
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
            lag_s=self._lag() if (self._busy() or not self._queue.empty()) else 0.0,
            storage_ok=self.storage_ok,
            storage_error=err,
            last_window_ns=c["last_window_ns"],
            **hist,
        )

    def _publish_status(self) -> None:
        if self._status_pub is not None:
            self._status_pub.put(self.status().model_dump_json().encode())

    def idle(self) -> bool:
        """Whether every received frame has been processed."""
        return self._queue.empty() and not self._busy()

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
            self.outputs.storage.write_event(META_HEALTH_RESET, data)
        except Exception as exc:
            log.error("health reset not logged: %s", exc)

    def _info_handler(self, req: QueryRequest) -> tuple[bool, bytes | str]:
        if self._info_bytes is None:  # the info never changes while a monitor runs
            self._info_bytes = json.dumps(self.info()).encode()
        # but for the frames received so far: what a publisher waits for before it closes
        # (service.offline.publishing.drain), spliced in without re-encoding the machine
        n = self.core.counters.snapshot()["frames_received"]
        return True, self._info_bytes[:-1] + b', "frames_received": %d}' % n
