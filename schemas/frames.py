"""The binary accelerometer frame: what a publisher puts on ``clearmon/<machine>/<sensor>/frames``.

A frame is a fixed 56-byte little-endian header, three short ASCII strings (machine id,
sensor id, unit) and the samples as little-endian float32, ``samples x channels``
interleaved (sample 0 of every channel, then sample 1, ...). It is produced by
:func:`encode_frame` and read back by :func:`decode_frame`, which trusts nothing: every field is
checked and each broken rule raises its own subclass of :class:`FrameError` (itself a
:class:`schemas.errors.SchemaError`; the tree is :mod:`schemas.frame_errors`) carrying a stable
short ``reason`` that monitors use as a counter key.

Layout of version 1 (all integers little-endian)::

    offset  size  type     field            rule (reason when broken)
    ------  ----  -------  ---------------  ----------------------------------------------------
         0     4  bytes    magic            b"CMFR" (bad_magic)
         4     1  u8       version          1 (unsupported_version)
         5     1  u8       dtype            1 = float32 little-endian (unsupported_dtype)
         6     2  u16      flags            bit 0 END_OF_RECORD, bit 1 HAS_RECORD_INDEX;
                                            other bits 0 (bad_flags)
         8     2  u16      header_len       56 + machine_len + sensor_len + unit_len
                                            (bad_header_length)
        10     2  u16      channel_count    1 .. 64 (bad_channel_count)
        12     4  u32      sample_count     1 .. 16 Mi (bad_sample_count)
        16     8  u64      seq              per-sensor sequence number, 0, 1, 2, ...
        24     8  i64      start_ns         first sample, ns since the Unix epoch, >= 0
                                            (bad_timestamp)
        32     8  f64      sample_rate_hz   finite, 0 < fs <= 1 MHz (bad_sample_rate)
        40     8  f64      rpm              shaft speed over the frame; NaN = absent;
                                            else finite, 0 < rpm <= 1e5 (bad_rpm)
        48     4  i32      record_index     index of the dataset record, when flag bit 1 is
                                            set (>= 0), else -1 (bad_record_index)
        52     1  u8       machine_len      1 .. 64
        53     1  u8       sensor_len       1 .. 64
        54     1  u8       unit_len         0 .. 32
        55     1  u8       reserved         0 (bad_header_length)
        56     m  ASCII    machine id       ``[a-z0-9_-]+`` (bad_identifier)
      56+m     s  ASCII    sensor id        ``[A-Za-z0-9_.-]+`` (bad_identifier)
    56+m+s     u  ASCII    unit             printable ASCII, no spaces (bad_unit)
    header_len    float32  samples          sample_count x channel_count x 4 bytes exactly
                                            (payload_size_mismatch); all finite
                                            (non_finite_samples)

Before anything else the whole frame must be at most ``max_bytes`` (default 16 MiB,
``too_large``) and at least as long as its header (``truncated_header``). A frame of 0.1 s of
one 25.6 kHz channel is 10 240 bytes of samples plus ~70 bytes of header.

Examples
--------
>>> import numpy as np
>>> raw = encode_frame("paper-spur", "acc1", seq=7, start_ns=10**18, sample_rate_hz=20480.0,
...                    samples=np.zeros(4, np.float32), unit="m/s^2", rpm=1500.0)
>>> f = decode_frame(raw)
>>> (f.sensor, f.seq, f.samples.shape, f.rpm, f.end_of_record)
('acc1', 7, (4, 1), 1500.0, False)
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass

import numpy as np

from schemas.frame_errors import (
    FRAME_ERRORS as FRAME_ERRORS,  # re-exported: the error tree, for counters
)
from schemas.frame_errors import (
    BadChannelCount,
    BadFlags,
    BadHeaderLength,
    BadIdentifier,
    BadMagic,
    BadRecordIndex,
    BadRpm,
    BadSampleCount,
    BadSampleRate,
    BadTimestamp,
    BadUnit,
    FrameError,
    FrameTooLarge,
    NonFiniteSamples,
    PayloadSizeMismatch,
    TruncatedHeader,
    UnsupportedDtype,
    UnsupportedVersion,
)
from schemas.ids import MACHINE_ID_RULE, PART_ID_RULE, is_machine_id, is_part_id

__all__ = [
    "DTYPE_FLOAT32_LE",
    "FIXED_HEADER_BYTES",
    "FLAG_END_OF_RECORD",
    "FLAG_HAS_RECORD_INDEX",
    "MAGIC",
    "MAX_CHANNELS",
    "MAX_FRAME_BYTES",
    "MAX_ID_LEN",
    "MAX_RPM",
    "MAX_SAMPLES",
    "MAX_SAMPLE_RATE_HZ",
    "MAX_UNIT_LEN",
    "VERSION",
    "Frame",
    "decode_frame",
    "encode_frame",
]

MAGIC = b"CMFR"
VERSION = 1
#: dtype codes; version 1 knows only little-endian float32.
DTYPE_FLOAT32_LE = 1
#: Flag bits.
FLAG_END_OF_RECORD = 0x0001
FLAG_HAS_RECORD_INDEX = 0x0002
_KNOWN_FLAGS = FLAG_END_OF_RECORD | FLAG_HAS_RECORD_INDEX

#: Default largest frame accepted by :func:`decode_frame` (bytes).
MAX_FRAME_BYTES = 16 * 1024 * 1024
MAX_SAMPLE_RATE_HZ = 1.0e6
MAX_RPM = 1.0e5
MAX_CHANNELS = 64
MAX_SAMPLES = 16 * 1024 * 1024
MAX_ID_LEN = 64
MAX_UNIT_LEN = 32

_HEADER = struct.Struct("<4sBBHHHIQqddiBBBB")
_F4 = np.dtype("<f4")
_ADD_REDUCE = np.add.reduce
_NEW = object.__new__
#: Valid (machine, sensor, unit) per (id lengths, header id bytes): a steady stream
#: decodes and checks its ids once.
_ID_CACHE: dict[tuple[int, int, bytes], tuple[str, str, str]] = {}
_ID_CACHE_MAX = 4096
#: Size of the fixed part of the header (bytes).
FIXED_HEADER_BYTES = _HEADER.size
assert FIXED_HEADER_BYTES == 56

_UNIT_RE = re.compile(r"[!-~]{0,32}")  # printable ASCII without space


# ---- the frame ----------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Frame:
    """A decoded, validated frame.

    Attributes
    ----------
    machine, sensor : str
        Machine and sensor ids.
    seq : int
        Per-sensor sequence number.
    start_ns : int
        Time of the first sample (ns since the Unix epoch).
    sample_rate_hz : float
        Sample rate (Hz).
    samples : numpy.ndarray
        ``(n, channels)`` float32 (read-only when decoded from bytes).
    unit : str
        Unit of the samples (``"g"``, ``"m/s^2"``...).
    rpm : float or None
        Shaft speed measured over the frame (rpm), or None.
    end_of_record : bool
        The last frame of a record (snapshot datasets, end of a replayed run).
    record_index : int or None
        Index of the dataset record the frame belongs to, when known.
    version : int
        Wire format version it was decoded from.
    """

    machine: str
    sensor: str
    seq: int
    start_ns: int
    sample_rate_hz: float
    samples: np.ndarray
    unit: str = ""
    rpm: float | None = None
    end_of_record: bool = False
    record_index: int | None = None
    version: int = VERSION

    @property
    def n_samples(self) -> int:
        """Number of samples per channel."""
        return int(self.samples.shape[0])

    @property
    def n_channels(self) -> int:
        """Number of channels."""
        return int(self.samples.shape[1])

    @property
    def duration_ns(self) -> int:
        """Duration covered by the samples (ns)."""
        return round(self.n_samples / self.sample_rate_hz * 1e9)

    @property
    def end_ns(self) -> int:
        """Time just after the last sample (ns since the epoch)."""
        return self.start_ns + self.duration_ns


# ---- encode / decode ----------------------------------------------------------------------
def _check_ids(machine: str, sensor: str, unit: str) -> None:
    if not is_machine_id(machine):
        raise BadIdentifier(f"machine id {machine[:80]!r} must match {MACHINE_ID_RULE}")
    if not is_part_id(sensor):
        raise BadIdentifier(f"sensor id {sensor[:80]!r} must match {PART_ID_RULE}")
    if not _UNIT_RE.fullmatch(unit):
        raise BadUnit(f"unit {unit[:80]!r} must be at most 32 printable ASCII characters")


def _check_numbers(
    start_ns: int, fs: float, rpm: float, n: int, ch: int, record_index: int, flags: int
) -> None:
    if flags & ~_KNOWN_FLAGS:
        raise BadFlags(f"unknown flag bits 0x{flags & ~_KNOWN_FLAGS:04x}")
    if not (math.isfinite(fs) and 0.0 < fs <= MAX_SAMPLE_RATE_HZ):
        raise BadSampleRate(f"sample rate {fs!r} Hz must be finite, > 0 and <= 1 MHz")
    if not math.isnan(rpm) and not (math.isfinite(rpm) and 0.0 < rpm <= MAX_RPM):
        raise BadRpm(f"rpm {rpm!r} must be NaN (absent) or finite in (0, 1e5]")
    if start_ns < 0:
        raise BadTimestamp(f"start_ns {start_ns} must be >= 0")
    if not 1 <= ch <= MAX_CHANNELS:
        raise BadChannelCount(f"channel count {ch} must be in 1..{MAX_CHANNELS}")
    if not 1 <= n <= MAX_SAMPLES:
        raise BadSampleCount(f"sample count {n} must be in 1..{MAX_SAMPLES}")
    has_index = bool(flags & FLAG_HAS_RECORD_INDEX)
    if has_index and record_index < 0:
        raise BadRecordIndex(f"record index {record_index} must be >= 0")
    if not has_index and record_index != -1:
        raise BadRecordIndex(f"record index {record_index} given without its flag (must be -1)")


def encode_frame(
    machine: str,
    sensor: str,
    seq: int,
    start_ns: int,
    sample_rate_hz: float,
    samples: np.ndarray,
    *,
    unit: str = "",
    rpm: float | None = None,
    end_of_record: bool = False,
    record_index: int | None = None,
) -> bytes:
    """Encode one frame (version 1).

    Parameters
    ----------
    machine, sensor : str
        Machine id (``[a-z0-9_-]+``) and sensor id (``[A-Za-z0-9_.-]+``), at most 64 chars.
    seq : int
        Per-sensor sequence number (>= 0).
    start_ns : int
        Time of the first sample, ns since the Unix epoch (>= 0).
    sample_rate_hz : float
        Sample rate (Hz), in (0, 1e6].
    samples : numpy.ndarray
        ``(n,)`` or ``(n, channels)`` samples, converted to float32; all finite.
    unit : str
        Unit of the samples (printable ASCII, at most 32 characters).
    rpm : float, optional
        Shaft speed over the frame (rpm); None or NaN when not measured.
    end_of_record : bool
        Mark the last frame of a record.
    record_index : int, optional
        Index of the record the frame belongs to.

    Returns
    -------
    bytes
        The frame.

    Raises
    ------
    FrameError
        The same rule-specific subclasses :func:`decode_frame` raises.
    """
    if not 0 <= int(seq) < 2**64:
        raise FrameError(f"seq {seq} must be in 0..2^64-1")
    arr = np.asarray(samples)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise BadChannelCount(f"samples must be 1-D or 2-D, got shape {arr.shape}")
    arr = np.ascontiguousarray(arr, dtype="<f4")
    n, ch = arr.shape
    rpm_v = math.nan if rpm is None else float(rpm)
    flags = (FLAG_END_OF_RECORD if end_of_record else 0) | (
        FLAG_HAS_RECORD_INDEX if record_index is not None else 0
    )
    ridx = -1 if record_index is None else int(record_index)
    if not -(2**31) <= ridx < 2**31:
        raise BadRecordIndex(f"record index {ridx} does not fit in int32")
    _check_ids(machine, sensor, unit)
    _check_numbers(int(start_ns), float(sample_rate_hz), rpm_v, n, ch, ridx, flags)
    if not np.isfinite(arr).all():
        raise NonFiniteSamples("samples contain NaN or infinite values")
    mb, sb, ub = machine.encode("ascii"), sensor.encode("ascii"), unit.encode("ascii")
    header_len = FIXED_HEADER_BYTES + len(mb) + len(sb) + len(ub)
    head = _HEADER.pack(
        MAGIC,
        VERSION,
        DTYPE_FLOAT32_LE,
        flags,
        header_len,
        ch,
        n,
        int(seq),
        int(start_ns),
        float(sample_rate_hz),
        rpm_v,
        ridx,
        len(mb),
        len(sb),
        len(ub),
        0,
    )
    return b"".join((head, mb, sb, ub, arr.tobytes()))


def decode_frame(buf: bytes | bytearray | memoryview, max_bytes: int = MAX_FRAME_BYTES) -> Frame:
    """Decode and validate one frame.

    Parameters
    ----------
    buf : bytes-like
        The frame as received. The returned samples are a read-only view on it when
        ``buf`` is immutable ``bytes``.
    max_bytes : int
        Largest frame accepted (bytes).

    Returns
    -------
    Frame

    Raises
    ------
    FrameError
        A subclass per rule (see the module docstring); ``err.reason`` is a stable short key.
    """
    size = len(buf)
    if size > max_bytes:
        raise FrameTooLarge(f"{size} bytes > limit {max_bytes}")
    if size < FIXED_HEADER_BYTES:
        raise TruncatedHeader(f"{size} bytes < fixed header {FIXED_HEADER_BYTES}")
    (
        magic,
        version,
        dtype,
        flags,
        header_len,
        ch,
        n,
        seq,
        start_ns,
        fs,
        rpm,
        ridx,
        mlen,
        slen,
        ulen,
        reserved,
    ) = _HEADER.unpack_from(buf, 0)
    if magic != MAGIC:
        raise BadMagic(f"magic {bytes(magic)!r} != {MAGIC!r}")
    if version != VERSION:
        raise UnsupportedVersion(f"version {version} (this code reads {VERSION})")
    if dtype != DTYPE_FLOAT32_LE:
        raise UnsupportedDtype(f"dtype code {dtype} (version 1 knows 1 = float32 LE)")
    if reserved != 0 or header_len != FIXED_HEADER_BYTES + mlen + slen + ulen:
        raise BadHeaderLength(
            f"header_len {header_len} != {FIXED_HEADER_BYTES} + {mlen} + {slen} + {ulen}"
            + (f" (reserved byte {reserved})" if reserved else "")
        )
    if mlen > MAX_ID_LEN or slen > MAX_ID_LEN:
        raise BadIdentifier(f"id lengths {mlen}/{slen} exceed {MAX_ID_LEN}")
    if ulen > MAX_UNIT_LEN:
        raise BadUnit(f"unit length {ulen} exceeds {MAX_UNIT_LEN}")
    if size < header_len:
        raise TruncatedHeader(f"{size} bytes < header_len {header_len}")
    id_bytes = bytes(buf[FIXED_HEADER_BYTES:header_len])
    ids = _ID_CACHE.get((mlen, slen, id_bytes))
    if ids is None:
        ids = _decode_ids(id_bytes, mlen, slen)
    machine, sensor, unit = ids
    _check_numbers(start_ns, fs, rpm, n, ch, ridx, flags)
    expected = n * ch * 4
    if size - header_len != expected:
        raise PayloadSizeMismatch(
            f"{size - header_len} sample bytes, expected {n} x {ch} x 4 = {expected}"
        )
    flat = np.frombuffer(buf, dtype=_F4, count=n * ch, offset=header_len)
    # The float64 sum of float32 samples cannot overflow, so it is finite exactly when every
    # sample is; it costs less than an elementwise isfinite.
    if not math.isfinite(_ADD_REDUCE(flat, dtype=np.float64)):
        bad = int(np.count_nonzero(~np.isfinite(flat)))
        raise NonFiniteSamples(f"{bad} of {n * ch} samples are NaN or infinite")
    samples = flat.reshape(n, ch)
    # Every field is validated above: build the frozen frame without its __init__ checks.
    frame = _NEW(Frame)
    frame.__dict__.update(
        machine=machine,
        sensor=sensor,
        seq=seq,
        start_ns=start_ns,
        sample_rate_hz=fs,
        samples=samples,
        unit=unit,
        rpm=None if rpm != rpm else rpm,
        end_of_record=bool(flags & FLAG_END_OF_RECORD),
        record_index=ridx if flags & FLAG_HAS_RECORD_INDEX else None,
        version=version,
    )
    return frame


def _decode_ids(id_bytes: bytes, mlen: int, slen: int) -> tuple[str, str, str]:
    """Decode and check the identifiers of a header; remember the valid ones."""
    try:
        machine = id_bytes[:mlen].decode("ascii")
        sensor = id_bytes[mlen : mlen + slen].decode("ascii")
    except UnicodeDecodeError:
        raise BadIdentifier("machine or sensor id is not ASCII") from None
    try:
        unit = id_bytes[mlen + slen :].decode("ascii")
    except UnicodeDecodeError:
        raise BadUnit("unit is not ASCII") from None
    _check_ids(machine, sensor, unit)
    if len(_ID_CACHE) >= _ID_CACHE_MAX:  # a peer cycling through ids: start again
        _ID_CACHE.clear()
    ids = (machine, sensor, unit)
    _ID_CACHE[(mlen, slen, id_bytes)] = ids
    return ids
