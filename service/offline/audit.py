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
than :data:`~service.offline.audit_session.KEEP_WINDOWS` windows of its sensor between them)
is unverified.

Outcome classes: *mismatch* (a logged value differs: exit 1), *unverified* (a logged record
with no recomputed window: its frames are not in the audited files, e.g. a window that starts
in a file not given), *missing* (a recomputed window with no logged record: the record was lost
in a crash after its frames were flushed). With ``strict`` the last two fail too.

The pieces: :mod:`~service.offline.audit_report` (what was found),
:mod:`~service.offline.audit_session` (the recomputation of a session's windows),
:mod:`~service.offline.audit_compare` (a logged value against its recomputation); this module
reads the files, groups them by session and drives the rest.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from schemas.errors import SchemaError
from schemas.machine import MachineConfig
from service.health import health_from_metadata
from service.offline.audit_report import (
    DEFAULT_TOLERANCE,
    MAX_REPORTED,
    AuditInputError,
    AuditReport,
)
from service.offline.audit_session import Auditor, Session
from service.storage.errors import LogReadError
from service.storage.evidence_codec import decode_evidence_message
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
    iter_evidence,
    iter_records,
    log_files,
    read_log_config,
    read_metadata,
)
from service.storage.record_codec import decode_record_message
from service.storage.retention import read_removals
from service.storage.scan import ScanResult, scan_file
from service.storage.spans import parse_span

logger = logging.getLogger(__name__)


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
    aud = Auditor(tolerance)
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
        sess = Session(machine, params)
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
                        span = parse_span(text)
                        sess.anchors[sensor] = (span.anchor_ns, span.offset_samples)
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
