"""The names and limits of clearmon's MCAP logs (described in ``docs/storage.md``).

Every constant of the log layout is defined here once: the MCAP magic and footer length (MCAP
file format specification, version 0, https://mcap.dev/spec; record opcodes are the ``mcap``
library's ``mcap.opcode.Opcode``), the record-size limit of the readers,
the metadata record names, the schema names, the topics and the recovery file suffixes.
"""

from __future__ import annotations

#: MCAP magic bytes, at the start and at the end of a complete file.
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Length of the footer record's body: summary_start u64, summary_offset_start u64, crc u32.
FOOTER_BODY_BYTES = 8 + 8 + 4
#: Largest MCAP record any reader accepts (bytes): a chunk is ~1 MiB, a frame at most 16 MiB.
MAX_RECORD_BYTES = 256 * 1024 * 1024

#: Names of the metadata records written at the start of every file.
META_MACHINE = "clearmon.machine"
META_SOFTWARE = "clearmon.software"
META_PARAMETERS = "clearmon.parameters"
#: Written only into a file rewritten by recovery.
META_RECOVERY = "clearmon.recovery"

#: Fully qualified protobuf name of the frame message (schema name of frame channels).
FRAME_MESSAGE_NAME = "clearmon.Frame"
#: Schema name of indicator channels.
RECORD_SCHEMA_NAME = "clearmon.IndicatorRecord"

#: Topic suffixes of the two kinds of channel: ``/<sensor>/frames``, ``/<bearing>/indicators``.
FRAMES_SUFFIX = "/frames"
INDICATORS_SUFFIX = "/indicators"

#: Suffix of a file being rewritten by recovery.
RECOVERING_SUFFIX = ".recovering"
#: Suffix given to a file that could not be read at all, or to a kept original.
CORRUPT_SUFFIX = ".corrupt"


def frames_topic(sensor: str) -> str:
    """The topic of a sensor's frames: ``/<sensor>/frames``."""
    return f"/{sensor}{FRAMES_SUFFIX}"


def indicators_topic(bearing: str) -> str:
    """The topic of a bearing's indicator records: ``/<bearing>/indicators``."""
    return f"/{bearing}{INDICATORS_SUFFIX}"


def is_frames_topic(topic: str) -> bool:
    """Whether a topic carries frames."""
    return topic.endswith(FRAMES_SUFFIX)


def is_indicators_topic(topic: str) -> bool:
    """Whether a topic carries indicator records."""
    return topic.endswith(INDICATORS_SUFFIX)
