"""The names and limits of clearmon's MCAP logs (described in ``docs/storage.md``).

Every constant of the log layout is defined here once: the MCAP magic and footer length (MCAP
file format specification, version 0, https://mcap.dev/spec; record opcodes are the ``mcap``
library's ``mcap.opcode.Opcode``), the record-size limit of the readers,
the metadata record names, the schema names, the topics and the recovery file suffixes.
"""

from __future__ import annotations

from schemas.frames import MAX_FRAME_BYTES

#: MCAP magic bytes, at the start and at the end of a complete file.
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Length of the footer record's body: summary_start u64, summary_offset_start u64, crc u32.
FOOTER_BODY_BYTES = 8 + 8 + 4
#: Largest MCAP record any reader accepts (bytes): a chunk is ~1 MiB, a frame at most 16 MiB.
MAX_RECORD_BYTES = 256 * 1024 * 1024
#: Largest uncompressed size a chunk may declare (bytes), checked before it is decompressed;
#: decompression then stops at the declared size, so a chunk never expands beyond this. The
#: writer closes a chunk once it exceeds ``chunk_size`` (default 1 MiB, at most
#: :data:`MAX_WRITER_CHUNK_BYTES`) and a chunk holds at most one message past that size (a
#: frame message, at most :data:`MAX_FRAME_MESSAGE_BYTES`): 32 + 16 MiB, with margin 64 MiB.
MAX_CHUNK_BYTES = 64 * 1024 * 1024
#: Largest ``chunk_size`` the writer accepts (bytes of uncompressed records).
MAX_WRITER_CHUNK_BYTES = 32 * 1024 * 1024
#: Largest logged frame message read (bytes): the frame limit of ``schemas.frames``
#: (``MAX_FRAME_BYTES``, 16 MiB) plus the message's own fields (ids, numbers: < 4 KiB).
MAX_FRAME_MESSAGE_BYTES = MAX_FRAME_BYTES + 4096
#: Messages of one file that may fail to decode before the file is refused as corrupt (the
#: writer never writes one; a crafted file of tiny invalid messages would flood the log).
MAX_INVALID_MESSAGES = 100

#: Written at the end of a split file (``split_frames=True``): per sensor of a frames file, a
#: JSON ``{"first_ns", "end_ns", "frames", "anchor_ns", "offset_samples"}`` (the run anchor:
#: where the window grid of the run holding the file's first frame starts, and the samples of
#: that run before it); in a records file, ``records`` with the first and last log times.
META_SPANS = "clearmon.spans"
#: The removal log of the retention policy, next to the files (one JSON object a line).
REMOVAL_LOG = "retention.jsonl"
#: Names of the metadata records written at the start of every file.
META_MACHINE = "clearmon.machine"
META_SOFTWARE = "clearmon.software"
META_PARAMETERS = "clearmon.parameters"
#: Written only into a file rewritten by recovery.
META_RECOVERY = "clearmon.recovery"
#: The health state at the start of a file (:meth:`service.health.MachineHealth.header`).
META_HEALTH = "clearmon.health"
#: A health reset (who, why, when), written by the monitor as it applies one.
META_HEALTH_RESET = "clearmon.health_reset"

#: Fully qualified protobuf name of the frame message (schema name of frame channels).
FRAME_MESSAGE_NAME = "clearmon.Frame"
#: Schema name of indicator channels.
RECORD_SCHEMA_NAME = "clearmon.IndicatorRecord"
#: Schema name of evidence channels.
EVIDENCE_SCHEMA_NAME = "clearmon.EvidenceRecord"

#: Topic suffixes of the kinds of channel: ``/<sensor>/frames``, ``/<bearing>/indicators``,
#: ``/<bearing>/evidence``.
FRAMES_SUFFIX = "/frames"
INDICATORS_SUFFIX = "/indicators"
EVIDENCE_SUFFIX = "/evidence"
#: Largest logged evidence message read (bytes): two spectra of 4096 values of at most 16
#: characters, markers, sidebands and the diagnosis fit in well under 1 MiB.
MAX_EVIDENCE_MESSAGE_BYTES = 1024 * 1024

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


def evidence_topic(bearing: str) -> str:
    """The topic of a bearing's evidence snapshots: ``/<bearing>/evidence``."""
    return f"/{bearing}{EVIDENCE_SUFFIX}"


def is_frames_topic(topic: str) -> bool:
    """Whether a topic carries frames."""
    return topic.endswith(FRAMES_SUFFIX)


def is_indicators_topic(topic: str) -> bool:
    """Whether a topic carries indicator records."""
    return topic.endswith(INDICATORS_SUFFIX)


def is_evidence_topic(topic: str) -> bool:
    """Whether a topic carries evidence snapshots."""
    return topic.endswith(EVIDENCE_SUFFIX)


#: File name endings of the layout (``docs/storage.md``, "Files"): since frames are logged
#: apart from records, a machine directory holds ``<machine>-<time>-<n>.frames.mcap`` (frames
#: only), ``...records.mcap`` (indicator records, evidence, health and events) and
#: ``...snapshot.mcap`` (frames kept as long as the records). A file ending in plain ``.mcap``
#: is of the earlier layout and may hold everything.
FRAMES_FILE_SUFFIX = ".frames.mcap"
RECORDS_FILE_SUFFIX = ".records.mcap"
SNAPSHOT_FILE_SUFFIX = ".snapshot.mcap"


def file_kind(name: str) -> str:
    """The kind of a log file from its name: ``frames``, ``records``, ``snapshot`` or
    ``mixed`` (the earlier layout: frames and records in one file)."""
    if name.endswith(FRAMES_FILE_SUFFIX):
        return "frames"
    if name.endswith(RECORDS_FILE_SUFFIX):
        return "records"
    if name.endswith(SNAPSHOT_FILE_SUFFIX):
        return "snapshot"
    return "mixed"


def holds_frames(name: str) -> bool:
    """Whether a file of this name may hold frames (frames, snapshot or mixed files)."""
    return file_kind(name) != "records"


def holds_records(name: str) -> bool:
    """Whether a file of this name may hold records, evidence or health (records or mixed)."""
    return file_kind(name) in ("records", "mixed")
