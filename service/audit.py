"""Offline audit of MCAP logs: recompute every indicator from the logged frames and compare.

For each logging session (one :class:`~service.storage.logger.McapLogger`, possibly several rotated
files) the logged raw frames are decoded with :func:`schemas.frames.decode_frame`, fed in
logged order (the order the monitor received them) to the same streaming window grid the
monitor uses (:class:`service.windows.SensorStream`, docs/CONTRACTS.md), with the reorder
horizon and timeout read from the logged parameters and the receive times as the clock; every
window is analysed with :class:`service.analysis.WindowAnalyzer` built from the logged machine
TOML. Each recomputed record is matched with the logged one (same machine, sensor, bearing and
window start) and every indicator, ``rpm``, ``window_s``, ``first_seq`` and ``last_seq`` are
compared.

Tolerance: an indicator matches when ``|a - b| <= tolerance * max(|a|, |b|)`` (both NaN also
match); the default ``1e-9`` is far above the rounding of double precision and far below any
physically meaningful change. With the same numpy/scipy build the recomputation is bit for bit
identical (the report counts exact matches separately).

Evidence snapshots (``/<bearing>/evidence``) are recomputed from the logged frames of their
window (:func:`service.evidence.evidence_record`, the monitor's own path) and compared: the
diagnosis, markers, sideband pairs and every scalar exactly, both spectra as float32 values bit
for bit (the computation is deterministic: the same float32 samples through the same FFTs;
the logged values are written with 9 significant digits, which read back into the same
float32), within ``tolerance`` of the spectrum's largest value otherwise (a different FFT
build), reported as mismatches. A snapshot whose window's samples are no longer held (more
than :data:`KEEP_WINDOWS` windows of its sensor between them) is unverified.

Outcome classes: *mismatch* (a logged value differs: exit 1), *unverified* (a logged record
with no recomputed window: its frames are not in the audited files, e.g. a window that starts
in a file not given), *missing* (a recomputed window with no logged record: the record was lost
in a crash after its frames were flushed). With ``strict`` the last two fail too.
"""

from __future__ import annotations

import json
import logging
import math
import os
import threading
import time
from collections import OrderedDict, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from schemas.errors import SchemaError
from schemas.evidence import EvidenceRecord
from schemas.frames import FrameError, decode_frame
from schemas.machine import MachineConfig
from schemas.records import INDICATOR_NAMES, IndicatorRecord
from service.analysis import AnalysisError, WindowAnalyzer
from service.evidence import evidence_record
from service.health import health_from_metadata
from service.pipeline.analyzers import AnalyzerCache, sensor_stream
from service.storage.errors import LogReadError
from service.storage.evidence_codec import decode_evidence_message
from service.storage.frame_codec import decode_frame_message
from service.storage.layout import (
    MAX_INVALID_MESSAGES,
    META_MACHINE,
    META_SOFTWARE,
    META_SPANS,
    file_kind,
    is_evidence_topic,
    is_frames_topic,
    is_indicators_topic,
)
from service.storage.reader import (
    ScanResult,
    iter_evidence,
    iter_records,
    log_files,
    read_log_config,
    read_metadata,
    scan_file,
)
from service.storage.record_codec import decode_record_message
from service.storage.retention import read_removals
from service.windows import (
    DEFAULT_HORIZON,
    DEFAULT_REORDER_TIMEOUT_S,
    SensorStream,
    WindowReady,
)

logger = logging.getLogger(__name__)

#: Default relative tolerance of the comparison.
DEFAULT_TOLERANCE = 1e-9
#: How the monitor calls ``flush_stale`` (s): every 0.2 s of its worker loop.
_STALE_PERIOD_S = 0.2
#: Mismatches kept in the report (all are counted).
MAX_REPORTED = 50
#: Windows of samples kept per sensor for the evidence snapshots logged after them.
KEEP_WINDOWS = 32


class AuditInputError(LogReadError):
    """The input cannot be audited (no file, not MCAP, no machine metadata)."""


@dataclass
class Mismatch:
    """One logged value that differs from the recomputed one."""

    machine: str
    sensor: str
    bearing: str
    window_start_ns: int
    field: str
    logged: Any
    recomputed: Any
    rel: float

    def __str__(self) -> str:
        return (
            f"{self.machine}/{self.sensor}/{self.bearing} @ {self.window_start_ns}: "
            f"{self.field} logged {self.logged!r} recomputed {self.recomputed!r} "
            f"(rel {self.rel:.3g})"
        )


@dataclass
class IndicatorStat:
    """Comparison statistics of one indicator over every compared record."""

    compared: int = 0
    exact: int = 0
    max_rel: float = 0.0


@dataclass
class AuditReport:
    """What an audit found.

    Attributes
    ----------
    files : int
        Files read.
    truncated_files : list of str
        Files read only up to a cut (crash, full disk) with the reason.
    refused_files : list of str
        Files whose reading stopped on a record that breaks a rule of the readers (a limit,
        a chunk that does not decompress to its declared size, a malformed record, too many
        invalid messages), with the reason: the audit fails.
    interrupted : bool
        The audit was stopped (SIGINT/SIGTERM) before it read everything: it fails.
    frames, frames_invalid : int
        Logged frames read, and those that did not decode.
    records_logged : int
        Logged indicator records (duplicates included).
    records_compared : int
        Logged records matched with a recomputed one.
    records_exact : int
        Compared records equal bit for bit in every field.
    unverified : int
        Logged records without a recomputed window.
    missing : int
        Recomputed records absent from the log.
    duplicates : int
        Logged records seen more than once (same key).
    mismatches : int
        Compared records with at least one field beyond the tolerance.
    indicators : dict
        :class:`IndicatorStat` per indicator name.
    examples : list of Mismatch
        The first mismatches.
    tolerance : float
        Relative tolerance used.
    signal_s : float
        Seconds of signal recomputed (windows x window length, per sensor summed).
    elapsed_s : float
        Wall time of the audit.
    """

    files: int = 0
    truncated_files: list[str] = field(default_factory=list)
    refused_files: list[str] = field(default_factory=list)
    interrupted: bool = False
    frames: int = 0
    frames_invalid: int = 0
    records_logged: int = 0
    records_compared: int = 0
    records_exact: int = 0
    unverified: int = 0
    missing: int = 0
    duplicates: int = 0
    mismatches: int = 0
    windows: int = 0
    indicators: dict[str, IndicatorStat] = field(
        default_factory=lambda: {n: IndicatorStat() for n in INDICATOR_NAMES}
    )
    examples: list[Mismatch] = field(default_factory=list)
    unverified_examples: list[str] = field(default_factory=list)
    tolerance: float = DEFAULT_TOLERANCE
    signal_s: float = 0.0
    frame_signal_s: float = 0.0
    elapsed_s: float = 0.0
    #: Logged health answers recomputed from each file's starting state and its records.
    health_compared: int = 0
    health_exact: int = 0
    health_mismatches: int = 0
    health_examples: list[str] = field(default_factory=list)
    #: Logged evidence snapshots, recomputed from their window's frames and compared.
    evidence_logged: int = 0
    evidence_compared: int = 0
    evidence_exact: int = 0
    evidence_mismatches: int = 0
    evidence_unverified: int = 0
    evidence_examples: list[str] = field(default_factory=list)
    #: Logged records (and evidence snapshots) whose window's frames the retention policy
    #: removed (its removal log): not checked, a pass unless ``strict``.
    removed_by_retention: int = 0
    evidence_removed_by_retention: int = 0
    #: Frames files removed by retention (the removal log's entries).
    files_removed: int = 0

    def passed(self, strict: bool = False) -> bool:
        """True when no value mismatches, no file was refused and the audit ran to its end
        (and, if ``strict``, nothing is unverified/missing)."""
        if (
            self.mismatches
            or self.health_mismatches
            or self.evidence_mismatches
            or self.refused_files
            or self.interrupted
        ):
            return False
        return not strict or (
            self.unverified == 0
            and self.missing == 0
            and self.evidence_unverified == 0
            and self.removed_by_retention == 0
            and self.evidence_removed_by_retention == 0
        )

    @property
    def bit_identical(self) -> bool:
        """Every compared record reproduced exactly."""
        return self.records_compared > 0 and self.records_exact == self.records_compared

    def summary(self) -> str:
        """A human-readable multi-line summary."""
        lines = [
            f"files read           {self.files}"
            + (f" ({len(self.truncated_files)} cut short)" if self.truncated_files else "")
            + (f" ({len(self.refused_files)} refused)" if self.refused_files else ""),
            f"frames               {self.frames}"
            + (f" ({self.frames_invalid} invalid)" if self.frames_invalid else ""),
            f"windows recomputed   {self.windows}",
            f"records logged       {self.records_logged}"
            + (f" ({self.duplicates} duplicates)" if self.duplicates else ""),
            f"records compared     {self.records_compared}",
            f"bit-for-bit equal    {self.records_exact}",
            f"mismatches           {self.mismatches} (tolerance {self.tolerance:g} relative)",
            f"unverified (no frames for the window)  {self.unverified}",
            f"{self.removed_by_retention} windows not checked: frames removed by retention "
            f"({self.files_removed} files in the removal log; "
            f"{self.evidence_removed_by_retention} evidence snapshots)",
            f"missing (recomputed, not logged)       {self.missing}",
            f"health recomputed     {self.health_compared} "
            f"({self.health_exact} bit-for-bit equal, {self.health_mismatches} mismatches)",
            f"evidence recomputed   {self.evidence_compared} of {self.evidence_logged} "
            f"({self.evidence_exact} bit-for-bit equal, {self.evidence_mismatches} mismatches, "
            f"{self.evidence_unverified} unverified)",
            "max relative difference per indicator:",
        ]
        for name, st in self.indicators.items():
            lines.append(f"  {name:<14} {st.max_rel:.3g}  ({st.exact}/{st.compared} exact)")
        if self.signal_s and self.elapsed_s:
            lines.append(
                f"speed                {self.frame_signal_s / self.elapsed_s:.0f}x real time "
                f"({self.frame_signal_s:.1f} s of signal in {self.elapsed_s:.2f} s)"
            )
        for path in self.truncated_files:
            lines.append(f"cut short: {path}")
        for path in self.refused_files:
            lines.append(f"REFUSED {path}")
        if self.interrupted:
            lines.append("INTERRUPTED before the end of the input")
        for m in self.examples:
            lines.append(f"MISMATCH {m}")
        for u in self.unverified_examples:
            lines.append(f"unverified {u}")
        for h in self.health_examples:
            lines.append(f"HEALTH MISMATCH {h}")
        for e in self.evidence_examples:
            lines.append(f"EVIDENCE {e}")
        return "\n".join(lines)


def _rel(a: float | None, b: float | None) -> float:
    if a is None or b is None:
        return 0.0 if a is b else math.inf
    if math.isnan(a) and math.isnan(b):
        return 0.0
    if a == b:
        return 0.0
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale > 0 and math.isfinite(scale) else math.inf


def _same_bits(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    return a == b or (math.isnan(a) and math.isnan(b))


_Key = tuple[str, str, str, int]


@dataclass
class _Recomputed:
    machine: str
    sensor: str
    start_ns: int
    window_s: float
    rpm: float
    first_seq: int
    last_seq: int
    bearings: dict[str, Any]


class _Session:
    """One logging session: the streams of its sensors, fed in logged order."""

    def __init__(self, machine: MachineConfig, params: dict[str, Any]):
        self.machine = machine
        self.horizon = int(params.get("reorder_horizon_frames", DEFAULT_HORIZON))
        self.timeout_s = float(params.get("reorder_timeout_s", DEFAULT_REORDER_TIMEOUT_S))
        self.streams: dict[str, SensorStream] = {}
        self.analyzers = AnalyzerCache(machine)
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
            return self.analyzers.get(sensor, fs)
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


class _Auditor:
    def __init__(self, tolerance: float):
        self.report = AuditReport(tolerance=tolerance)
        self.logged: dict[_Key, IndicatorRecord] = {}
        self.recomputed: dict[_Key, _Recomputed] = {}
        #: Per sensor, the (first, end) times of the frames files retention removed.
        self.removed_spans: dict[str, list[tuple[int, int]]] = defaultdict(list)

    def removed(self, sensor: str, start_ns: int, window_s: float) -> bool:
        """Whether a window overlaps frames the retention policy removed."""
        end = start_ns + round(window_s * 1e9)
        return any(lo < end and hi > start_ns for lo, hi in self.removed_spans.get(sensor, ()))

    # -- recomputation
    def windows(self, sess: _Session, events: list[Any]) -> None:
        for ev in events:
            if not isinstance(ev, WindowReady):
                continue
            an = sess.analyzer(ev.sensor, ev.fs_hz)
            if an is None:
                continue
            try:
                result = an.analyze(ev.x, ev.rpm)
            except (AnalysisError, ValueError, FloatingPointError) as exc:
                logger.info("window %s@%d not analysable: %s", ev.sensor, ev.start_ns, exc)
                continue
            self.report.windows += 1
            self.report.signal_s += ev.x.shape[0] / ev.fs_hz
            sess.keep(ev)
            rc = _Recomputed(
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
                    self.compare(rec, rc)
                else:
                    self.recomputed[key] = rc

    def frame(self, sess: _Session, data: bytes, publish_ns: int) -> bool:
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

    def evidence(self, sess: _Session, rec: EvidenceRecord) -> None:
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

    def close_session(self, sess: _Session) -> None:
        for st in sess.streams.values():
            self.windows(sess, st.close())

    # -- comparison
    def record(self, rec: IndicatorRecord) -> None:
        self.report.records_logged += 1
        key = (rec.machine, rec.sensor, rec.bearing, rec.window_start_ns)
        rc = self.recomputed.pop(key, None)
        if rc is not None:
            self.compare(rec, rc)
        elif key in self.logged:
            self.report.duplicates += 1
        else:
            self.logged[key] = rec

    def compare(self, rec: IndicatorRecord, rc: _Recomputed) -> None:
        rep = self.report
        rep.records_compared += 1
        new = rc.bearings[rec.bearing]
        bad: list[Mismatch] = []
        exact = True

        def check(name: str, a: Any, b: Any, rel: float, same: bool, tol: float) -> None:
            nonlocal exact
            exact = exact and same
            if rel > tol:
                bad.append(
                    Mismatch(
                        rec.machine, rec.sensor, rec.bearing, rec.window_start_ns, name, a, b, rel
                    )
                )

        for name in INDICATOR_NAMES:
            a, b = getattr(rec.indicators, name), getattr(new, name)
            if a is None:
                continue  # not logged (velocity RMS before it existed): nothing to compare
            rel = _rel(a, b)
            st = rep.indicators[name]
            st.compared += 1
            same = _same_bits(a, b)
            st.exact += same
            if math.isfinite(rel):
                st.max_rel = max(st.max_rel, rel)
            else:
                st.max_rel = math.inf
            check(name, a, b, rel, same, rep.tolerance)
        check(
            "rpm",
            rec.rpm,
            rc.rpm,
            _rel(rec.rpm, rc.rpm),
            _same_bits(rec.rpm, rc.rpm),
            rep.tolerance,
        )
        check(
            "window_s",
            rec.window_s,
            rc.window_s,
            _rel(rec.window_s, rc.window_s),
            rec.window_s == rc.window_s,
            rep.tolerance,
        )
        for name in ("first_seq", "last_seq"):
            a, b = getattr(rec, name), getattr(rc, name)
            check(name, a, b, 0.0 if a == b else math.inf, a == b, 0.0)
        rep.records_exact += exact
        if bad:
            rep.mismatches += 1
            room = MAX_REPORTED - len(rep.examples)
            rep.examples.extend(bad[: max(room, 0)])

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


def compare_evidence(
    logged: EvidenceRecord, new: EvidenceRecord, tolerance: float
) -> tuple[list[str], bool]:
    """What differs between a logged and a recomputed snapshot, and whether they are equal
    bit for bit.

    Exact: the window's provenance, rpm, every scalar, the markers, the sideband pairs and the
    diagnosis (as JSON). Spectra: float32 bit for bit, or within ``tolerance`` of the
    spectrum's largest value (reported with the largest difference when beyond it).
    """
    bad: list[str] = []
    exact = True
    a, b = logged.model_dump(mode="json"), new.model_dump(mode="json")
    ea, eb = a.pop("evidence"), b.pop("evidence")
    for k in a:
        if a[k] != b[k]:
            bad.append(f"{k} logged {a[k]!r} recomputed {b[k]!r}")
    for name in ("spectrum", "envelope_spectrum"):
        sa, sb = ea.pop(name), eb.pop(name)
        va = np.asarray(sa.pop("values"), dtype=np.float32)
        vb = np.asarray(sb.pop("values"), dtype=np.float32)
        if sa != sb or va.shape != vb.shape:
            bad.append(f"{name} logged {sa} ({va.size} bins) recomputed {sb} ({vb.size} bins)")
            continue
        if np.array_equal(va.view(np.uint32), vb.view(np.uint32)):
            continue
        exact = False
        scale = float(np.max(np.abs(va))) or 1.0
        diff = float(np.max(np.abs(va.astype(np.float64) - vb))) / scale
        if diff > tolerance:
            bad.append(f"{name} values differ by up to {diff:.3g} of its largest value")
    for k in ea:
        if ea[k] != eb[k]:
            bad.append(
                f"evidence.{k} differs: logged {str(ea[k])[:200]} recomputed {str(eb[k])[:200]}"
            )
    return bad, exact and not bad


def _audit_health(
    path: Path, machine: MachineConfig, rep: AuditReport, stop: threading.Event | None = None
) -> None:
    """Recompute the file's health answers from its starting state and its records."""
    try:
        mh = health_from_metadata(machine, read_metadata(path))
    except ValueError as exc:
        rep.health_mismatches += 1
        rep.health_examples.append(f"{path}: {exc}")
        return
    if mh is None:
        return  # written before health was logged
    for recs, h in mh.replay(iter_records(path, stop=stop)):
        for r in recs:
            rep.health_compared += 1
            if r.health == h:
                rep.health_exact += 1
            else:
                rep.health_mismatches += 1
                if len(rep.health_examples) < MAX_REPORTED:
                    rep.health_examples.append(
                        f"{r.machine}/{r.sensor}/{r.bearing} @ {r.window_start_ns}: logged "
                        f"{None if r.health is None else r.health.model_dump()} != {h.model_dump()}"
                    )


def _file_index(meta: dict[str, dict[str, str]]) -> int:
    try:
        return int(meta.get(META_SOFTWARE, {}).get("file_index", "0"))
    except ValueError:
        return 0


def _session_key(meta: dict[str, dict[str, str]], path: Path) -> tuple[str, str]:
    sw = meta.get(META_SOFTWARE, {})
    machine = meta.get(META_MACHINE, {}).get("machine", "")
    return machine, sw.get("session_ns", str(path))


def audit(
    path_or_dir: str | os.PathLike[str],
    tolerance: float = DEFAULT_TOLERANCE,
    stop: threading.Event | None = None,
) -> AuditReport:
    """Recompute every logged indicator from the logged frames and compare.

    Parameters
    ----------
    path_or_dir : path-like
        One MCAP file, or a directory (searched recursively) of a monitor's logs. Give the
        whole directory of a session to verify windows that span a file rotation.
    tolerance : float
        Relative tolerance of the comparison (>= 0).
    stop : threading.Event, optional
        Checked before every record: when set, the audit stops (``interrupted``: it fails).

    Returns
    -------
    AuditReport
        A file whose reading stops on a record that breaks a rule of the readers is listed
        in ``refused_files`` and fails the audit (a file cut short by a crash does not).

    Raises
    ------
    AuditInputError
        If there is no MCAP file, or a file is not MCAP or has no machine metadata.
    """
    if not tolerance >= 0:
        raise ValueError(f"tolerance must be >= 0, got {tolerance}")
    t0 = time.perf_counter()
    try:
        files = log_files(path_or_dir)
    except FileNotFoundError as exc:
        raise AuditInputError(str(exc)) from None
    if not files:
        raise AuditInputError(f"{path_or_dir}: no .mcap files")
    # group files by (machine, session), keeping the order within a group
    groups: dict[tuple[str, str], list[Path]] = defaultdict(list)
    configs: dict[Path, tuple[MachineConfig, dict[str, Any]]] = {}
    configs_meta: dict[Path, dict[str, dict[str, str]]] = {}
    for p in files:
        try:
            meta = configs_meta[p] = read_metadata(p)
            configs[p] = read_log_config(p, meta)
            groups[_session_key(meta, p)].append(p)
        except (LogReadError, SchemaError) as exc:
            raise AuditInputError(f"{p}: cannot audit: {exc}") from None
    aud = _Auditor(tolerance)
    for mdir in sorted({p.parent for p in files}):
        for entry in read_removals(mdir):
            if entry.get("kind") != "frames":
                continue
            aud.report.files_removed += 1
            for sensor, (lo, hi) in entry.get("spans", {}).items():
                aud.removed_spans[sensor].append((int(lo), int(hi)))
    logger.info("auditing %d file(s) of %s", len(files), path_or_dir)
    for _key, paths in groups.items():
        # a session's files in the order it opened them (names sort by second, then by a
        # counter that does not sort past 9 within one second)
        paths = sorted(paths, key=lambda q: _file_index(configs_meta[q]))
        machine, params = configs[paths[0]]
        sess = _Session(machine, params)
        if any(file_kind(p.name) == "records" for p in paths):
            # frames apart from records: every frame file first, then the record files, with
            # the windows of the logged evidence kept until then
            paths = sorted(paths, key=lambda q: file_kind(q.name) == "records")
            try:
                for p in paths:
                    if file_kind(p.name) == "records":
                        sess.wanted.update(
                            (ev.sensor, ev.window_start_ns) for ev in iter_evidence(p, stop=stop)
                        )
            except LogReadError as exc:
                raise AuditInputError(f"cannot audit: {exc}") from None
        for p in paths:
            if stop is not None and stop.is_set():
                break
            res = ScanResult(p)
            aud.report.files += 1
            sess.seen = set()
            sess.anchors = {}
            if file_kind(p.name) == "frames":
                for sensor, text in configs_meta[p].get(META_SPANS, {}).items():
                    try:
                        d = json.loads(text)
                        sess.anchors[sensor] = (int(d["anchor_ns"]), int(d["offset_samples"]))
                    except (ValueError, KeyError, TypeError):
                        logger.warning("%s: unreadable %s of %s", p, META_SPANS, sensor)
            invalid = 0
            items = scan_file(p, res, stop=stop)
            for ch, msg in items:  # type: ignore[misc]
                if is_frames_topic(ch.topic):
                    ok = aud.frame(sess, msg.data, msg.publish_time)
                elif is_indicators_topic(ch.topic):
                    try:
                        aud.record(decode_record_message(msg.data))
                        ok = True
                    except ValueError as exc:
                        ok = False
                        if invalid < MAX_INVALID_MESSAGES:
                            logger.warning("%s: invalid logged record: %s", p, exc)
                elif is_evidence_topic(ch.topic):
                    try:
                        ev = decode_evidence_message(msg.data)
                        ok = True
                    except ValueError as exc:
                        ok = False
                        if invalid < MAX_INVALID_MESSAGES:
                            logger.warning("%s: invalid logged evidence: %s", p, exc)
                    else:
                        aud.evidence(sess, ev)
                else:
                    continue
                invalid += not ok
                if invalid > MAX_INVALID_MESSAGES:
                    items.close()  # type: ignore[attr-defined]
                    res.refuse(
                        f"more than {MAX_INVALID_MESSAGES} invalid messages (MAX_INVALID_MESSAGES)"
                    )
                    break
            if res.stopped:
                break
            if res.corrupt:
                aud.report.refused_files.append(f"{p}: {res.error}")
                logger.error("%s: refused: %s", p, res.error)
            elif not res.complete:
                aud.report.truncated_files.append(f"{p} ({res.error})")
            _audit_health(p, machine, aud.report, stop)
        if stop is not None and stop.is_set():
            aud.report.interrupted = True
            break
        aud.close_session(sess)
    rep = aud.finish()
    rep.elapsed_s = time.perf_counter() - t0
    return rep
