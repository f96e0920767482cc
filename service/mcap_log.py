"""The storage edge: a monitor's MCAP logs (raw frames and indicator records), and recovery.

Layout (details and measured figures in ``docs/storage.md``):

- files ``<log_dir>/<machine>/<machine>-<YYYYmmddTHHMMSSZ>-<n>.mcap``, rotated by size or age,
  zstd-compressed chunks;
- metadata records at the start of every file: ``clearmon.machine`` (the machine TOML),
  ``clearmon.software`` (versions, monitor id, logging session), ``clearmon.parameters``
  (algorithm parameters, JSON values);
- channel ``/<sensor>/frames``: protobuf ``clearmon.Frame`` (FileDescriptorSet schema built
  here by hand), samples as a packed ``repeated float`` (plottable in Foxglove) plus the frame
  header bytes, so the frame as received is rebuilt byte for byte;
- channel ``/<bearing>/indicators``: :class:`~schemas.records.IndicatorRecord` as ``json`` with
  a ``jsonschema`` schema (every indicator a plottable number);
- log time = frame start (``start_ns``) or window end for records; publish time = receive time.

Crash safety: :meth:`McapLogger.maybe_flush` closes the current chunk at most every
``flush_s`` seconds and flushes (and by default fsyncs) the file, so a killed process loses at
most the messages of the last ``flush_s`` seconds; the readers of :mod:`service.mcap_read`
read a file up to its last complete chunk. :func:`recover_file` rewrites such a file into a
complete, indexed one.

Storage errors (disk full, permissions) never raise into the caller: the logger sets
``ok = False`` and ``error``, drops what it cannot write (counted), and retries opening a new
file every ``retry_s`` seconds.

This module and :mod:`service.mcap_read` are the only ones that import ``mcap``.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import struct
import time
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _pkg_version
from pathlib import Path
from typing import IO, Any

import mcap
import numpy as np
from mcap.records import Channel, Metadata, Schema
from mcap.well_known import MessageEncoding, SchemaEncoding

from schemas.machine import MachineConfig, machine_to_toml
from schemas.records import IndicatorRecord
from service import mcap_read as _r
from service.mcap_read import (
    FRAME_MESSAGE_NAME,
    META_MACHINE,
    META_PARAMETERS,
    META_RECOVERY,
    META_SOFTWARE,
    RECORD_SCHEMA_NAME,
    LoggedFrame,
    LogReadError,
    ScanResult,
    is_clean,
    iter_frames,
    iter_records,
    load_history,
    log_files,
    read_metadata,
    scan_file,
)
from service.mcap_writer import McapWriter

__all__ = [
    "LogReadError",
    "LoggedFrame",
    "McapLogger",
    "encode_frame_message",
    "frame_descriptor_set",
    "is_clean",
    "iter_frames",
    "iter_records",
    "load_history",
    "log_files",
    "read_metadata",
    "record_json_schema",
    "recover_dir",
    "recover_file",
]

logger = logging.getLogger(__name__)

MiB = 1024 * 1024
#: Default chunk size (bytes of uncompressed records). A chunk is also closed at every flush.
DEFAULT_CHUNK_BYTES = 1 * MiB


def _software_version() -> str:
    """clearmon's version (the installed distribution; ``service`` does not import ``clearmon``)."""
    try:
        return _pkg_version("clearmon")
    except PackageNotFoundError:
        return "0.0.0+unknown"


_COMPRESSION = {"zstd": "zstd", "none": ""}  # option name -> MCAP chunk compression
#: Suffix of a file being rewritten by :func:`recover_file`.
RECOVERING_SUFFIX = ".recovering"
#: Suffix given to a file that could not be read at all, or to a kept original.
CORRUPT_SUFFIX = ".corrupt"


# ---- protobuf, by hand (wire format: developers.google.com/protocol-buffers/docs/encoding) ---
_VARINT1 = [bytes((v,)) for v in range(0x80)]


def _varint(v: int) -> bytes:
    if 0 <= v < 0x4000:  # lengths and keys: one or two bytes
        return _VARINT1[v] if v < 0x80 else bytes(((v & 0x7F) | 0x80, v >> 7))
    v &= 0xFFFFFFFFFFFFFFFF  # negative int32/int64: two's complement, 10 bytes
    out = bytearray()
    while v > 0x7F:
        out.append((v & 0x7F) | 0x80)
        v >>= 7
    out.append(v)
    return bytes(out)


def _key(num: int, wire_type: int) -> bytes:
    return _varint((num << 3) | wire_type)


def _len_field(num: int, data: bytes) -> bytes:
    return _key(num, 2) + _varint(len(data)) + data


def _varint_field(num: int, v: int) -> bytes:
    return _key(num, 0) + _varint(v)


_TYPE_DOUBLE, _TYPE_FLOAT, _TYPE_FIXED64, _TYPE_FIXED32, _TYPE_BOOL = 1, 2, 6, 7, 8
_TYPE_STRING, _TYPE_BYTES, _TYPE_SFIXED32, _TYPE_SFIXED64 = 9, 12, 15, 16
_LABEL_OPTIONAL, _LABEL_REPEATED = 1, 3

#: The fields of ``clearmon.Frame``: (name, number, type, repeated). Numbers are fixed-width
#: (one ``struct.pack`` per frame, no varint loop in Python).
FRAME_FIELDS: tuple[tuple[str, int, int, bool], ...] = (
    ("machine", _r.F_MACHINE, _TYPE_STRING, False),
    ("sensor", _r.F_SENSOR, _TYPE_STRING, False),
    ("seq", _r.F_SEQ, _TYPE_FIXED64, False),
    ("start_ns", _r.F_START_NS, _TYPE_SFIXED64, False),
    ("sample_rate_hz", _r.F_SAMPLE_RATE, _TYPE_DOUBLE, False),
    ("n_samples", _r.F_N_SAMPLES, _TYPE_FIXED32, False),
    ("n_channels", _r.F_N_CHANNELS, _TYPE_FIXED32, False),
    ("rpm", _r.F_RPM, _TYPE_DOUBLE, False),
    ("end_of_record", _r.F_END_OF_RECORD, _TYPE_BOOL, False),
    ("record_index", _r.F_RECORD_INDEX, _TYPE_SFIXED32, False),
    ("unit", _r.F_UNIT, _TYPE_STRING, False),
    ("samples", _r.F_SAMPLES, _TYPE_FLOAT, True),
    ("frame_head", _r.F_FRAME_HEAD, _TYPE_BYTES, False),
    ("frame_tail", _r.F_FRAME_TAIL, _TYPE_BYTES, False),
    ("frame_raw", _r.F_FRAME_RAW, _TYPE_BYTES, False),
)


def _json_name(name: str) -> str:
    head, *rest = name.split("_")
    return head + "".join(p.capitalize() for p in rest)


def frame_descriptor_set() -> bytes:
    """The serialized ``google.protobuf.FileDescriptorSet`` describing ``clearmon.Frame``.

    Equivalent to this ``.proto`` file (``clearmon/frame.proto``)::

        syntax = "proto3";
        package clearmon;
        message Frame {
          string machine = 1;        string sensor = 2;
          fixed64 seq = 3;           sfixed64 start_ns = 4;     // ns since the epoch
          double sample_rate_hz = 5; fixed32 n_samples = 6;     fixed32 n_channels = 7;
          double rpm = 8;            // NaN when absent
          bool end_of_record = 9;    sfixed32 record_index = 10; // -1 when absent
          string unit = 11;
          repeated float samples = 12;  // n_samples x n_channels, interleaved, packed
          bytes frame_head = 13;     bytes frame_tail = 14;     // frame = head+samples+tail
          bytes frame_raw = 15;      // the whole frame, only when it does not split so
        }

    Returns
    -------
    bytes
        The schema data of the frame channels (schema encoding ``protobuf``).
    """
    fields = b""
    for name, number, ftype, repeated in FRAME_FIELDS:
        fd = (
            _len_field(1, name.encode())
            + _varint_field(3, number)
            + _varint_field(4, _LABEL_REPEATED if repeated else _LABEL_OPTIONAL)
            + _varint_field(5, ftype)
        )
        if repeated:
            fd += _len_field(8, _varint_field(2, 1))  # FieldOptions.packed = true
        fd += _len_field(10, _json_name(name).encode())
        fields += _len_field(2, fd)
    message = _len_field(1, b"Frame") + fields
    file_proto = (
        _len_field(1, b"clearmon/frame.proto")
        + _len_field(2, b"clearmon")
        + _len_field(4, message)
        + _len_field(12, b"proto3")
    )
    return _len_field(1, file_proto)


# seq, start_ns, sample_rate_hz, n_samples, n_channels, rpm, end_of_record, record_index,
# each preceded by its one-byte key (field number << 3 | wire type)
_FIXED = struct.Struct("<BQBqBdBIBIBdBBBi")
_FIXED_KEYS = (
    (_r.F_SEQ << 3) | 1,
    (_r.F_START_NS << 3) | 1,
    (_r.F_SAMPLE_RATE << 3) | 1,
    (_r.F_N_SAMPLES << 3) | 5,
    (_r.F_N_CHANNELS << 3) | 5,
    (_r.F_RPM << 3) | 1,
    (_r.F_END_OF_RECORD << 3) | 0,
    (_r.F_RECORD_INDEX << 3) | 5,
)
_K_SAMPLES = _key(_r.F_SAMPLES, 2)
_K_HEAD = _key(_r.F_FRAME_HEAD, 2)
_K_RAW = _key(_r.F_FRAME_RAW, 2)
_NAN = float("nan")


def _frame_flags(frame: Any) -> tuple[bool, int | None]:
    eor = getattr(frame, "end_of_record", None)
    ridx = getattr(frame, "record_index", None)
    if eor is None:
        eor = bool(int(getattr(frame, "flags", 0) or 0) & 0x0001)
    return bool(eor), (None if ridx is None else int(ridx))


_ID_CACHE: dict[tuple[str, str, str], bytes] = {}


def _ids_prefix(machine: str, sensor: str, unit: str) -> bytes:
    key = (machine, sensor, unit)
    out = _ID_CACHE.get(key)
    if out is None:
        out = _len_field(_r.F_MACHINE, machine.encode("ascii")) + _len_field(
            _r.F_SENSOR, sensor.encode("ascii")
        )
        if unit:
            out += _len_field(_r.F_UNIT, unit.encode("ascii"))
        if len(_ID_CACHE) < 4096:
            _ID_CACHE[key] = out
    return out


def encode_frame_message(raw: bytes, frame: Any) -> bytes:
    """Encode a frame as a ``clearmon.Frame`` protobuf message.

    Parameters
    ----------
    raw : bytes
        The frame as received (the :mod:`schemas.frames` wire format).
    frame : schemas.frames.Frame or similar
        The decoded frame: ``machine``, ``sensor``, ``seq``, ``start_ns``,
        ``sample_rate_hz``, ``samples`` ((n,) or (n, channels)), ``rpm``, ``unit``,
        ``end_of_record``, ``record_index`` (or ``flags``).

    Returns
    -------
    bytes
        The message. When ``raw`` ends with the samples (as the wire format does), the
        header bytes go to ``frame_head`` and the samples are stored once; otherwise the whole
        frame goes to ``frame_raw`` too.
    """
    samples = np.asarray(frame.samples)
    if samples.ndim == 1:
        samples = samples[:, None]
    n, ch = samples.shape
    raw = bytes(raw)
    # copying 10 kB and comparing is cheaper than proving the samples are a view of raw
    sb = np.ascontiguousarray(samples, dtype="<f4").tobytes()
    rpm = getattr(frame, "rpm", None)
    eor, ridx = _frame_flags(frame)
    k = _FIXED_KEYS
    parts = [
        _ids_prefix(str(frame.machine), str(frame.sensor), str(getattr(frame, "unit", "") or "")),
        _FIXED.pack(
            k[0], int(frame.seq), k[1], int(frame.start_ns), k[2], float(frame.sample_rate_hz),
            k[3], n, k[4], ch, k[5], _NAN if rpm is None else float(rpm),
            k[6], int(eor), k[7], -1 if ridx is None else ridx,
        ),
    ]  # fmt: skip
    if sb:
        parts += (_K_SAMPLES, _varint(len(sb)), sb)
    if sb and raw.endswith(sb):
        head = raw[: len(raw) - len(sb)]
        if head:
            parts += (_K_HEAD, _varint(len(head)), head)
    else:
        parts += (_K_RAW, _varint(len(raw)), raw)
    return b"".join(parts)


# ---- JSON schema of the records -------------------------------------------------------------
def _inline_refs(node: Any, defs: dict[str, Any]) -> Any:
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str) and ref.startswith("#/$defs/"):
            target = dict(defs[ref.removeprefix("#/$defs/")])
            target.update({k: v for k, v in node.items() if k != "$ref"})
            return _inline_refs(target, defs)
        return {k: _inline_refs(v, defs) for k, v in node.items() if k != "$defs"}
    if isinstance(node, list):
        return [_inline_refs(v, defs) for v in node]
    return node


def record_json_schema() -> bytes:
    """The JSON Schema of indicator records, with every ``$ref`` inlined.

    Returns
    -------
    bytes
        UTF-8 JSON (schema encoding ``jsonschema``): what Foxglove reads to plot the indicators.
    """
    schema = IndicatorRecord.model_json_schema()
    inlined = _inline_refs(schema, schema.get("$defs", {}))
    return json.dumps(inlined, sort_keys=True).encode()


# ---- the logger -----------------------------------------------------------------------------
def _utc_stamp(t_ns: int) -> str:
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(t_ns / 1e9))


class McapLogger:
    """Writes a monitor's frames and indicator records to rotated MCAP files.

    Parameters
    ----------
    log_dir : path-like
        Root log directory; files go to ``<log_dir>/<machine>/``.
    machine : MachineConfig
        The machine, written as TOML metadata in every file.
    params : dict
        Algorithm parameters (JSON-serialisable values), written as metadata.
    rotate_bytes : int
        Start a new file when the current one reaches this size (bytes).
    rotate_s : float
        Start a new file when the current one is this old (s).
    flush_s : float
        Longest time data stays in memory (s): :meth:`maybe_flush` closes the chunk and
        flushes the file at most this often. Bounds what a crash loses.
    monitor_id : str
        Id of the monitor, written in the metadata.
    chunk_size : int
        Chunk size (bytes of uncompressed records) before a chunk is closed anyway.
    retry_s : float
        After a storage error, how often a new file is tried (s).
    fsync : bool
        fsync the file at every flush (protects against power loss, not only crashes).
    compression : str
        Chunk compression: ``"zstd"`` (default) or ``"none"`` (noisy float32 samples shrink
        by only ~8 % while zstd costs ~40 % of the write time; see ``docs/storage.md``).
    recover : bool
        At construction, rewrite this machine's files that were not closed properly
        (:func:`recover_dir`); failures are logged, never raised.
    opener : callable, optional
        ``opener(path) -> binary file`` used instead of ``open(path, "xb")`` (tests inject
        write faults through it).
    extra_metadata : callable, optional
        Called at every file start; the metadata records it returns are written after the
        machine's (the monitor's health state: a file can be audited or resumed alone).

    Attributes
    ----------
    ok : bool
        False while storage is failing.
    error : str or None
        The last storage error, while ``ok`` is False.
    path : Path or None
        The file being written.
    messages_written, messages_dropped, files_opened : int
        Counters.

    Notes
    -----
    Not thread-safe: call it from one thread (the monitor's worker).
    """

    def __init__(
        self,
        log_dir: str | os.PathLike[str],
        machine: MachineConfig,
        params: dict[str, Any],
        rotate_bytes: int = 256 * MiB,
        rotate_s: float = 3600.0,
        flush_s: float = 5.0,
        monitor_id: str = "",
        *,
        chunk_size: int = DEFAULT_CHUNK_BYTES,
        retry_s: float = 5.0,
        fsync: bool = True,
        compression: str = "zstd",
        recover: bool = True,
        opener: Callable[[Path], IO[bytes]] | None = None,
        extra_metadata: Callable[[], dict[str, dict[str, str]]] | None = None,
    ) -> None:
        if rotate_bytes <= 0 or rotate_s <= 0 or flush_s < 0 or chunk_size <= 0:
            raise ValueError("rotate_bytes, rotate_s and chunk_size must be > 0, flush_s >= 0")
        if compression not in _COMPRESSION:
            raise ValueError(
                f"compression must be one of {sorted(_COMPRESSION)}, got {compression!r}"
            )
        self.compression = compression
        self.log_dir = Path(log_dir)
        self.machine = machine
        self.machine_dir = self.log_dir / machine.machine
        self.params = dict(params)
        self.rotate_bytes = int(rotate_bytes)
        self.rotate_s = float(rotate_s)
        self.flush_s = float(flush_s)
        self.monitor_id = monitor_id
        self.chunk_size = int(chunk_size)
        self.retry_s = float(retry_s)
        self.fsync = fsync
        self._opener = opener
        self._extra_metadata = extra_metadata
        self.session_ns = time.time_ns()
        self._machine_toml = machine_to_toml(machine)
        self._frame_schema = frame_descriptor_set()
        self._record_schema = record_json_schema()
        self.ok = True
        self.error: str | None = None
        self.path: Path | None = None
        self.files: list[Path] = []
        self.messages_written = 0
        self.messages_dropped = 0
        self.files_opened = 0
        self._file: IO[bytes] | None = None
        self._writer: McapWriter | None = None
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self._opened_mono = 0.0
        self._last_flush_mono = 0.0
        self._retry_at = 0.0
        self._closed = False
        self._n = 0
        if recover:
            try:
                recover_dir(self.log_dir, machine.machine)
            except Exception as exc:  # never let recovery stop the monitor
                logger.error("recovery of %s failed: %s", self.machine_dir, exc)
        self._ensure_open()

    # ---- public API -------------------------------------------------------------------------
    def write_frame(self, raw: bytes, frame: Any, receive_ns: int | None = None) -> bool:
        """Log one raw frame on ``/<sensor>/frames``.

        Parameters
        ----------
        raw : bytes
            The frame as received.
        frame : schemas.frames.Frame
            The decoded frame.
        receive_ns : int, optional
            When it was received (ns since the epoch; default now): the publish time.

        Returns
        -------
        bool
            True if it was written (buffered), False if dropped (storage failing).
        """
        try:
            data = encode_frame_message(raw, frame)
        except Exception as exc:
            logger.error("cannot encode frame %s/%s: %s", frame.sensor, frame.seq, exc)
            self.messages_dropped += 1
            return False
        topic = f"/{frame.sensor}/frames"
        return self._write(
            topic,
            FRAME_MESSAGE_NAME,
            SchemaEncoding.Protobuf,
            MessageEncoding.Protobuf,
            {"machine": str(frame.machine), "sensor": str(frame.sensor)},
            int(frame.start_ns),
            data,
            receive_ns,
            int(frame.seq),
        )

    def write_record(self, rec: IndicatorRecord, receive_ns: int | None = None) -> bool:
        """Log one indicator record on ``/<bearing>/indicators``.

        Parameters
        ----------
        rec : IndicatorRecord
            The record; its log time is the window end.
        receive_ns : int, optional
            Publish time (ns since the epoch; default now).

        Returns
        -------
        bool
            True if it was written (buffered), False if dropped.
        """
        data = rec.model_dump_json().encode()
        log_time = rec.window_start_ns + round(rec.window_s * 1e9)
        return self._write(
            f"/{rec.bearing}/indicators",
            RECORD_SCHEMA_NAME,
            SchemaEncoding.JSONSchema,
            MessageEncoding.JSON,
            {"machine": rec.machine, "bearing": rec.bearing},
            log_time,
            data,
            receive_ns,
            None,
        )

    def maybe_flush(self) -> None:
        """Close the chunk and flush the file if ``flush_s`` has passed since the last flush.

        Also rotates a file that is too old, and retries opening a file after an error.
        Cheap when there is nothing to do; call it often.
        """
        now = time.monotonic()
        if self._writer is None:
            self._ensure_open(now)
            return
        if now - self._opened_mono >= self.rotate_s:
            self._rotate()
        elif now - self._last_flush_mono >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        """Close the current chunk and flush (and fsync) the file now."""
        if self._writer is None or self._file is None:
            return
        try:
            self._writer.flush()
            if self.fsync:
                os.fsync(self._file.fileno())
        except Exception as exc:
            self._fail(exc)
        finally:
            self._last_flush_mono = time.monotonic()

    def close(self) -> None:
        """Finish the current file (summary, indexes, footer). Idempotent; never raises."""
        self._closed = True
        self._finish()

    def __enter__(self) -> McapLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def stats(self) -> dict[str, Any]:
        """Counters and state, for the monitor's status."""
        return {
            "ok": self.ok,
            "error": self.error,
            "path": str(self.path) if self.path else None,
            "messages_written": self.messages_written,
            "messages_dropped": self.messages_dropped,
            "files_opened": self.files_opened,
        }

    # ---- internals ----------------------------------------------------------------------------
    def _write(
        self,
        topic: str,
        schema_name: str,
        schema_encoding: str,
        message_encoding: str,
        channel_meta: dict[str, str],
        log_time: int,
        data: bytes,
        receive_ns: int | None,
        sequence: int | None,
    ) -> bool:
        if self._writer is None and not self._ensure_open():
            self.messages_dropped += 1
            return False
        writer = self._writer
        assert writer is not None
        try:
            cid = self._channels.get(topic)
            if cid is None:
                sid = self._schemas.get(schema_name)
                if sid is None:
                    sdata = (
                        self._frame_schema
                        if schema_encoding == SchemaEncoding.Protobuf
                        else self._record_schema
                    )
                    sid = writer.register_schema(schema_name, schema_encoding, sdata)
                    self._schemas[schema_name] = sid
                cid = writer.register_channel(topic, message_encoding, sid, channel_meta)
                self._channels[topic] = cid
            if sequence is None:
                sequence = self._seq.get(cid, 0)
                self._seq[cid] = sequence + 1
            writer.add_message(
                channel_id=cid,
                log_time=max(0, int(log_time)),
                data=data,
                publish_time=time.time_ns() if receive_ns is None else int(receive_ns),
                sequence=sequence & 0xFFFFFFFF,
            )
        except Exception as exc:
            self._fail(exc)
            self.messages_dropped += 1
            return False
        self.messages_written += 1
        self._after_write()
        return True

    def _after_write(self) -> None:
        now = time.monotonic()
        size = self._writer.bytes_written if self._writer is not None else 0
        if size >= self.rotate_bytes or now - self._opened_mono >= self.rotate_s:
            self._rotate()
        elif now - self._last_flush_mono >= self.flush_s:
            self.flush()

    def _rotate(self) -> None:
        self._finish()
        self._ensure_open(force=True)

    def _new_path(self, now_ns: int) -> Path:
        stamp = _utc_stamp(now_ns)
        while True:
            p = self.machine_dir / f"{self.machine.machine}-{stamp}-{self._n}.mcap"
            self._n += 1
            if not p.exists():
                return p

    def _ensure_open(self, now: float | None = None, force: bool = False) -> bool:
        if self._writer is not None:
            return True
        if self._closed:
            return False
        now = time.monotonic() if now is None else now
        if not force and now < self._retry_at:
            return False
        path: Path | None = None
        try:
            self.machine_dir.mkdir(parents=True, exist_ok=True)
            path = self._new_path(time.time_ns())
            fh = self._opener(path) if self._opener is not None else open(path, "xb")
            self._file = fh
            self.path = path
            writer = McapWriter(
                fh, chunk_size=self.chunk_size, compression=_COMPRESSION[self.compression]
            )
            writer.start(profile="", library=f"clearmon/{_software_version()}")
            for name, meta in self._metadata().items():
                writer.add_metadata(name, meta)
            fh.flush()
            self._writer = writer
        except Exception as exc:
            self._fail(exc, path)
            if path is not None and self._opener is None:
                # a file that failed while being opened holds no message: do not leave one
                # behind per retry while the disk is full
                try:
                    path.unlink(missing_ok=True)
                except OSError:
                    pass
            return False
        self._channels.clear()
        self._schemas.clear()
        self._seq.clear()
        self._opened_mono = self._last_flush_mono = time.monotonic()
        self.files.append(path)
        self.files_opened += 1
        if not self.ok:
            logger.warning("storage resumed: writing %s", path)
        else:
            logger.info("writing %s", path)
        self.ok, self.error = True, None
        return True

    def write_event(self, name: str, data: dict[str, str]) -> bool:
        """Log an event as a metadata record, then start a new file.

        The new file starts with the state after the event (``extra_metadata``), so each
        file stays self-contained (a health reset: who, why, when).
        """
        if not self._ensure_open():
            self.messages_dropped += 1
            return False
        try:
            self.flush()
            assert self._writer is not None
            self._writer.add_metadata(name, data)
        except Exception as exc:
            self._fail(exc, self.path)
            return False
        self._rotate()
        return True

    def _metadata(self) -> dict[str, dict[str, str]]:
        extra = self._extra_metadata() if self._extra_metadata is not None else {}
        return {**self._base_metadata(), **extra}

    def _base_metadata(self) -> dict[str, dict[str, str]]:
        return {
            META_MACHINE: {"machine": self.machine.machine, "toml": self._machine_toml},
            META_SOFTWARE: {
                "clearmon": _software_version(),
                "mcap": str(getattr(mcap, "__version__", "")),
                "numpy": np.__version__,
                "python": platform.python_version(),
                "monitor": self.monitor_id,
                "session_ns": str(self.session_ns),
                "file_index": str(self.files_opened),
            },
            META_PARAMETERS: {
                k: json.dumps(v, sort_keys=True, default=str) for k, v in self.params.items()
            },
        }

    def _finish(self) -> None:
        writer, fh = self._writer, self._file
        self._writer, self._file = None, None
        if writer is None or fh is None:
            return
        try:
            writer.finish()
            fh.flush()
            if self.fsync:
                os.fsync(fh.fileno())
            fh.close()
        except Exception as exc:
            self._fail(exc, fh=fh)

    def _fail(
        self, exc: BaseException, path: Path | None = None, fh: IO[bytes] | None = None
    ) -> None:
        where = path or self.path
        msg = f"{where}: {type(exc).__name__}: {exc}"
        if self.ok or msg != self.error:
            logger.error("storage error, dropping messages until it clears: %s", msg)
        self.ok, self.error = False, msg
        handle = fh or self._file
        self._writer, self._file = None, None
        if handle is not None:
            try:
                handle.close()
            except Exception:  # the buffer cannot be written either: the fd is closed anyway
                pass
        self._retry_at = time.monotonic() + self.retry_s


# ---- recovery -------------------------------------------------------------------------------
def recover_file(path: str | os.PathLike[str], keep_original: bool = False) -> Path:
    """Rewrite a file cut short (crash, full disk) into a complete, indexed MCAP file.

    Everything up to the last complete chunk is kept: metadata, schemas, channels and
    messages in their original order and times, plus a ``clearmon.recovery`` metadata record.
    The new file is written next to the old one (``<name>.recovering``), fsynced, and then
    atomically renamed over it, so a crash during recovery leaves the original intact.

    Parameters
    ----------
    path : path-like
        The file.
    keep_original : bool
        Keep the original as ``<name>.corrupt`` instead of replacing it.

    Returns
    -------
    Path
        ``path`` (now complete); or ``<name>.corrupt`` when nothing could be read (no MCAP
        header), in which case the file was renamed so it is not tried again.

    Raises
    ------
    OSError
        If the rewrite cannot be written (e.g. disk full); the original is left in place.
    """
    src = Path(path)
    tmp = src.with_name(src.name + RECOVERING_SUFFIX)
    res = ScanResult(src)
    try:
        items = scan_file(src, res, raw_records=True)
        with open(tmp, "wb") as fh:
            writer = McapWriter(fh)
            writer.start(profile="", library=f"clearmon/{_software_version()} (recovered)")
            schema_ids: dict[int, int] = {}
            channel_ids: dict[int, int] = {}
            for item in items:
                if isinstance(item, Metadata):
                    writer.add_metadata(item.name, dict(item.metadata))
                elif isinstance(item, Schema):
                    schema_ids[item.id] = writer.register_schema(
                        item.name, item.encoding, item.data
                    )
                elif isinstance(item, Channel):
                    channel_ids[item.id] = writer.register_channel(
                        item.topic,
                        item.message_encoding,
                        schema_ids.get(item.schema_id, 0),
                        dict(item.metadata),
                    )
                else:
                    ch, msg = item
                    writer.add_message(
                        channel_ids[ch.id], msg.log_time, msg.data, msg.publish_time, msg.sequence
                    )
            writer.add_metadata(
                META_RECOVERY,
                {
                    "recovered_ns": str(time.time_ns()),
                    "original_bytes": str(src.stat().st_size),
                    "messages": str(res.messages),
                    "stopped_at": res.error or "",
                },
            )
            writer.finish()
            fh.flush()
            os.fsync(fh.fileno())
    except LogReadError as exc:
        tmp.unlink(missing_ok=True)
        dest = src.with_name(src.name + CORRUPT_SUFFIX)
        os.replace(src, dest)
        logger.warning("%s is not readable (%s): renamed to %s", src, exc, dest.name)
        return dest
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if keep_original:
        os.replace(src, src.with_name(src.name + CORRUPT_SUFFIX))
    os.replace(tmp, src)
    _fsync_dir(src.parent)
    logger.warning(
        "recovered %s: %d messages kept (%s)", src, res.messages, res.error or "complete"
    )
    return src


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def recover_dir(log_dir: str | os.PathLike[str], machine_id: str) -> list[Path]:
    """Recover every file of a machine that was not closed properly.

    Call it at start-up, before a new logger opens its file (:class:`McapLogger` does by
    default). Left-over ``.recovering`` files of an interrupted recovery are removed.

    Parameters
    ----------
    log_dir : path-like
        Root log directory.
    machine_id : str
        The machine.

    Returns
    -------
    list of Path
        The files recovered (or renamed ``.corrupt``).
    """
    mdir = Path(log_dir) / machine_id
    if not mdir.is_dir():
        return []
    for stale in mdir.glob("*.mcap" + RECOVERING_SUFFIX):
        stale.unlink(missing_ok=True)
    done: list[Path] = []
    for path in sorted(mdir.glob("*.mcap")):
        if is_clean(path):
            continue
        try:
            done.append(recover_file(path))
        except OSError as exc:
            logger.error("cannot recover %s now (%s); it stays readable as it is", path, exc)
    return done


def read_log_config(
    path: str | os.PathLike[str], metadata: dict[str, dict[str, str]] | None = None
) -> tuple[MachineConfig, dict[str, Any]]:
    """The machine configuration and algorithm parameters a file was written with.

    Parameters
    ----------
    path : path-like
        An MCAP file written by :class:`McapLogger`.
    metadata : dict, optional
        Its metadata if already read (:func:`read_metadata`).

    Returns
    -------
    (MachineConfig, dict)
        The machine (from the ``clearmon.machine`` TOML) and the parameters (JSON-decoded).

    Raises
    ------
    LogReadError
        If the file has no machine metadata.
    schemas.errors.ConfigError
        If the stored TOML is not a valid machine.
    """
    import tomllib

    from schemas.machine import machine_from_dict

    meta = read_metadata(path) if metadata is None else metadata
    if META_MACHINE not in meta or "toml" not in meta[META_MACHINE]:
        raise LogReadError(f"{path}: no {META_MACHINE} metadata")
    cfg = machine_from_dict(tomllib.loads(meta[META_MACHINE]["toml"]), source=f"{path} metadata")
    params: dict[str, Any] = {}
    for k, v in meta.get(META_PARAMETERS, {}).items():
        try:
            params[k] = json.loads(v)
        except json.JSONDecodeError:
            params[k] = v
    return cfg, params
