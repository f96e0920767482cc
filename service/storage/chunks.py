"""Opening MCAP chunks with bounded memory: declared size checked, decompression capped.

The ``mcap`` library decompresses a chunk in one call with no limit (``zstandard.decompress``
with the chunk's declared size, ``lz4.frame.decompress`` with none), so a file of a few kB can
expand to gigabytes. Here a chunk is opened only if it declares at most
:data:`~service.storage.layout.MAX_CHUNK_BYTES` uncompressed, and it is decompressed as a
stream that stops one byte past the declared size: a chunk that holds more (or less) than it
declares is refused after at most ``declared + 1`` bytes of output. The records inside are
then read with bounds checks: only Schema, Channel and Message records (the MCAP
specification's chunk records), each within the chunk.

============================  ==================================================================
:func:`decompress_chunk`      a chunk's records as bytes, at most its declared size
:func:`iter_chunk_records`    the Schema, Channel and Message records of a chunk
============================  ==================================================================
"""

from __future__ import annotations

import io
import struct
from collections.abc import Iterator

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Schema

from service.storage.errors import CorruptLogError
from service.storage.layout import MAX_CHUNK_BYTES

#: Bytes of a record's opcode (u8) and length (u64).
_RECORD_HEAD = struct.Struct("<BQ")
#: Bytes of a message record before its data: channel id u16, sequence u32, two times u64.
_MESSAGE_HEAD_BYTES = 2 + 4 + 8 + 8
#: Decompressed bytes asked for per read (bytes); the output never exceeds the declared size.
_READ_STEP = 1024 * 1024


def _zstd(data: bytes, want: int) -> bytes:
    import zstandard

    pieces: list[bytes] = []
    got = 0
    try:
        with zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True) as rd:
            while got < want:
                piece = rd.read(min(_READ_STEP, want - got))
                if not piece:
                    break
                pieces.append(piece)
                got += len(piece)
    except zstandard.ZstdError as exc:
        raise CorruptLogError(f"zstd chunk does not decompress: {exc}") from None
    return b"".join(pieces)


def _lz4(data: bytes, want: int) -> bytes:
    import lz4.frame  # type: ignore[import-untyped]

    pieces: list[bytes] = []
    got = 0
    dec = lz4.frame.LZ4FrameDecompressor()
    src: bytes = data
    try:
        while got < want:
            piece = dec.decompress(src, max_length=min(_READ_STEP, want - got))
            src = b""
            pieces.append(piece)
            got += len(piece)
            if dec.eof:  # end of one frame: the next one, if any
                rest = dec.unused_data
                if not rest:
                    break
                dec = lz4.frame.LZ4FrameDecompressor()
                src = rest
            elif not piece and dec.needs_input:
                raise CorruptLogError("lz4 chunk ends inside an lz4 frame")
    except RuntimeError as exc:  # what lz4.frame raises on bad input
        raise CorruptLogError(f"lz4 chunk does not decompress: {exc}") from None
    return b"".join(pieces)


def decompress_chunk(chunk: Chunk, limit: int = MAX_CHUNK_BYTES) -> bytes:
    """A chunk's records, decompressed, never more than its declared size.

    Parameters
    ----------
    chunk : mcap.records.Chunk
        The chunk as read from the file (compressed records).
    limit : int
        Largest declared uncompressed size accepted (bytes).

    Returns
    -------
    bytes
        Exactly ``chunk.uncompressed_size`` bytes.

    Raises
    ------
    CorruptLogError
        If the declared size is over ``limit``, the compression is unknown, the data does not
        decompress, or it decompresses to more or fewer bytes than declared (the output stops
        one byte past the declared size).
    """
    declared = chunk.uncompressed_size
    if declared > limit:
        raise CorruptLogError(
            f"chunk declares {declared} bytes uncompressed, over the limit of {limit} bytes "
            "(MAX_CHUNK_BYTES)"
        )
    if chunk.compression == "zstd":
        out = _zstd(chunk.data, declared + 1)
    elif chunk.compression == "lz4":
        out = _lz4(chunk.data, declared + 1)
    elif chunk.compression == "":
        out = chunk.data[: declared + 1]
    else:
        raise CorruptLogError(f"chunk compression {chunk.compression!r} is not zstd, lz4 or none")
    if len(out) != declared:
        how = "more than" if len(out) > declared else "only"
        raise CorruptLogError(
            f"chunk declares {declared} bytes uncompressed but holds {how} {len(out)}"
        )
    return out


def iter_chunk_records(
    chunk: Chunk, limit: int = MAX_CHUNK_BYTES
) -> Iterator[Schema | Channel | Message]:
    """The records of a chunk, in order, each checked to lie within the chunk.

    Parameters
    ----------
    chunk : mcap.records.Chunk
        The chunk.
    limit : int
        Largest declared uncompressed size accepted (bytes): :func:`decompress_chunk`.

    Yields
    ------
    Schema, Channel or Message

    Raises
    ------
    CorruptLogError
        From :func:`decompress_chunk`; or when a record runs past the chunk's end, a message
        is shorter than its fixed fields, or a record is not one a chunk may hold.
    """
    data = decompress_chunk(chunk, limit)
    end = len(data)
    stream = ReadDataStream(io.BytesIO(data))
    pos = 0
    while pos < end:
        if end - pos < _RECORD_HEAD.size:
            raise CorruptLogError(f"chunk ends inside a record head at byte {pos} of {end}")
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        stream.read(_RECORD_HEAD.size)
        body = pos + _RECORD_HEAD.size
        if length > end - body:
            raise CorruptLogError(
                f"record at byte {pos} of a chunk claims {length} bytes, past the chunk's end "
                f"({end} bytes)"
            )
        rec: Schema | Channel | Message
        try:
            if opcode == Opcode.MESSAGE:
                if length < _MESSAGE_HEAD_BYTES:
                    raise CorruptLogError(
                        f"message record at byte {pos} of a chunk is {length} bytes, shorter "
                        f"than its {_MESSAGE_HEAD_BYTES} bytes of fixed fields"
                    )
                rec = Message.read(stream, length)
            elif opcode == Opcode.SCHEMA:
                rec = Schema.read(stream)
            elif opcode == Opcode.CHANNEL:
                rec = Channel.read(stream)
            else:
                raise CorruptLogError(
                    f"record of opcode {opcode:#04x} at byte {pos} of a chunk: a chunk holds "
                    "only schema, channel and message records"
                )
        except CorruptLogError:
            raise
        except Exception as exc:  # a field that runs past the record: struct, EndOfFile...
            raise CorruptLogError(
                f"malformed record of opcode {opcode:#04x} at byte {pos} of a chunk: "
                f"{type(exc).__name__}: {exc}"
            ) from None
        used = stream.count - body
        if used > length:
            raise CorruptLogError(
                f"record of opcode {opcode:#04x} at byte {pos} of a chunk reads {used} bytes, "
                f"past its length {length}"
            )
        if used < length:
            stream.read(length - used)
        pos = body + length
        yield rec
