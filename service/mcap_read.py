"""Reading clearmon MCAP logs, including files cut short by a crash or a full disk.

The writer is :mod:`service.mcap_log`; the layout is described in ``docs/storage.md``. Every
reader here scans the file from its start with the sequential record reader of the ``mcap``
package, so that a file without summary, index or footer (the writer was killed) reads up to
its last complete chunk; the truncated tail is reported, never raised.

============================  ==================================================================
:func:`scan_file`             one pass over a file: metadata, schemas, channels and messages
:func:`iter_frames`           the raw frames of a file or directory, as :class:`LoggedFrame`
:func:`iter_records`          the indicator records of a file or directory
:func:`read_metadata`         the metadata records of a file (machine TOML, version, parameters)
:func:`load_history`          every indicator record of a machine, deduplicated and sorted
:func:`is_clean`              whether a file ends with a valid footer (else: recover it)
============================  ==================================================================
"""

from __future__ import annotations

import logging
import math
import os
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from pydantic import ValidationError

from schemas.records import IndicatorRecord

logger = logging.getLogger(__name__)

#: MCAP magic bytes (start and end of a complete file).
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Largest MCAP record read from disk (bytes): a chunk is ~1 MiB, a frame at most 16 MiB.
MAX_RECORD_BYTES = 256 * 1024 * 1024
#: Topic suffixes of the two kinds of channel.
FRAMES_SUFFIX = "/frames"
INDICATORS_SUFFIX = "/indicators"
#: Names of the metadata records written at the start of every file.
META_MACHINE = "clearmon.machine"
META_SOFTWARE = "clearmon.software"
META_PARAMETERS = "clearmon.parameters"
META_RECOVERY = "clearmon.recovery"
#: Fully qualified protobuf name of the frame message (schema name of frame channels).
FRAME_MESSAGE_NAME = "clearmon.Frame"
#: Schema name of indicator channels.
RECORD_SCHEMA_NAME = "clearmon.IndicatorRecord"

# Field numbers of ``clearmon.Frame`` (see ``service.mcap_log.frame_descriptor_set``).
F_MACHINE = 1
F_SENSOR = 2
F_SEQ = 3
F_START_NS = 4
F_SAMPLE_RATE = 5
F_N_SAMPLES = 6
F_N_CHANNELS = 7
F_RPM = 8
F_END_OF_RECORD = 9
F_RECORD_INDEX = 10
F_UNIT = 11
F_SAMPLES = 12
F_FRAME_HEAD = 13
F_FRAME_TAIL = 14
F_FRAME_RAW = 15

_FOOTER_OPCODE = 0x02
_FOOTER_LEN = 20  # summary_start u64, summary_offset_start u64, crc u32


class LogReadError(McapError):
    """A log file cannot be read at all (not MCAP, no header, unreadable)."""


# ---- frame messages -------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class LoggedFrame:
    """One raw frame as stored in a log.

    Attributes
    ----------
    machine, sensor : str
        Machine and sensor ids.
    seq : int
        Sequence number of the frame.
    start_ns : int
        Time of the first sample (ns since the epoch); also the MCAP log time.
    sample_rate_hz : float
        Sample rate (Hz).
    samples : numpy.ndarray
        ``(n, channels)`` float32, read-only.
    rpm : float or None
        Shaft speed measured over the frame (rpm).
    end_of_record : bool
        Last frame of a record.
    record_index : int or None
        Dataset record index, when the frame carried one.
    unit : str
        Unit of the samples.
    raw : bytes
        The frame exactly as received (the wire format of :mod:`schemas.frames`).
    publish_time_ns : int
        When the monitor received it (ns since the epoch).
    """

    machine: str
    sensor: str
    seq: int
    start_ns: int
    sample_rate_hz: float
    samples: np.ndarray
    rpm: float | None
    end_of_record: bool
    record_index: int | None
    unit: str
    raw: bytes
    publish_time_ns: int = 0


def _read_varint(buf: bytes, pos: int) -> tuple[int, int]:
    result = 0
    shift = 0
    while True:
        if pos >= len(buf):
            raise ValueError("truncated varint")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, pos
        shift += 7
        if shift > 63:
            raise ValueError("varint longer than 10 bytes")


def _signed64(v: int) -> int:
    return v - (1 << 64) if v >= 1 << 63 else v


def decode_frame_message(data: bytes, publish_time_ns: int = 0) -> LoggedFrame:
    """Decode a ``clearmon.Frame`` protobuf message written by :mod:`service.mcap_log`.

    Parameters
    ----------
    data : bytes
        The MCAP message data.
    publish_time_ns : int
        The message's publish time, copied into the result.

    Returns
    -------
    LoggedFrame

    Raises
    ------
    ValueError
        If the message is malformed or its sample count disagrees with its shape.
    """
    fields: dict[int, object] = {}
    pos = 0
    n = len(data)
    while pos < n:
        key, pos = _read_varint(data, pos)
        num, wt = key >> 3, key & 7
        if wt == 0:
            val, pos = _read_varint(data, pos)
            fields[num] = val
        elif wt == 1:
            if pos + 8 > n:
                raise ValueError("truncated fixed64 field")
            fields[num] = data[pos : pos + 8]
            pos += 8
        elif wt == 2:
            ln, pos = _read_varint(data, pos)
            if pos + ln > n:
                raise ValueError(f"field {num}: length {ln} runs past the message")
            fields[num] = data[pos : pos + ln]
            pos += ln
        elif wt == 5:
            if pos + 4 > n:
                raise ValueError("truncated fixed32 field")
            fields[num] = data[pos : pos + 4]
            pos += 4
        else:
            raise ValueError(f"field {num}: unsupported wire type {wt}")

    def num(field_no: int, fmt: str, default: Any) -> Any:
        v = fields.get(field_no)
        if v is None:
            return default
        if isinstance(v, int):  # a varint encoding of the same field
            return _signed64(v) if fmt in ("<q", "<i") else v
        if len(v) != struct.calcsize(fmt):
            raise ValueError(f"field {field_no}: {len(v)} bytes for {fmt}")
        return struct.unpack(fmt, v)[0]

    n_samples = int(num(F_N_SAMPLES, "<I", 0))
    n_channels = int(num(F_N_CHANNELS, "<I", 1))
    sample_bytes = bytes(fields.get(F_SAMPLES, b""))  # type: ignore[call-overload]
    if len(sample_bytes) != 4 * n_samples * n_channels:
        raise ValueError(
            f"{len(sample_bytes)} sample bytes, expected {n_samples} x {n_channels} x 4"
        )
    samples = np.frombuffer(sample_bytes, dtype="<f4").reshape(n_samples, n_channels)
    if F_FRAME_RAW in fields:
        raw = bytes(fields[F_FRAME_RAW])  # type: ignore[call-overload]
    else:
        raw = b"".join(
            (
                bytes(fields.get(F_FRAME_HEAD, b"")),  # type: ignore[call-overload]
                sample_bytes,
                bytes(fields.get(F_FRAME_TAIL, b"")),  # type: ignore[call-overload]
            )
        )
    rpm = float(num(F_RPM, "<d", math.nan))
    ridx = int(num(F_RECORD_INDEX, "<i", -1))
    return LoggedFrame(
        machine=bytes(fields.get(F_MACHINE, b"")).decode("ascii"),  # type: ignore[call-overload]
        sensor=bytes(fields.get(F_SENSOR, b"")).decode("ascii"),  # type: ignore[call-overload]
        seq=int(num(F_SEQ, "<Q", 0)),
        start_ns=int(num(F_START_NS, "<q", 0)),
        sample_rate_hz=float(num(F_SAMPLE_RATE, "<d", 0.0)),
        samples=samples,
        rpm=None if math.isnan(rpm) else rpm,
        end_of_record=bool(fields.get(F_END_OF_RECORD, 0)),  # a varint
        record_index=None if ridx < 0 else ridx,
        unit=bytes(fields.get(F_UNIT, b"")).decode("ascii"),  # type: ignore[call-overload]
        raw=raw,
        publish_time_ns=publish_time_ns,
    )


def decode_record_message(data: bytes) -> IndicatorRecord:
    """Decode an indicator record message (JSON; indicators are always finite numbers).

    Parameters
    ----------
    data : bytes
        The MCAP message data.

    Returns
    -------
    IndicatorRecord

    Raises
    ------
    pydantic.ValidationError
        If the message is not a valid record.
    """
    return IndicatorRecord.model_validate_json(data)


# ---- scanning -------------------------------------------------------------------------------
@dataclass
class ScanResult:
    """What a scan found about a file's integrity (filled in while iterating).

    Attributes
    ----------
    path : Path
        The file.
    messages : int
        Messages read.
    complete : bool
        The footer was reached (the file was closed properly).
    error : str or None
        Why reading stopped early (``None`` when complete).
    metadata : dict
        Metadata records read so far, by name.
    """

    path: Path
    messages: int = 0
    complete: bool = False
    error: str | None = None
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)


#: What :func:`scan_file` yields: a Schema, Channel, Metadata, or (Channel, Message).
ScanItem = Schema | Channel | Metadata | tuple[Channel, Message]


def scan_file(
    path: str | os.PathLike[str],
    result: ScanResult | None = None,
    *,
    topic_filter: Callable[[str], bool] | None = None,
    raw_records: bool = False,
) -> Iterator[ScanItem]:
    """Read a file's records in order, stopping quietly at a truncated or corrupt tail.

    Parameters
    ----------
    path : path-like
        An MCAP file, complete or cut short.
    result : ScanResult, optional
        Filled with the message count, completeness and the reason reading stopped.
    topic_filter : callable, optional
        Only messages whose channel topic passes are yielded.
    raw_records : bool
        Also yield Schema, Channel and Metadata records (for rewriting a file).

    Yields
    ------
    ScanItem
        ``(channel, message)`` pairs, and the other records when ``raw_records``.

    Raises
    ------
    LogReadError
        If the file cannot be opened or does not start with an MCAP header.
    """
    p = Path(path)
    res = result if result is not None else ScanResult(p)
    try:
        fh = open(p, "rb")
    except OSError as exc:
        raise LogReadError(f"{p}: cannot open: {exc}") from exc
    try:
        head = fh.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise LogReadError(f"{p}: not an MCAP file (magic {head[:8]!r})")
        fh.seek(0)
        reader = StreamReader(fh, record_size_limit=MAX_RECORD_BYTES)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        records = reader.records
        while True:
            try:
                rec = next(records)
            except StopIteration:
                res.complete = True
                break
            except Exception as exc:  # truncated tail: EndOfFile, zstd, struct errors...
                res.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                break
            if isinstance(rec, Message):
                ch = channels.get(rec.channel_id)
                if ch is None:
                    res.error = f"message on unknown channel {rec.channel_id}"
                    break
                if topic_filter is not None and not topic_filter(ch.topic):
                    continue
                res.messages += 1
                yield ch, rec
            elif isinstance(rec, Schema):
                if rec.id not in schemas:
                    schemas[rec.id] = rec
                    if raw_records:
                        yield rec
            elif isinstance(rec, Channel):
                if rec.id not in channels:
                    channels[rec.id] = rec
                    if raw_records:
                        yield rec
            elif isinstance(rec, Metadata):
                res.metadata[rec.name] = dict(rec.metadata)
                if raw_records:
                    yield rec
    finally:
        fh.close()
    if res.error is not None:
        logger.debug("%s: read %d messages, stopped early: %s", p, res.messages, res.error)


def is_clean(path: str | os.PathLike[str]) -> bool:
    """Whether a file ends with a footer record and the closing magic (it was closed properly).

    Parameters
    ----------
    path : path-like
        An MCAP file.

    Returns
    -------
    bool
        False for a file cut short (crash, full disk) or unreadable.
    """
    tail = len(MCAP_MAGIC) + 1 + 8 + _FOOTER_LEN
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(MCAP_MAGIC))
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            if head != MCAP_MAGIC or size < len(MCAP_MAGIC) + tail:
                return False
            fh.seek(size - tail)
            buf = fh.read(tail)
    except OSError:
        return False
    opcode, length = struct.unpack_from("<BQ", buf, 0)
    return opcode == _FOOTER_OPCODE and length == _FOOTER_LEN and buf[-8:] == MCAP_MAGIC


def log_files(path_or_dir: str | os.PathLike[str]) -> list[Path]:
    """The ``.mcap`` files of a path: the file itself, or a directory's files, sorted by path.

    Parameters
    ----------
    path_or_dir : path-like
        A file or a directory (searched recursively).

    Returns
    -------
    list of Path
        Sorted by path; the file names sort in time order within a machine directory.

    Raises
    ------
    FileNotFoundError
        If the path does not exist.
    """
    p = Path(path_or_dir)
    if p.is_dir():
        return sorted(q for q in p.rglob("*.mcap") if q.is_file())
    if p.is_file():
        return [p]
    raise FileNotFoundError(f"{p}: no such file or directory")


# ---- public helpers -------------------------------------------------------------------------
def _is_frames(topic: str) -> bool:
    return topic.endswith(FRAMES_SUFFIX)


def _is_indicators(topic: str) -> bool:
    return topic.endswith(INDICATORS_SUFFIX)


def _iter_decoded(
    path_or_dir: str | os.PathLike[str],
    results: list[ScanResult] | None,
    topic_filter: Callable[[str], bool],
    decode: Callable[[Any], Any],
    what: str,
) -> Iterator[Any]:
    """Decode the messages of the channels ``topic_filter`` accepts, file by file, skipping
    (with a warning) those that do not decode."""
    for path in log_files(path_or_dir):
        res = ScanResult(path)
        if results is not None:
            results.append(res)
        for ch, msg in scan_file(path, res, topic_filter=topic_filter):  # type: ignore[misc]
            try:
                yield decode(msg)
            except (ValidationError, ValueError, UnicodeDecodeError) as exc:
                logger.warning("%s: %s: invalid %s: %s", path, ch.topic, what, exc)


def iter_frames(
    path_or_dir: str | os.PathLike[str],
    results: list[ScanResult] | None = None,
) -> Iterator[LoggedFrame]:
    """Every raw frame of a file or directory, in file order.

    Parameters
    ----------
    path_or_dir : path-like
        One MCAP file or a directory of them.
    results : list, optional
        Receives one :class:`ScanResult` per file (integrity report).

    Yields
    ------
    LoggedFrame
    """
    return _iter_decoded(
        path_or_dir,
        results,
        _is_frames,
        lambda msg: decode_frame_message(msg.data, msg.publish_time),
        "frame message",
    )


def iter_records(
    path_or_dir: str | os.PathLike[str],
    results: list[ScanResult] | None = None,
) -> Iterator[IndicatorRecord]:
    """Every indicator record of a file or directory, in file order (duplicates kept).

    Parameters
    ----------
    path_or_dir : path-like
        One MCAP file or a directory of them.
    results : list, optional
        Receives one :class:`ScanResult` per file (integrity report).

    Yields
    ------
    IndicatorRecord
    """
    return _iter_decoded(
        path_or_dir,
        results,
        _is_indicators,
        lambda msg: decode_record_message(msg.data),
        "indicator record",
    )


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """The metadata records of one file, by name.

    clearmon writes its metadata (``clearmon.machine`` with the machine TOML,
    ``clearmon.software``, ``clearmon.parameters``) right after the header, so only the start
    of the file is read; chunks are not decompressed.

    Parameters
    ----------
    path : path-like
        An MCAP file, complete or cut short.

    Returns
    -------
    dict
        ``{name: {key: value}}``.

    Raises
    ------
    LogReadError
        If the file is not MCAP.
    """
    p = Path(path)
    out: dict[str, dict[str, str]] = {}
    try:
        fh = open(p, "rb")
    except OSError as exc:
        raise LogReadError(f"{p}: cannot open: {exc}") from exc
    try:
        if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise LogReadError(f"{p}: not an MCAP file")
        if is_clean(p):  # complete file: seek to the records through the metadata index
            try:
                fh.seek(0)
                for rec in SeekingReader(fh).iter_metadata():
                    out[rec.name] = dict(rec.metadata)
                return out
            except Exception as exc:
                logger.debug("%s: metadata index unusable (%s): scanning", p, exc)
                out.clear()
        fh.seek(0)
        reader = StreamReader(fh, emit_chunks=True, record_size_limit=MAX_RECORD_BYTES)
        try:
            for rec in reader.records:
                if isinstance(rec, Metadata):
                    out[rec.name] = dict(rec.metadata)
        except Exception as exc:  # truncated tail
            logger.debug("%s: metadata scan stopped: %s", p, exc)
    finally:
        fh.close()
    return out


def load_history(
    log_dir: str | os.PathLike[str],
    machine_id: str,
    results: list[ScanResult] | None = None,
) -> list[IndicatorRecord]:
    """Every indicator record of a machine's logs, deduplicated and sorted by time.

    Reads ``<log_dir>/<machine_id>/*.mcap``, including files cut short by a crash (read up
    to their last complete chunk). Two records with the same bearing, sensor and window start
    are one point: the first one read (oldest file first) is kept.

    Parameters
    ----------
    log_dir : path-like
        The monitor's log directory.
    machine_id : str
        Machine id (the subdirectory name).
    results : list, optional
        Receives one :class:`ScanResult` per file.

    Returns
    -------
    list of IndicatorRecord
        Sorted by ``(window_start_ns, bearing, sensor)``; empty if there are no logs.
    """
    mdir = Path(log_dir) / machine_id
    if not mdir.is_dir():
        return []
    seen: dict[tuple[str, int, str], IndicatorRecord] = {}
    for path in sorted(mdir.glob("*.mcap")):
        try:
            for rec in iter_records(path, results):
                if rec.machine != machine_id:
                    continue
                seen.setdefault((rec.bearing, rec.window_start_ns, rec.sensor), rec)
        except LogReadError as exc:
            logger.warning("skipping unreadable log %s: %s", path, exc)
    return sorted(seen.values(), key=lambda r: (r.window_start_ns, r.bearing, r.sensor))


def count_messages(paths: Iterable[str | os.PathLike[str]]) -> dict[str, int]:
    """Messages per topic over some files (a quick integrity summary).

    Parameters
    ----------
    paths : iterable of path-like
        MCAP files.

    Returns
    -------
    dict
        ``{topic: count}``.
    """
    counts: dict[str, int] = {}
    for path in paths:
        for ch, _msg in scan_file(path):  # type: ignore[misc]
            counts[ch.topic] = counts.get(ch.topic, 0) + 1
    return counts
