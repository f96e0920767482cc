"""The hand-written MCAP writer clearmon's logger used until the head-to-head benchmark.

Kept as the contender of ``bench_storage``'s writer benchmark and as the second writer of the
differential test (``tests/test_mcap_writer.py``); the logger writes with the ``mcap``
library's writer (``service.storage.writer``), which this one was not 1.5x faster than on the
monitor's logging pattern (``docs/storage.md``).

It writes the records of the MCAP format (version 0: header, schemas, channels, messages in
chunks with their message indexes, metadata, and a summary section with schemas, channels,
statistics, chunk and metadata indexes, summary offsets and the footer) and nothing else: a
message is one packed 31-byte header and its payload appended to the open chunk, and chunks
are compressed by a reused zstd compressor (level 1 by default, 3 as the library).

The interface is the subset of ``mcap.writer.Writer`` the logger needs: :meth:`start`,
:meth:`add_metadata`, :meth:`register_schema`, :meth:`register_channel`,
:meth:`add_message`, :meth:`flush` and :meth:`finish`.

References
----------
MCAP file format specification, version 0 (https://mcap.dev/spec): record opcodes and fields.
"""

from __future__ import annotations

import struct
import zlib
from typing import IO

import zstandard
from mcap.opcode import Opcode

from service.storage.layout import FOOTER_BODY_BYTES, MCAP_MAGIC

#: Compressions this writer knows (MCAP names; "" is uncompressed).
COMPRESSIONS = ("zstd", "")

_OP_MESSAGE = int(Opcode.MESSAGE)  # the hot path: a plain int, not an enum lookup
_MSG_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log_time, publish_time
_MSG_FIXED = 2 + 4 + 8 + 8
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_RECORD = struct.Struct("<BQ")


def _string(s: str) -> bytes:
    b = s.encode("utf-8")
    return _U32.pack(len(b)) + b


def _string_map(d: dict[str, str]) -> bytes:
    body = b"".join(_string(str(k)) + _string(str(v)) for k, v in d.items())
    return _U32.pack(len(body)) + body


def _u16_u64_map(d: dict[int, int]) -> bytes:
    body = b"".join(struct.pack("<HQ", k, v) for k, v in d.items())
    return _U32.pack(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _RECORD.pack(opcode, len(body)) + body


class McapWriter:
    """Write one MCAP file to an open binary stream.

    Parameters
    ----------
    stream : binary file object
        Where the file goes; written sequentially, never sought. Not closed by the writer.
    chunk_size : int
        A chunk is closed once its uncompressed records exceed this many bytes.
    compression : {"zstd", ""}
        Chunk compression ("" for none).
    zstd_level : int
        zstd compression level.

    Raises
    ------
    ValueError
        For an unknown compression or a chunk size < 1.
    """

    def __init__(
        self,
        stream: IO[bytes],
        chunk_size: int = 1024 * 1024,
        compression: str = "zstd",
        zstd_level: int = 1,
    ):
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {COMPRESSIONS}, got {compression!r}")
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1 byte, got {chunk_size}")
        self._stream = stream
        self.chunk_size = int(chunk_size)
        self.compression = compression
        self._zstd = zstandard.ZstdCompressor(level=zstd_level) if compression == "zstd" else None
        self._pos = 0  # bytes written to the stream
        self._schemas: dict[int, bytes] = {}  # id -> Schema record
        self._channels: dict[int, bytes] = {}  # id -> Channel record
        self._metadata_index: list[bytes] = []
        self._chunk_index: list[bytes] = []
        self._channel_counts: dict[int, int] = {}
        self._messages = 0
        self._metadata_count = 0
        self._chunk_count = 0
        self._t_min = 0
        self._t_max = 0
        # the open chunk
        self._parts: list[bytes] = []
        self._chunk_len = 0
        self._chunk_messages = 0
        self._chunk_index_entries: dict[int, list[int]] = {}  # channel -> [t, off, t, off...]
        self._c_min = 0
        self._c_max = 0
        self._started = False
        self._finished = False

    @property
    def bytes_written(self) -> int:
        """Bytes written to the stream so far (the open chunk not included)."""
        return self._pos

    # ---- records ---------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._pos += len(data)

    def start(self, profile: str = "", library: str = "clearmon") -> None:
        """Write the magic and the header record."""
        if self._started:
            raise RuntimeError("start() was already called")
        self._started = True
        self._write(MCAP_MAGIC + _record(Opcode.HEADER, _string(profile) + _string(library)))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a metadata record (outside chunks) and index it."""
        rec = _record(Opcode.METADATA, _string(name) + _string_map(data))
        self._metadata_index.append(
            _record(Opcode.METADATA_INDEX, struct.pack("<QQ", self._pos, len(rec)) + _string(name))
        )
        self._metadata_count += 1
        self._write(rec)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Add a schema; returns its id (1, 2, ...)."""
        sid = len(self._schemas) + 1
        body = _U16.pack(sid) + _string(name) + _string(encoding) + _U32.pack(len(data)) + data
        rec = _record(Opcode.SCHEMA, body)
        self._schemas[sid] = rec
        self._append(rec)
        return sid

    def register_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: dict[str, str] | None = None,
    ) -> int:
        """Add a channel; returns its id (1, 2, ...)."""
        cid = len(self._channels) + 1
        body = (
            struct.pack("<HH", cid, schema_id)
            + _string(topic)
            + _string(message_encoding)
            + _string_map(metadata or {})
        )
        rec = _record(Opcode.CHANNEL, body)
        self._channels[cid] = rec
        self._append(rec)
        return cid

    def _append(self, rec: bytes) -> None:
        self._parts.append(rec)
        self._chunk_len += len(rec)

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        """Append a message to the open chunk (closing the chunk when it is full).

        Parameters
        ----------
        channel_id : int
            A registered channel.
        log_time, publish_time : int
            ns since the epoch.
        data : bytes
            The message.
        sequence : int
            Publisher sequence number (uint32).
        """
        off = self._chunk_len
        self._parts.append(
            _MSG_HEAD.pack(
                _OP_MESSAGE, _MSG_FIXED + len(data), channel_id, sequence, log_time, publish_time
            )
        )
        self._parts.append(data)
        self._chunk_len = off + 31 + len(data)
        entries = self._chunk_index_entries.get(channel_id)
        if entries is None:
            entries = self._chunk_index_entries[channel_id] = []
        entries += (log_time, off)
        if self._chunk_messages == 0:
            self._c_min = self._c_max = log_time
        elif log_time < self._c_min:
            self._c_min = log_time
        elif log_time > self._c_max:
            self._c_max = log_time
        self._chunk_messages += 1
        self._channel_counts[channel_id] = self._channel_counts.get(channel_id, 0) + 1
        if self._chunk_len > self.chunk_size:
            self._end_chunk()

    def _end_chunk(self) -> None:
        """Compress and write the open chunk and its message indexes."""
        if self._chunk_messages == 0:  # schemas/channels alone wait for the next message
            return
        records = b"".join(self._parts)
        crc = zlib.crc32(records)
        payload = records if self._zstd is None else self._zstd.compress(records)
        body = (
            struct.pack("<QQQI", self._c_min, self._c_max, len(records), crc)
            + _string(self.compression)
            + _U64.pack(len(payload))
        )
        chunk_start = self._pos
        head = _RECORD.pack(Opcode.CHUNK, len(body) + len(payload))
        self._write(head + body)
        self._write(payload)
        chunk_length = self._pos - chunk_start
        offsets: dict[int, int] = {}
        index_start = self._pos
        out = []
        pos = self._pos
        for cid, entries in self._chunk_index_entries.items():
            pairs = struct.pack(f"<{len(entries)}Q", *entries)
            rec = _record(Opcode.MESSAGE_INDEX, _U16.pack(cid) + _U32.pack(len(pairs)) + pairs)
            offsets[cid] = pos
            pos += len(rec)
            out.append(rec)
        self._write(b"".join(out))
        self._chunk_index.append(
            _record(
                Opcode.CHUNK_INDEX,
                struct.pack("<QQQQ", self._c_min, self._c_max, chunk_start, chunk_length)
                + _u16_u64_map(offsets)
                + _U64.pack(self._pos - index_start)
                + _string(self.compression)
                + struct.pack("<QQ", len(payload), len(records)),
            )
        )
        if self._messages == 0:
            self._t_min, self._t_max = self._c_min, self._c_max
        else:
            self._t_min = min(self._t_min, self._c_min)
            self._t_max = max(self._t_max, self._c_max)
        self._messages += self._chunk_messages
        self._chunk_count += 1
        self._parts = []
        self._chunk_len = 0
        self._chunk_messages = 0
        self._chunk_index_entries = {}

    def flush(self) -> None:
        """Close the open chunk (if it holds a message) and flush the stream (no fsync)."""
        self._end_chunk()
        self._stream.flush()

    def finish(self) -> None:
        """Close the open chunk and write the data end, the summary and the footer.

        The stream is flushed, not closed. Idempotent.
        """
        if self._finished:
            return
        self._finished = True
        self._end_chunk()
        self._write(_record(Opcode.DATA_END, _U32.pack(0)))
        summary_start = self._pos
        groups: list[tuple[int, bytes]] = [
            (Opcode.SCHEMA, b"".join(self._schemas.values())),
            (Opcode.CHANNEL, b"".join(self._channels.values())),
            (Opcode.STATISTICS, self._statistics()),
            (Opcode.CHUNK_INDEX, b"".join(self._chunk_index)),
            (Opcode.METADATA_INDEX, b"".join(self._metadata_index)),
        ]
        summary = b""
        offsets = b""
        for opcode, data in groups:
            if data:
                offsets += _record(
                    Opcode.SUMMARY_OFFSET,
                    struct.pack("<BQQ", opcode, summary_start + len(summary), len(data)),
                )
                summary += data
        offset_start = summary_start + len(summary)
        footer_head = _RECORD.pack(Opcode.FOOTER, FOOTER_BODY_BYTES) + struct.pack(
            "<QQ", summary_start, offset_start
        )
        crc = zlib.crc32(summary + offsets + footer_head)
        self._write(summary + offsets + footer_head + _U32.pack(crc) + MCAP_MAGIC)
        self._stream.flush()

    def _statistics(self) -> bytes:
        body = struct.pack(
            "<QHIIIIQQ",
            self._messages,
            len(self._schemas),
            len(self._channels),
            0,  # attachments
            self._metadata_count,
            self._chunk_count,
            self._t_min,
            self._t_max,
        ) + _u16_u64_map(self._channel_counts)
        return _record(Opcode.STATISTICS, body)
