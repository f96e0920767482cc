"""One bounded pass over an MCAP file, complete or cut short, and whether it was closed properly.

:func:`scan_file` reads a file from its start with the sequential record reader of the ``mcap``
package and the record-size limit :data:`~service.storage.layout.MAX_RECORD_BYTES`, opening
chunks with bounded memory (:mod:`service.storage.chunks`), so that a file without summary,
index or footer (the writer was killed) reads up to its last complete chunk; where and why
reading stopped is reported in a :class:`ScanResult`, never raised. :func:`is_clean` tells
whether a file ends with a valid footer (else :mod:`service.storage.recovery` rewrites it).
The decoded readers built on it are in :mod:`service.storage.reader`.
"""

from __future__ import annotations

import logging
import os
import struct
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import RecordLengthLimitExceeded
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from service.storage.chunks import iter_chunk_records
from service.storage.errors import CorruptLogError, LogReadError
from service.storage.layout import (
    FOOTER_BODY_BYTES,
    MAX_EVIDENCE_MESSAGE_BYTES,
    MAX_FRAME_MESSAGE_BYTES,
    MAX_RECORD_BYTES,
    MCAP_MAGIC,
    is_evidence_topic,
    is_frames_topic,
)

logger = logging.getLogger(__name__)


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
    corrupt : bool
        Reading stopped on a record that breaks a rule (a limit, a chunk that does not
        decompress to its declared size, a malformed record) rather than at the end of a
        file cut short: the file was refused from there on, ``error`` says why.
    stopped : bool
        Reading was interrupted (the caller's stop event).
    metadata : dict
        Metadata records read so far, by name.
    """

    path: Path
    messages: int = 0
    complete: bool = False
    error: str | None = None
    corrupt: bool = False
    stopped: bool = False
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    def refuse(self, reason: str) -> None:
        """Record that reading stopped on a record that breaks a rule (``corrupt``)."""
        self.error = reason
        self.corrupt = True


#: What :func:`scan_file` yields: a Schema, Channel, Metadata, or (Channel, Message).
ScanItem = Schema | Channel | Metadata | tuple[Channel, Message]


def _reason(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def scan_file(
    path: str | os.PathLike[str],
    result: ScanResult | None = None,
    *,
    topic_filter: Callable[[str], bool] | None = None,
    raw_records: bool = False,
    stop: threading.Event | None = None,
) -> Iterator[ScanItem]:
    """Read a file's records in order, stopping quietly at a truncated or corrupt tail.

    Chunks are opened by :func:`service.storage.chunks.iter_chunk_records` (declared size at
    most ``MAX_CHUNK_BYTES``, decompression capped at the declared size), and a message on a
    frames topic longer than ``MAX_FRAME_MESSAGE_BYTES`` stops the read: memory stays bounded
    whatever the file claims. Where reading stops is reported in ``result``: at the end of a
    file cut short (``error`` set), or on a record that breaks a rule (``corrupt`` too).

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
    stop : threading.Event, optional
        Checked before every record: when set, reading stops (``result.stopped``).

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
        size = os.fstat(fh.fileno()).st_size
        fh.seek(0)
        reader = StreamReader(fh, emit_chunks=True, record_size_limit=MAX_RECORD_BYTES)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        records = reader.records
        inner: Iterator[Any] = iter(())
        while True:
            if stop is not None and stop.is_set():
                res.stopped = True
                res.error = "interrupted"
                break
            try:
                rec = next(inner, None)
                if rec is None:
                    rec = next(records)
                    if isinstance(rec, Chunk):
                        inner = iter_chunk_records(rec)
                        continue
            except StopIteration:
                res.complete = True
                break
            except (CorruptLogError, RecordLengthLimitExceeded) as exc:
                res.refuse(str(exc) if isinstance(exc, CorruptLogError) else _reason(exc))
                break
            except Exception as exc:  # EndOfFile, struct errors...: cut tail, or corrupt
                res.error = _reason(exc)
                # a file cut short fails where its data ends; anything earlier is corruption
                res.corrupt = isinstance(exc, MemoryError) or fh.tell() < size
                break
            if isinstance(rec, Message):
                ch = channels.get(rec.channel_id)
                if ch is None:
                    res.refuse(f"message on unknown channel {rec.channel_id}")
                    break
                if is_frames_topic(ch.topic) and len(rec.data) > MAX_FRAME_MESSAGE_BYTES:
                    res.refuse(
                        f"frame message of {len(rec.data)} bytes on {ch.topic}, over the limit "
                        f"of {MAX_FRAME_MESSAGE_BYTES} bytes (MAX_FRAME_MESSAGE_BYTES: the 16 MiB "
                        "frame limit plus the message's fields)"
                    )
                    break
                if is_evidence_topic(ch.topic) and len(rec.data) > MAX_EVIDENCE_MESSAGE_BYTES:
                    res.refuse(
                        f"evidence message of {len(rec.data)} bytes on {ch.topic}, over the "
                        f"limit of {MAX_EVIDENCE_MESSAGE_BYTES} bytes (MAX_EVIDENCE_MESSAGE_BYTES)"
                    )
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
    if res.corrupt:
        logger.warning("%s: read %d messages, refused the rest: %s", p, res.messages, res.error)
    elif res.error is not None:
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
    tail = len(MCAP_MAGIC) + 1 + 8 + FOOTER_BODY_BYTES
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
    return (
        opcode == Opcode.FOOTER
        and length == FOOTER_BODY_BYTES
        and buf[-len(MCAP_MAGIC) :] == MCAP_MAGIC
    )
