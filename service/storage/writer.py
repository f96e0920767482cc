"""Starting an MCAP file: the ``mcap`` library's writer, as the logger and recovery use it.

The files hold chunks (zstd at the library's level, 3, or uncompressed) with message indexes,
chunk indexes, statistics, metadata indexes, summary offsets and a summary CRC. The
hand-written writer the logger used before was measured against this one
(``bench/bench_storage.py``, head to head) and was not 1.5x faster on the monitor's logging
pattern: see ``docs/storage.md``.
"""

from __future__ import annotations

from typing import IO

from mcap.writer import CompressionType, Writer

from schemas.version import software_version
from service.storage.layout import MAX_WRITER_CHUNK_BYTES

#: Chunk compressions by option name.
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "none": CompressionType.NONE}
#: Default chunk size (bytes of uncompressed records). A chunk is also closed at every flush.
DEFAULT_CHUNK_BYTES = 1024 * 1024


def start_writer(
    stream: IO[bytes],
    *,
    chunk_size: int = DEFAULT_CHUNK_BYTES,
    compression: str = "zstd",
    note: str = "",
) -> Writer:
    """A writer on an open binary stream, its magic and header written.

    Parameters
    ----------
    stream : binary file object
        Where the file goes; written sequentially. Not closed by the writer.
    chunk_size : int
        A chunk is closed once its uncompressed records exceed this many bytes; larger values
        are taken as ``MAX_WRITER_CHUNK_BYTES`` (32 MiB), so that every chunk stays under the
        readers' ``MAX_CHUNK_BYTES``.
    compression : {"zstd", "none"}
        Chunk compression.
    note : str
        Appended to the header's library string (``clearmon/<version><note>``).

    Returns
    -------
    mcap.writer.Writer

    Raises
    ------
    ValueError
        For an unknown compression or a chunk size < 1.
    """
    if compression not in COMPRESSIONS:
        raise ValueError(f"compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}")
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1 byte, got {chunk_size}")
    # the readers refuse chunks over MAX_CHUNK_BYTES: a chunk closes at this size at the latest
    chunk_size = min(chunk_size, MAX_WRITER_CHUNK_BYTES)
    writer = Writer(stream, chunk_size=int(chunk_size), compression=COMPRESSIONS[compression])
    writer.start(profile="", library=f"clearmon/{software_version()}{note}")
    return writer
