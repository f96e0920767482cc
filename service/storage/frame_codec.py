"""The frame channel's codec: the ``clearmon.Frame`` protobuf message, by hand.

The field table, the schema (a ``FileDescriptorSet``), the encoder and the decoder live
together so that a field number is written once. Protobuf wire format:
https://protobuf.dev/programming-guides/encoding/ (no ``protobuf`` dependency at run time;
``tests/test_mcap_log.py`` checks the descriptor with ``google.protobuf``).

The frame as received is rebuilt byte for byte as ``frame_head + samples``: the wire format of
:mod:`schemas.frames` ends with its float32 samples, which are stored once, as a packed
``repeated float``; a frame that does not split that way is kept whole in ``frame_raw``.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

from service.storage.errors import FrameMessageError

# ---- the field table ----------------------------------------------------------------------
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
#: Reserved: an earlier schema declared ``bytes frame_tail = 14``, which was never written.
F_RESERVED = 14
F_FRAME_RAW = 15

_TYPE_DOUBLE, _TYPE_FLOAT, _TYPE_FIXED64, _TYPE_FIXED32, _TYPE_BOOL = 1, 2, 6, 7, 8
_TYPE_STRING, _TYPE_BYTES, _TYPE_SFIXED32, _TYPE_SFIXED64 = 9, 12, 15, 16
_LABEL_OPTIONAL, _LABEL_REPEATED = 1, 3

#: The fields of ``clearmon.Frame``: (name, number, descriptor type, repeated). Numbers are
#: fixed-width (one ``struct.pack`` per frame, no varint loop in Python).
FRAME_FIELDS: tuple[tuple[str, int, int, bool], ...] = (
    ("machine", F_MACHINE, _TYPE_STRING, False),
    ("sensor", F_SENSOR, _TYPE_STRING, False),
    ("seq", F_SEQ, _TYPE_FIXED64, False),
    ("start_ns", F_START_NS, _TYPE_SFIXED64, False),
    ("sample_rate_hz", F_SAMPLE_RATE, _TYPE_DOUBLE, False),
    ("n_samples", F_N_SAMPLES, _TYPE_FIXED32, False),
    ("n_channels", F_N_CHANNELS, _TYPE_FIXED32, False),
    ("rpm", F_RPM, _TYPE_DOUBLE, False),
    ("end_of_record", F_END_OF_RECORD, _TYPE_BOOL, False),
    ("record_index", F_RECORD_INDEX, _TYPE_SFIXED32, False),
    ("unit", F_UNIT, _TYPE_STRING, False),
    ("samples", F_SAMPLES, _TYPE_FLOAT, True),
    ("frame_head", F_FRAME_HEAD, _TYPE_BYTES, False),
    ("frame_raw", F_FRAME_RAW, _TYPE_BYTES, False),
)


# ---- wire format primitives -----------------------------------------------------------------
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


# ---- the schema -----------------------------------------------------------------------------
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
          bytes frame_head = 13;     // frame = frame_head + samples
          reserved 14;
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
    # DescriptorProto.reserved_range (9): start (1) inclusive, end (2) exclusive
    reserved = _len_field(9, _varint_field(1, F_RESERVED) + _varint_field(2, F_RESERVED + 1))
    message = _len_field(1, b"Frame") + fields + reserved
    file_proto = (
        _len_field(1, b"clearmon/frame.proto")
        + _len_field(2, b"clearmon")
        + _len_field(4, message)
        + _len_field(12, b"proto3")
    )
    return _len_field(1, file_proto)


# ---- the encoder ----------------------------------------------------------------------------
# seq, start_ns, sample_rate_hz, n_samples, n_channels, rpm, end_of_record, record_index,
# each preceded by its one-byte key (field number << 3 | wire type)
_FIXED = struct.Struct("<BQBqBdBIBIBdBBBi")
_FIXED_KEYS = (
    (F_SEQ << 3) | 1,
    (F_START_NS << 3) | 1,
    (F_SAMPLE_RATE << 3) | 1,
    (F_N_SAMPLES << 3) | 5,
    (F_N_CHANNELS << 3) | 5,
    (F_RPM << 3) | 1,
    (F_END_OF_RECORD << 3) | 0,
    (F_RECORD_INDEX << 3) | 5,
)
_K_SAMPLES = _key(F_SAMPLES, 2)
_K_HEAD = _key(F_FRAME_HEAD, 2)
_K_RAW = _key(F_FRAME_RAW, 2)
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
        out = _len_field(F_MACHINE, machine.encode("ascii")) + _len_field(
            F_SENSOR, sensor.encode("ascii")
        )
        if unit:
            out += _len_field(F_UNIT, unit.encode("ascii"))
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


# ---- the decoder ----------------------------------------------------------------------------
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
            raise FrameMessageError("truncated varint")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, pos
        shift += 7
        if shift > 63:
            raise FrameMessageError("varint longer than 10 bytes")


def _signed64(v: int) -> int:
    return v - (1 << 64) if v >= 1 << 63 else v


def _fields(data: bytes) -> dict[int, int | bytes]:
    """Every field of a message by number (the last occurrence wins, as in protobuf)."""
    fields: dict[int, int | bytes] = {}
    pos = 0
    n = len(data)
    while pos < n:
        key, pos = _read_varint(data, pos)
        num, wt = key >> 3, key & 7
        if wt == 0:
            fields[num], pos = _read_varint(data, pos)
            continue
        if wt == 2:
            ln, pos = _read_varint(data, pos)
        elif wt in (1, 5):
            ln = 8 if wt == 1 else 4
        else:
            raise FrameMessageError(f"field {num}: unsupported wire type {wt}")
        if pos + ln > n:
            raise FrameMessageError(f"field {num}: {ln} bytes run past the message")
        fields[num] = data[pos : pos + ln]
        pos += ln
    return fields


def decode_frame_message(data: bytes, publish_time_ns: int = 0) -> LoggedFrame:
    """Decode a ``clearmon.Frame`` protobuf message (:func:`encode_frame_message`).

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
    FrameMessageError
        If the message is malformed or its sample count disagrees with its shape (a
        ``ValueError``).
    """
    fields = _fields(data)

    def num(field_no: int, fmt: str, default: Any) -> Any:
        v = fields.get(field_no)
        if v is None:
            return default
        if isinstance(v, int):  # a varint encoding of the same field
            return _signed64(v) if fmt in ("<q", "<i") else v
        if len(v) != struct.calcsize(fmt):
            raise FrameMessageError(f"field {field_no}: {len(v)} bytes for {fmt}")
        return struct.unpack(fmt, v)[0]

    def blob(field_no: int) -> bytes:
        v = fields.get(field_no, b"")
        if isinstance(v, int):
            raise FrameMessageError(f"field {field_no}: a varint where bytes are expected")
        return bytes(v)

    def text(field_no: int) -> str:
        try:
            return blob(field_no).decode("ascii")
        except UnicodeDecodeError as exc:
            raise FrameMessageError(f"field {field_no}: not ASCII ({exc})") from None

    n_samples = int(num(F_N_SAMPLES, "<I", 0))
    n_channels = int(num(F_N_CHANNELS, "<I", 1))
    sample_bytes = blob(F_SAMPLES)
    if len(sample_bytes) != 4 * n_samples * n_channels:
        raise FrameMessageError(
            f"{len(sample_bytes)} sample bytes, expected {n_samples} x {n_channels} x 4"
        )
    samples = np.frombuffer(sample_bytes, dtype="<f4").reshape(n_samples, n_channels)
    raw = blob(F_FRAME_RAW) if F_FRAME_RAW in fields else blob(F_FRAME_HEAD) + sample_bytes
    rpm = float(num(F_RPM, "<d", math.nan))
    ridx = int(num(F_RECORD_INDEX, "<i", -1))
    return LoggedFrame(
        machine=text(F_MACHINE),
        sensor=text(F_SENSOR),
        seq=int(num(F_SEQ, "<Q", 0)),
        start_ns=int(num(F_START_NS, "<q", 0)),
        sample_rate_hz=float(num(F_SAMPLE_RATE, "<d", 0.0)),
        samples=samples,
        rpm=None if math.isnan(rpm) else rpm,
        end_of_record=bool(fields.get(F_END_OF_RECORD, 0)),  # a varint
        record_index=None if ridx < 0 else ridx,
        unit=text(F_UNIT),
        raw=raw,
        publish_time_ns=publish_time_ns,
    )
