"""The audit's recomputation: one logging session's frames through the monitor's window grid.

:class:`Session` holds one logging session's sensor streams (the monitor's own,
:func:`service.pipeline.analyzers.sensor_stream`), fed in logged order with the receive times
as the clock, and the recent windows its evidence snapshots are recomputed from.
:class:`Auditor` feeds it frames, analyses every window (the indicators of the monitor's
:class:`~service.pipeline.records.RecordPipeline`), and matches recomputed windows with
logged records and snapshots in whichever order they come
(:mod:`service.offline.audit_compare` compares them).
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict, defaultdict
from typing import Any

from schemas.evidence import EvidenceRecord
from schemas.frames import FrameError, decode_frame
from schemas.machine import MachineConfig
from schemas.records import IndicatorRecord
from service.analysis import AnalysisError, WindowAnalyzer
from service.evidence import evidence_record
from service.offline.audit_compare import Recomputed, compare_evidence, compare_record
from service.offline.audit_report import MAX_REPORTED, AuditReport
from service.pipeline.analyzers import sensor_stream
from service.pipeline.records import RecordPipeline
from service.storage.frame_codec import decode_frame_message
from service.storage.layout import MAX_INVALID_MESSAGES
from service.windows import (
    DEFAULT_HORIZON,
    DEFAULT_REORDER_TIMEOUT_S,
    SensorStream,
    WindowReady,
)

logger = logging.getLogger(__name__)

#: How the monitor calls ``flush_stale`` (s): every 0.2 s of its worker loop.
_STALE_PERIOD_S = 0.2
#: Windows of samples kept per sensor for the evidence snapshots logged after them.
KEEP_WINDOWS = 32

#: A logged record's key: (machine, sensor, bearing, window start in ns).
_Key = tuple[str, str, str, int]


class Session:
    """One logging session: the streams of its sensors, fed in logged order."""

    def __init__(self, machine: MachineConfig, params: dict[str, Any]):
        self.machine = machine
        self.horizon = int(params.get("reorder_horizon_frames", DEFAULT_HORIZON))
        self.timeout_s = float(params.get("reorder_timeout_s", DEFAULT_REORDER_TIMEOUT_S))
        self.streams: dict[str, SensorStream] = {}
        #: The monitor's window-to-record step, without join and health (the audit compares
        #: each window's indicators; health is recomputed from the logged records).
        self.pipeline = RecordPipeline(machine, with_health=False)
        self._unanalysable: set[tuple[str, float]] = set()
        self.next_stale = -math.inf
        #: The last KEEP_WINDOWS windows of each sensor, for the evidence logged after them.
        self.kept: dict[str, OrderedDict[int, WindowReady]] = {}
        #: (sensor, window start) of the evidence logged in the session's record files (the
        #: layout with frames apart: their windows are kept until the records are read).
        self.wanted: set[tuple[str, int]] = set()
        self.wanted_windows: dict[tuple[str, int], WindowReady] = {}
        #: The run anchors of the frames file being read (``META_SPANS``) and the sensors
        #: already seen in it.
        self.anchors: dict[str, tuple[int, int]] = {}
        self.seen: set[str] = set()

    def resume(self, sensor: str) -> list[Any]:
        """At a sensor's first frame in a frames file: when the file's run anchor says the
        monitor's run began earlier than the frames read (a removed file before it), restart
        the sensor's stream on that run's grid; return the old stream's last events."""
        self.seen.add(sensor)
        got = self.anchors.get(sensor)
        if got is None or got[1] <= 0:
            return []
        st = self.streams.get(sensor)
        if st is not None and (st.windower.at(*got) or st.reorderer.pending):
            return []  # the run continues from the previous file (or is being reordered)
        out = st.close() if st is not None else []
        new = self.streams[sensor] = sensor_stream(
            self.machine, sensor, self.horizon, self.timeout_s
        )
        new.windower.resume_at(*got)
        return out

    def keep(self, w: WindowReady) -> None:
        if (w.sensor, w.start_ns) in self.wanted:
            self.wanted_windows[(w.sensor, w.start_ns)] = w
        ring = self.kept.setdefault(w.sensor, OrderedDict())
        ring[w.start_ns] = w
        while len(ring) > KEEP_WINDOWS:
            ring.popitem(last=False)

    def analyzer(self, sensor: str, fs: float) -> WindowAnalyzer | None:
        try:
            return self.pipeline.analyzers.get(sensor, fs)
        except AnalysisError as exc:
            if (sensor, fs) not in self._unanalysable:
                self._unanalysable.add((sensor, fs))
                logger.warning("sensor %s at %g Hz cannot be analysed: %s", sensor, fs, exc)
            return None

    def stream(self, sensor: str) -> SensorStream:
        st = self.streams.get(sensor)
        if st is None:
            st = self.streams[sensor] = sensor_stream(
                self.machine, sensor, self.horizon, self.timeout_s
            )
        return st


class Auditor:
    """Recomputes the windows of the sessions it is fed and matches them with the logged
    records and snapshots; :meth:`finish` counts what is left over."""

    def __init__(self, tolerance: float):
        self.report = AuditReport(tolerance=tolerance)
        self.logged: dict[_Key, IndicatorRecord] = {}
        self.recomputed: dict[_Key, Recomputed] = {}
        #: Per sensor, the (first, end) times of the frames files retention removed.
        self.removed_spans: dict[str, list[tuple[int, int]]] = defaultdict(list)

    def removed(self, sensor: str, start_ns: int, window_s: float) -> bool:
        """Whether a window overlaps frames the retention policy removed."""
        end = start_ns + round(window_s * 1e9)
        return any(lo < end and hi > start_ns for lo, hi in self.removed_spans.get(sensor, ()))

    # -- recomputation
    def windows(self, sess: Session, events: list[Any]) -> None:
        for ev in events:
            if not isinstance(ev, WindowReady):
                continue
            if sess.analyzer(ev.sensor, ev.fs_hz) is None:
                continue
            try:
                result = sess.pipeline.indicators(ev.sensor, ev.fs_hz, ev.x, ev.rpm)
            except AnalysisError as exc:
                logger.info("window %s@%d not analysable: %s", ev.sensor, ev.start_ns, exc)
                continue
            self.report.windows += 1
            self.report.signal_s += ev.x.shape[0] / ev.fs_hz
            sess.keep(ev)
            rc = Recomputed(
                machine=sess.machine.machine,
                sensor=ev.sensor,
                start_ns=ev.start_ns,
                window_s=ev.x.shape[0] / ev.fs_hz,
                rpm=ev.rpm if ev.rpm is not None else sess.machine.reference_speed_rpm,
                first_seq=ev.first_seq,
                last_seq=ev.last_seq,
                bearings=result,
            )
            for bearing in result:
                key = (rc.machine, rc.sensor, bearing, rc.start_ns)
                rec = self.logged.pop(key, None)
                if rec is not None:
                    compare_record(self.report, rec, rc)
                else:
                    self.recomputed[key] = rc

    def frame(self, sess: Session, data: bytes, publish_ns: int) -> bool:
        """Decode and feed one logged frame; False if it is invalid."""
        rep = self.report
        try:
            lf = decode_frame_message(data, publish_ns)
            frame = decode_frame(lf.raw)
        except (ValueError, FrameError, UnicodeDecodeError) as exc:
            rep.frames_invalid += 1
            if rep.frames_invalid <= MAX_INVALID_MESSAGES:
                logger.warning("invalid logged frame: %s", exc)
            return False
        rep.frames += 1
        rep.frame_signal_s += frame.n_samples / frame.sample_rate_hz
        if (
            frame.machine != sess.machine.machine
            or sess.analyzer(frame.sensor, frame.sample_rate_hz) is None
        ):
            return True
        if frame.sensor not in sess.seen:
            self.windows(sess, sess.resume(frame.sensor))
        now = publish_ns / 1e9
        if now >= sess.next_stale:
            sess.next_stale = now + _STALE_PERIOD_S
            for st in sess.streams.values():
                self.windows(sess, st.flush_stale(now))
        self.windows(sess, sess.stream(frame.sensor).push(frame, now))
        return True

    def evidence(self, sess: Session, rec: EvidenceRecord) -> None:
        """Recompute one logged snapshot from its window's frames and compare."""
        rep = self.report
        rep.evidence_logged += 1
        ring = sess.kept.get(rec.sensor)
        w = None if ring is None else ring.get(rec.window_start_ns)
        if w is None:
            w = sess.wanted_windows.get((rec.sensor, rec.window_start_ns))
        where = f"{rec.machine}/{rec.sensor}/{rec.bearing} @ {rec.window_start_ns}"
        if w is None and self.removed(rec.sensor, rec.window_start_ns, rec.window_s):
            rep.evidence_removed_by_retention += 1
            return
        if w is None or rec.machine != sess.machine.machine:
            rep.evidence_unverified += 1
            if len(rep.evidence_examples) < MAX_REPORTED:
                rep.evidence_examples.append(f"unverified {where}: its window is not held")
            return
        rpm = w.rpm if w.rpm is not None else sess.machine.reference_speed_rpm
        try:
            new = evidence_record(
                sess.machine,
                rec.sensor,
                rec.bearing,
                w.x,
                w.fs_hz,
                rpm,
                monitor=rec.monitor,
                window_start_ns=rec.window_start_ns,
                trigger=rec.trigger,
                state=rec.state,
                computed_ns=rec.computed_ns,
            )
        except (KeyError, ValueError, FloatingPointError) as exc:
            bad = [f"not recomputable: {exc}"]
            exact = False
        else:
            bad, exact = compare_evidence(rec, new, rep.tolerance)
        rep.evidence_compared += 1
        rep.evidence_exact += exact
        if bad:
            rep.evidence_mismatches += 1
            if len(rep.evidence_examples) < MAX_REPORTED:
                rep.evidence_examples.append(f"MISMATCH {where}: {'; '.join(bad)[:1000]}")

    def close_session(self, sess: Session) -> None:
        for st in sess.streams.values():
            self.windows(sess, st.close())

    # -- comparison
    def record(self, rec: IndicatorRecord) -> None:
        self.report.records_logged += 1
        key = (rec.machine, rec.sensor, rec.bearing, rec.window_start_ns)
        rc = self.recomputed.pop(key, None)
        if rc is not None:
            compare_record(self.report, rec, rc)
        elif key in self.logged:
            self.report.duplicates += 1
        else:
            self.logged[key] = rec

    def finish(self) -> AuditReport:
        rep = self.report
        for key in [k for k, r in self.logged.items() if self.removed(k[1], k[3], r.window_s)]:
            del self.logged[key]
            rep.removed_by_retention += 1
        rep.unverified = len(self.logged)
        rep.missing = len(self.recomputed)
        for (m, s, b, t), _rec in list(self.logged.items())[:10]:
            rep.unverified_examples.append(f"{m}/{s}/{b} @ {t}")
        return rep
