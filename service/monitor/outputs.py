"""Where a monitor's frames and records go: one room for every output of the path.

:class:`MonitorOutputs` receives each accepted raw frame (written to the MCAP log) and each
batch of records with health from :class:`~service.monitor.core.MonitorCore` (its
``on_accepted`` and ``on_records``), and hands every record to the retention policy, the
trend history served by the trend queryables, the evidence keeper, the MCAP log, the
record's Zenoh publisher and the historian writer. None of them can stop the worker: a
storage failure is remembered for the status, a publisher or historian failure is logged.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from schemas.frames import Frame
from schemas.records import IndicatorRecord
from service.historian.buffered import BufferedHistorianWriter
from service.history import TrendHistory
from service.monitor.evidence import EvidenceKeeper
from service.monitor.persistence import NullStorage, Storage
from service.storage.retention import Retention

log = logging.getLogger(__name__)

__all__ = ["MonitorOutputs"]


class MonitorOutputs:
    """The outputs of a monitor's worker: MCAP log, trend history, evidence, Zenoh, historian.

    Parameters
    ----------
    history : TrendHistory
        The in-memory trend store the trend queryables answer from.
    evidence : EvidenceKeeper
        Takes evidence snapshots at watch/alarm onsets.

    Attributes
    ----------
    storage : Storage
        The MCAP log (a :class:`~service.monitor.persistence.NullStorage` without a log dir).
    retention : Retention or None
        The raw-frame retention policy in force, if any.
    historian : BufferedHistorianWriter or None
        The historian writer, if a historian is configured.
    publishers : dict of str to publisher
        The indicator publisher of each bearing.
    storage_error : str or None
        The last storage failure (for the status).
    """

    def __init__(self, history: TrendHistory, evidence: EvidenceKeeper):
        self.history = history
        self.evidence = evidence
        self.storage: Storage = NullStorage()
        self.retention: Retention | None = None
        self.historian: BufferedHistorianWriter | None = None
        self.publishers: dict[str, Any] = {}
        self.storage_error: str | None = None

    def frame(self, raw: bytes, frame: Frame) -> None:
        """Log an accepted raw frame (as received) in MCAP."""
        if not isinstance(self.storage, NullStorage):
            self.storage_call(self.storage.write_frame, raw, frame)

    def records(self, records: list[IndicatorRecord]) -> None:
        """Hand records with health to every output, in the order they were released."""
        if self.retention is not None:
            self.retention.observe(records)
        for rec in records:
            self.history.add(rec)
            self.evidence.observe(rec)
            self.storage_call(self.storage.write_record, rec)
            pub = self.publishers.get(rec.bearing)
            if pub is not None:
                try:
                    pub.put(rec.model_dump_json().encode())
                except Exception:
                    log.warning("publishing a record failed", exc_info=True)
        if self.historian is not None and records:
            try:  # queued, never blocking on the database
                self.historian.write(records)
            except Exception as exc:
                log.error("historian writer: %s", exc)

    def write_evidence(self) -> None:
        """Log the evidence snapshots taken since the last call."""
        for ev in self.evidence.drain():
            self.storage_call(self.storage.write_evidence, ev)

    def storage_call(self, fn: Callable[..., object], *args: Any) -> None:
        """Call a storage writer; a failure is logged and kept for the status, never raised."""
        try:
            fn(*args)
        except Exception as exc:  # a writer must not raise, but never crash on it
            if not isinstance(self.storage, NullStorage):
                log.error("storage error: %s", exc)
            self.storage_error = str(exc)

    def apply_retention(self) -> None:
        """Remove the closed files the retention policy no longer keeps."""
        ret = self.retention
        if ret is None:
            return
        st = self.storage
        try:
            ret.apply([getattr(st, "frames_path", None), getattr(st, "path", None)])
        except Exception as exc:  # retention must never stop the monitor
            log.error("retention: %s: %s", type(exc).__name__, exc)

    @property
    def storage_ok(self) -> bool:
        """Whether the log writer works."""
        return bool(getattr(self.storage, "ok", True)) and self.storage_error is None
