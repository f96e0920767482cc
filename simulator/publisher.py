"""Publish accelerometer frames on Zenoh from a dataset, any recording, or the live physics.

Three parts, each usable alone:

- **Sources** yield :class:`SourceRecord`\\ s (one record: a start time, a sample rate and one
  column per sensor). :func:`dataset_records` reads a dataset directory (``manifest.json`` and
  one ``.npy`` per record, columns named by ``manifest.channels``); :func:`reader_records`
  reads anything ``clearmon analyze`` reads through :mod:`service.readers` (columns by each
  sensor's ``channel``); :func:`physics_records` runs :func:`simulator.physics.simulate` chunk
  by chunk (each chunk one record).
- :func:`frames_of_records` cuts records into frames (:mod:`schemas.frames`) of ``frame_s``:
  frame start times follow the record's start time, sequence numbers run on per sensor across
  records, and the last frame of every record carries ``END_OF_RECORD``.
- :func:`publish` sends them, one reliable publisher per sensor with congestion control BLOCK,
  paced against the samples' own time (real time, a speed-up factor, or as fast as subscribers
  take them). Gaps between records are compressed: only sample time is paced, so an 838-hour
  run of hourly snapshots replays in the time of its samples while keeping its timestamps.

Nothing here imports the monitor; the only ``service`` imports are the readers (lazily), the
Zenoh edge used by :func:`publish`, and the pacing, statistics and drain it shares with
``clearmon replay`` (:mod:`service.offline.publishing`).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from schemas import keys
from schemas.dataset import read_manifest
from schemas.frames import encode_frame
from schemas.machine import MachineConfig
from service.offline.publishing import (
    Pacer,
    PublishStats,
    drain,
    frames_received,
    wait_matching,
)

log = logging.getLogger(__name__)


class PublishError(RuntimeError):
    """The publisher cannot start or run (no subscriber, unusable source...)."""


@dataclass(frozen=True, eq=False)
class SourceRecord:
    """One record to publish.

    Attributes
    ----------
    index : int
        Record index in the source.
    start_ns : int
        Start of the record (ns since the epoch).
    fs_hz : float
        Sample rate (Hz).
    data : numpy.ndarray
        ``(n, len(sensors))`` samples.
    sensors : tuple of str
        Sensor id of each column.
    rpm : float or None
        Shaft speed (rpm) if known.
    unit : str
        Unit of the samples.
    """

    index: int
    start_ns: int
    fs_hz: float
    data: np.ndarray
    sensors: tuple[str, ...]
    rpm: float | None = None
    unit: str = ""


# ---- sources ----------------------------------------------------------------------------------
def dataset_records(
    directory: str | Path, machine: MachineConfig, limit: int | None = None
) -> Iterator[SourceRecord]:
    """Records of a dataset directory (``manifest.json`` + one ``.npy`` per record).

    Columns are matched to sensors by ``manifest.channels``; channels the machine does not
    know are skipped (with a warning).

    Raises
    ------
    schemas.dataset.DatasetError
        On an invalid manifest.
    PublishError
        If no channel is a sensor of the machine, or a record file has the wrong shape.
    """
    d = Path(directory)
    man = read_manifest(d)
    known = {s.id for s in machine.sensors}
    cols = [(i, c) for i, c in enumerate(man.channels) if c in known]
    skipped = [c for c in man.channels if c not in known]
    if skipped:
        log.warning("dataset channels %s are not sensors of %s: skipped", skipped, machine.machine)
    if not cols:
        raise PublishError(
            f"{d}: no channel of {man.channels} is a sensor of machine {machine.machine} "
            f"({sorted(known)})"
        )
    if man.machine != machine.machine:
        log.warning("dataset is of machine %r, publishing as %r", man.machine, machine.machine)
    idx = [i for i, _ in cols]
    sensors = tuple(c for _, c in cols)
    for k, rec in enumerate(man.records):
        if limit is not None and k >= limit:
            return
        arr = np.load(d / rec.file, mmap_mode="r", allow_pickle=False)
        if arr.ndim == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.shape[1] != len(man.channels):
            raise PublishError(
                f"{d / rec.file}: shape {arr.shape} does not match {len(man.channels)} channels"
            )
        yield SourceRecord(
            index=k,
            start_ns=rec.start_ns,
            fs_hz=man.sample_rate_hz,
            data=np.asarray(arr[:, idx], dtype=np.float32),
            sensors=sensors,
            rpm=rec.rpm,
            unit=man.unit,
        )


def reader_records(
    path: str | Path,
    machine: MachineConfig,
    limit: int | None = None,
    start_ns: int | None = None,
) -> Iterator[SourceRecord]:
    """Records of any file or directory ``clearmon analyze`` reads (via :mod:`service.readers`).

    Each sensor takes the column given by its ``channel``; a recording without timestamps
    starts at ``start_ns`` (default: now) and its records follow one another.
    """
    from service.readers import read_path  # the only service import of the sources

    base = time.time_ns() if start_ns is None else int(start_ns)
    t_next = base
    for k, raw in enumerate(read_path(path)):
        if limit is not None and k >= limit:
            return
        n_cols = raw.data.shape[1]
        sensors = [s for s in machine.sensors if s.channel < n_cols]
        if not sensors:
            raise PublishError(
                f"{raw.source}: {n_cols} column(s); no sensor of {machine.machine} has a "
                "channel in range"
            )
        fs = raw.fs_hz or sensors[0].sample_rate_hz
        if raw.start_ns is not None:
            t0 = raw.start_ns
        elif raw.elapsed_s is not None:
            t0 = base + round(raw.elapsed_s * 1e9)
        else:
            t0 = t_next
        t_next = t0 + round(raw.data.shape[0] / fs * 1e9)
        yield SourceRecord(
            index=k,
            start_ns=t0,
            fs_hz=float(fs),
            data=np.asarray(raw.data[:, [s.channel for s in sensors]], dtype=np.float32),
            sensors=tuple(s.id for s in sensors),
            rpm=raw.rpm,
            unit=sensors[0].unit,
        )


def physics_records(
    machine: MachineConfig,
    *,
    chunk_s: float | None = None,
    clearance_m: float | tuple[float, float] = 30e-6,
    speed_rpm: float | None = None,
    limit: int | None = None,
    start_ns: int | None = None,
    stop: threading.Event | None = None,
) -> Iterator[SourceRecord]:
    """Records simulated live by the physics model, one chunk of ``chunk_s`` each.

    Parameters
    ----------
    machine : MachineConfig
        Sensors take the model's output column given by their ``channel`` (0: shaft I
        housing, 1: shaft II housing).
    chunk_s : float, optional
        Length of each simulated record (s); default the machine's ``window_s``.
    clearance_m : float or (float, float)
        Radial clearance (m) of all bearings, or per shaft.
    speed_rpm : float, optional
        Input speed (rpm); default the machine's reference speed.
    limit : int, optional
        Number of records (default: until ``stop`` is set).
    start_ns : int, optional
        Start of the first record (default: now); records follow one another.
    stop : threading.Event, optional
        Ends the stream.
    """
    from simulator.physics import simulate

    chunk = float(chunk_s or machine.indicator.window_s)
    rpm = float(speed_rpm or machine.reference_speed_rpm)
    sensors = [s for s in machine.sensors if s.channel < 2]
    if not sensors:
        raise PublishError(f"machine {machine.machine}: no sensor on model channels 0 or 1")
    fs = sensors[0].sample_rate_hz
    t0 = time.time_ns() if start_ns is None else int(start_ns)
    k = 0
    while (limit is None or k < limit) and not (stop is not None and stop.is_set()):
        res = simulate(clearance_m=clearance_m, duration_s=chunk, fs_hz=fs, speed_rpm=rpm)
        accel = np.asarray(res.accel, dtype=np.float32)
        yield SourceRecord(
            index=k,
            start_ns=t0,
            fs_hz=float(res.fs_hz),
            data=accel[:, [s.channel for s in sensors]],
            sensors=tuple(s.id for s in sensors),
            rpm=rpm,
            unit=sensors[0].unit,
        )
        t0 += round(accel.shape[0] / res.fs_hz * 1e9)
        k += 1


# ---- frames -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class OutFrame:
    """One encoded frame and where it goes."""

    sensor: str
    payload: bytes
    duration_s: float
    group: int  # frames of one group (same index in one record) are paced together


def frames_of_records(
    records: Iterable[SourceRecord], machine_id: str, frame_s: float = 0.1
) -> Iterator[OutFrame]:
    """Cut records into frames, interleaving the sensors frame by frame.

    Parameters
    ----------
    records : iterable of SourceRecord
    machine_id : str
        Machine id written in every frame.
    frame_s : float
        Frame length (s); the last frame of a record may be shorter.
    """
    if not frame_s > 0:
        raise ValueError(f"frame_s must be > 0, got {frame_s}")
    seqs: dict[str, int] = {}
    group = 0
    for rec in records:
        n = rec.data.shape[0]
        if n == 0:
            log.warning("record %d is empty: skipped", rec.index)
            continue
        step = max(1, round(frame_s * rec.fs_hz))
        for lo in range(0, n, step):
            hi = min(lo + step, n)
            start = rec.start_ns + round(lo / rec.fs_hz * 1e9)
            last = hi == n
            for j, sensor in enumerate(rec.sensors):
                seq = seqs.get(sensor, 0)
                seqs[sensor] = seq + 1
                payload = encode_frame(
                    machine_id,
                    sensor,
                    seq=seq,
                    start_ns=start,
                    sample_rate_hz=rec.fs_hz,
                    samples=rec.data[lo:hi, j],
                    unit=rec.unit,
                    rpm=rec.rpm,
                    end_of_record=last,
                    record_index=rec.index,
                )
                yield OutFrame(sensor, payload, (hi - lo) / rec.fs_hz, group)
            group += 1


# ---- publishing -------------------------------------------------------------------------------
def publish(
    frames: Iterable[OutFrame],
    machine: MachineConfig,
    transport: Any,
    *,
    rate: float | None = 1.0,
    wait_s: float = 10.0,
    linger_s: float = 1.0,
    stop: threading.Event | None = None,
    node: Any = None,
) -> PublishStats:
    """Publish frames on ``clearmon/<machine>/<sensor>/frames``.

    Parameters
    ----------
    frames : iterable of OutFrame
        From :func:`frames_of_records`.
    machine : MachineConfig
        The machine (its sensors get a publisher each before the first frame).
    transport : service.zenoh_io.TransportOptions
        How to join Zenoh (ignored when ``node`` is given).
    rate : float or None
        Speed-up factor against sample time (1.0 = real time); None publishes as fast as the
        subscribers take the frames (congestion control BLOCK throttles the publisher).
    wait_s : float
        Wait up to this long for a subscriber to match before the first frame (s). With
        ``rate=None`` no subscriber by then is an error; otherwise a warning. 0: do not wait.
    linger_s : float
        After the last frame, wait until the monitors have received every frame sent, at most
        this long without progress (s; :func:`~service.offline.publishing.drain`).
    stop : threading.Event, optional
        Stops publishing early.
    node : service.zenoh_io.Node, optional
        Use an open node instead of opening one.

    Returns
    -------
    PublishStats
        ``received``: what the monitors counted after the drain (None when none answered).

    Raises
    ------
    PublishError
        If ``rate`` is None and no subscriber matched within ``wait_s``.
    """
    from service.zenoh_io import open_node

    if node is None:
        with open_node(transport, stop) as own:
            return publish(
                frames,
                machine,
                transport,
                rate=rate,
                wait_s=wait_s,
                linger_s=linger_s,
                stop=stop,
                node=own,
            )
    pubs = {s.id: node.publisher(keys.frames(machine.machine, s.id)) for s in machine.sensors}
    if wait_s > 0:
        if wait_matching(pubs.values(), wait_s, stop):
            log.info("subscriber matched: publishing")
        elif rate is None:
            raise PublishError(
                f"no subscriber matched {keys.frames(machine.machine)} within {wait_s:g} s"
            )
        else:
            log.warning("no subscriber yet after %.1f s: publishing anyway", wait_s)
    received_before = frames_received(node, machine.machine)
    stats = PublishStats()
    pacer = Pacer(rate)
    pacer.start()
    t0 = time.monotonic()
    last_group = -1
    group_dur = 0.0
    for f in frames:
        if stop is not None and stop.is_set():
            break
        if f.group != last_group:
            stats.data_s += group_dur
            last_group, group_dur = f.group, f.duration_s
            # a frame is "available" once its samples exist: at the end of its duration
            pacer.wait_until(stats.data_s + group_dur, stop)
        pub = pubs.get(f.sensor)
        if pub is None:
            pub = pubs[f.sensor] = node.publisher(keys.frames(machine.machine, f.sensor))
        pub.put(f.payload)
        stats.count(f.sensor, len(f.payload))
    stats.data_s += group_dur
    stats.wall_s = time.monotonic() - t0
    log.info("published %s", stats.as_dict())
    if linger_s > 0:
        stats.received = drain(node, machine.machine, received_before, stats.frames, linger_s, stop)
    return stats
