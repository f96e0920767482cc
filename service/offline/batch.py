"""Offline analysis of recordings: what ``clearmon analyze`` computes, as rows.

Each record read by :mod:`service.readers` is one run: windows are cut inside it (the grid of
docs/CONTRACTS.md), never across records. Rows are plain dicts ready for JSON.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, TypedDict, Unpack

from schemas.machine import MachineConfig
from service.analysis import WindowResult, analyze_array
from service.pipeline.records import Member, RecordPipeline
from service.prognostics.params import Priors
from service.prognostics.signal_check import signal_fault
from service.readers import RawRecord, ReaderError, read_path

log = logging.getLogger(__name__)


def iso_utc(ns: int | None) -> str | None:
    """ISO 8601 UTC (second resolution unless sub-second) of ns since the epoch, or None."""
    if ns is None:
        return None
    t = datetime.fromtimestamp(ns / 1e9, tz=UTC)
    if ns % 10**9 == 0:
        return t.strftime("%Y-%m-%dT%H:%M:%SZ")
    return t.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _sensor_columns(
    machine: MachineConfig, rec: RawRecord, sensor: str | None, channel: int | None
) -> list[tuple[str, int]]:
    """The (sensor id, column) pairs to analyse in ``rec``.

    Without ``sensor`` and ``channel``, a machine that declares ``channels`` accepts only
    records of that many columns, or of one column when it has a single sensor; anything else
    is a :class:`ReaderError` naming the file, the columns found and the columns expected.
    ``sensor`` or ``channel`` pick a column explicitly and skip that check.
    """
    n_cols = rec.data.shape[1]
    if sensor is not None:
        col = channel if channel is not None else machine.sensor(sensor).channel
        if n_cols == 1 and channel is None:
            col = 0
        if col >= n_cols:
            raise ReaderError(rec.source, f"has {n_cols} column(s); channel {col} requested")
        return [(sensor, col)]
    if channel is not None:
        if channel >= n_cols:
            raise ReaderError(rec.source, f"has {n_cols} column(s); channel {channel} requested")
        return [(machine.sensors[0].id, channel)]
    expected = machine.channels
    if (
        expected is not None
        and n_cols != expected
        and not (n_cols == 1 and len(machine.sensors) == 1)
    ):
        raise ReaderError(
            rec.source,
            f"has {n_cols} column(s) but machine {machine.machine} expects {expected} (its "
            "channels): a recording of another layout? (--sensor or --channel reads one column)",
        )
    if n_cols == 1:
        return [(machine.sensors[0].id, 0)]
    cols = [(s.id, s.channel) for s in machine.sensors if s.channel < n_cols]
    if not cols:
        raise ReaderError(rec.source, f"none of the machine's sensor channels in {n_cols} columns")
    return cols


@dataclass(frozen=True)
class SensorRecord:
    """One sensor column of one record, with the sample rate and speed it is analysed at.

    ``fs_hz``: the ``fs_hz`` override, else the file's, else the sensor's configured rate;
    ``rpm``: the override, else the file's, else None (the machine's reference speed).
    """

    record: RawRecord
    sensor: str
    column: int
    fs_hz: float
    rpm: float | None


class RecordSelection(TypedDict, total=False):
    """Which sensor columns of each record to analyse, and at what rate and speed.

    Every key is optional (absent or None: the default).

    Attributes
    ----------
    sensor : str
        Only this sensor (default: every sensor whose channel the file has).
    channel : int
        Column to read for the sensor (default: the sensor's configured channel).
    fs_hz : float
        Sample rate (Hz), overriding the file's and the configuration's.
    rpm : float
        Reference-shaft speed (rpm), overriding the file's and the configuration's.
    """

    sensor: str | None
    channel: int | None
    fs_hz: float | None
    rpm: float | None


def _records_columns(
    paths: Iterable[str], machine: MachineConfig, selection: RecordSelection
) -> Iterator[tuple[RawRecord, list[SensorRecord]]]:
    """Every record of ``paths`` with the sensor columns to analyse in it (in file order)."""
    sensor, channel = selection.get("sensor"), selection.get("channel")
    fs_hz, rpm = selection.get("fs_hz"), selection.get("rpm")
    if sensor is not None:
        machine.sensor(sensor)  # KeyError early
    for path in paths:
        for rec in read_path(path):
            cols = [
                SensorRecord(
                    rec,
                    sid,
                    col,
                    float(fs_hz or rec.fs_hz or machine.sensor(sid).sample_rate_hz),
                    rpm if rpm is not None else rec.rpm,
                )
                for sid, col in _sensor_columns(machine, rec, sensor, channel)
            ]
            yield rec, cols


def sensor_records(
    paths: Iterable[str], machine: MachineConfig, **selection: Unpack[RecordSelection]
) -> Iterator[SensorRecord]:
    """The sensor columns of every record of ``paths``, as :func:`analyze_paths` reads them.

    Parameters
    ----------
    paths : iterable of str
        Files or directories (see :mod:`service.readers`).
    machine : MachineConfig
        The machine the recordings come from.
    **selection
        ``sensor``, ``channel``, ``fs_hz`` (Hz), ``rpm``: see :class:`RecordSelection`.

    Raises
    ------
    ReaderError
        For unreadable input.
    KeyError
        For an unknown sensor.
    """
    for _rec, cols in _records_columns(paths, machine, selection):
        yield from cols


def analyze_paths(
    paths: Iterable[str],
    machine: MachineConfig,
    *,
    with_health: bool = True,
    priors: Priors | None = None,
    **selection: Unpack[RecordSelection],
) -> Iterator[dict[str, Any]]:
    """Yield one row per window per sensor over every record of ``paths``, read as one run.

    Each row carries ``run_time_s`` (seconds from the run's start) and, per bearing, its
    ``health`` after the window (:class:`service.pipeline.records.RecordPipeline`: the same
    step as the monitor's), fused over the sensors of the same window, so every row of a
    window carries the same health.

    Parameters
    ----------
    paths, machine, **selection
        As for :func:`sensor_records`.
    with_health : bool
        Compute the bearings' health (default True).
    priors : Priors, optional
        Health priors instead of the machine's ``[health]`` ones (evaluation).

    Raises
    ------
    ReaderError, KeyError
        As for :func:`sensor_records` (unreadable input, unknown sensor).
    """
    # every group takes its health: a run's records are read in the order given
    pipeline = RecordPipeline(machine, with_health=with_health, priors=priors, in_order=False)
    clock = _RunClock()
    for rec, columns in _records_columns(paths, machine, selection):
        per_sensor: list[tuple[str, int, float, list[WindowResult]]] = []
        for sc in columns:
            sid, col, fs = sc.sensor, sc.column, sc.fs_hz
            results = analyze_array(
                rec.data[:, col],
                fs,
                machine,
                sid,
                rpm=sc.rpm,
                start_ns=rec.start_ns,
                analyzer=pipeline.analyzers.get(sid, fs),
            )
            per_sensor.append((sid, col, fs, results))
        t_rec = clock.record_start_s(rec)
        # every sensor's windows in time order (sensors in column order within a window)
        windows = sorted(
            (
                (round(w.window_start_s, 6), k, sid, col, fs, w)
                for k, (sid, col, fs, results) in enumerate(per_sensor)
                for w in results
            ),
            key=lambda item: (item[0], item[1]),
        )
        healths: dict[tuple[float, str], dict[str, Any]] = {}
        if pipeline.health is not None:
            healths = _record_health(pipeline, rec, windows, t_rec)
        for offset, _k, sid, _col, _fs, w in windows:
            row: dict[str, Any] = {
                "source": rec.source,
                "sensor": sid,
                "window_start_s": round(w.window_start_s + (rec.elapsed_s or 0.0), 6),
                "run_time_s": round(t_rec + offset, 6),
                "window_s": round(w.window_s, 6),
                "time": iso_utc(w.start_ns),
                "rpm": w.rpm,
                "bearings": {
                    b: {
                        **v.model_dump(),
                        **({"health": healths[offset, b]} if (offset, b) in healths else {}),
                    }
                    for b, v in w.bearings.items()
                },
            }
            yield row
        clock.advance(rec, per_sensor)


#: A window of a record: (offset in the record (s), column index, sensor, column, fs, result).
_Window = tuple[float, int, str, int, float, WindowResult]


def _record_health(
    pipeline: RecordPipeline,
    rec: RawRecord,
    windows: list[_Window],
    t_rec: float,
) -> dict[tuple[float, str], dict[str, Any]]:
    """Each bearing's health after each window of one record, ``{(offset, bearing): health}``.

    The pipeline joins the windows of the sensors that watch a bearing (over the sensors
    present in the record, flushed at its end), so a window's health fuses every sensor that
    gave it; the health time is the window's run time (s).
    """
    present: dict[str, list[str]] = {}
    for _o, _k, sid, _c, _f, w in windows:
        for b in w.bearings:
            if sid not in present.setdefault(b, []):
                present[b].append(sid)
    pipeline.set_joins({b: tuple(s) for b, s in present.items()}, max_pending=len(windows) + 1)
    released = []
    for offset, _k, sid, col, fs, w in windows:
        i0 = round(w.window_start_s * fs)
        fault = signal_fault(rec.data[i0 : i0 + w.n_samples, col])
        t_s = round(t_rec + offset, 6)
        for b, ind in w.bearings.items():
            member = Member((offset, b), ind, fault, w.rpm, t_s)
            released.extend(pipeline.join(b, sid, round(offset * 1e9), member))
    released.extend(pipeline.flush())
    out: dict[tuple[float, str], dict[str, Any]] = {}
    for items, h in released:
        assert h is not None  # in_order=False: every group takes its health
        for key in items:
            out[key] = h.model_dump()
    return out


class _RunClock:
    """Seconds from the run's start of each record: from its elapsed time (FEMTO time of day),
    its absolute start, or, for records without either, the durations of those before it."""

    def __init__(self) -> None:
        self.first_ns: int | None = None
        self.next_s = 0.0

    def record_start_s(self, rec: RawRecord) -> float:
        if rec.elapsed_s is not None:
            return float(rec.elapsed_s)
        if rec.start_ns is not None:
            if self.first_ns is None:
                self.first_ns = rec.start_ns
            return (rec.start_ns - self.first_ns) / 1e9
        return self.next_s

    def advance(self, rec: RawRecord, per_sensor: list[Any]) -> None:
        fs = per_sensor[0][2] if per_sensor else 1.0
        self.next_s = self.record_start_s(rec) + rec.data.shape[0] / fs
