"""What a monitor keeps on disk: the storage protocol, its null version, and what a monitor
reads back from its MCAP logs at start (the health state to resume, the trend history).

:func:`open_storage` opens the MCAP writer (:mod:`service.storage.logger`), or a
:class:`NullStorage` that carries the reason logging is unavailable; :func:`resume_health`
reads the health state at the end of the latest log file; :func:`load_logged_history` the
indicator records of earlier runs.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from schemas.evidence import EvidenceRecord
from schemas.frames import Frame
from schemas.machine import MachineConfig
from schemas.records import IndicatorRecord
from service.health import MachineHealth, health_from_metadata
from service.historian.url import open_historian
from service.history import TrendHistory
from service.monitor.settings import MonitorSettings
from service.storage.layout import holds_records
from service.storage.logger import McapLogger
from service.storage.reader import iter_records, load_history, read_metadata

log = logging.getLogger(__name__)


class Storage(Protocol):
    """What the monitor needs of its log writer (``service.storage.logger.McapLogger``)."""

    ok: bool
    error: str | None

    # what the writes answer (whether the message was logged) is not used
    def write_frame(self, raw: bytes, frame: Frame) -> object: ...
    def write_record(self, rec: IndicatorRecord) -> object: ...
    def write_evidence(self, rec: EvidenceRecord) -> object: ...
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

    def write_evidence(self, rec: EvidenceRecord) -> None:
        """Discard an evidence snapshot."""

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
    on_frames_closed: Callable[[Path], None] | None = None,
    frames_rotate_s: float | None = None,
) -> Storage:
    """Open the MCAP writer, or a :class:`NullStorage` carrying the reason it is unavailable."""
    if log_dir is None:
        return NullStorage()
    kwargs: dict[str, Any] = {
        "flush_s": settings.flush_s,
        "monitor_id": settings.monitor_id,
        "extra_metadata": extra_metadata,
    }
    if on_frames_closed is not None:  # a retention policy: frames apart from records
        kwargs["split_frames"] = True
        kwargs["on_frames_closed"] = on_frames_closed
        kwargs["frames_rotate_s"] = frames_rotate_s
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
    # frames files carry no health state: only record files (and the earlier layout's)
    for path in sorted((q for q in mdir.glob("*.mcap") if holds_records(q.name)), reverse=True):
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


def load_historian_history(
    url: str,
    machine: MachineConfig,
    history: TrendHistory,
    max_points: int | None,
    reload_s: float | None = None,
) -> int | None:
    """Load the recent series of ``machine`` from the historian at ``url`` into ``history``.

    Per bearing, the windows from ``max_points`` hops before its latest window (every one
    when ``max_points`` is None), and no older than ``reload_s`` seconds before it (None: no
    age limit): at least what the in-memory history keeps, which trims the rest; the API with
    the same historian serves the older windows. They are read as columns
    (:meth:`SqlHistorian.history_columns`), not as one record each. Returns the indicator
    points loaded; None when the historian cannot be read or holds no record of the machine
    (the caller then reads the MCAP logs).
    """
    try:
        h = open_historian(url)
    except Exception as exc:
        log.warning("trend history not read from the historian: %s", exc)
        return None
    try:
        latest = h.latest(machine.machine)
        if not latest:
            log.info(
                "the historian holds no record of %s (`clearmon historian import` fills it "
                "from the logs)",
                machine.machine,
            )
            return None
        hop_ns = int(machine.indicator.hop_s * 1e9)
        loaded: list[tuple[str, Any]] = []
        for rec in latest:
            end = rec.window_start_ns
            start = None if max_points is None else end - max_points * hop_ns
            if reload_s is not None:
                newest = end - int(reload_s * 1e9)
                start = newest if start is None else max(start, newest)
            # the latest of the bearing's records: on a tie, the last sensor in sorted order
            last = h.records_at(machine.machine, rec.bearing, end)[-1]
            loaded.append(
                (rec.bearing, (*h.history_columns(machine.machine, rec.bearing, start), last))
            )
        return sum(history.load_columns(b, *cols) for b, cols in loaded)
    except Exception as exc:
        log.warning("trend history not read from the historian: %s", exc)
        return None
    finally:
        try:
            h.close()
        except Exception:
            log.debug("historian close failed", exc_info=True)


def historian_changes(
    url: str, machine: MachineConfig
) -> tuple[list[tuple[int, str | None, str]], int] | None:
    """The machine's state changes in the historian, and the log time up to which it holds
    every bearing's records (the earliest of the bearings' latest window ends, ns): what a
    restart's retention need not read from the record files. None when it cannot be read or
    holds nothing of the machine."""
    try:
        with open_historian(url) as h:
            latest = h.latest(machine.machine)
            if not latest:
                return None
            changes = [
                (c.t_ns, c.from_state, c.to_state)
                for b in sorted({r.bearing for r in latest})
                for c in h.state_changes(machine.machine, b)
            ]
            window_ns = round(machine.indicator.window_s * 1e9)
            return changes, min(r.window_start_ns for r in latest) + window_ns
    except Exception as exc:
        log.warning("state changes not read from the historian: %s", exc)
        return None


def load_logged_history(log_dir: Path, machine_id: str) -> list[IndicatorRecord]:
    """Indicator records of earlier runs, from the MCAP logs (empty when none or unreadable)."""
    try:
        return list(load_history(log_dir, machine_id))
    except Exception as exc:
        log.error("rebuilding the trend history from %s failed: %s", log_dir, exc)
        return []
