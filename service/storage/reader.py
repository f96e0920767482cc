"""Reading clearmon MCAP logs, including files cut short by a crash or a full disk.

Every reader scans a file from its start with :func:`service.storage.scan.scan_file` (the
``mcap`` package's sequential record reader, the record-size limit
:data:`~service.storage.layout.MAX_RECORD_BYTES`, chunks opened with bounded memory), so that a
file without summary, index or footer (the writer was killed) reads up to its last complete
chunk; the truncated tail is reported, never raised.

============================  ==================================================================
:func:`iter_frames`           the raw frames of a file or directory, as ``LoggedFrame``
:func:`iter_records`          the indicator records of a file or directory
:func:`iter_evidence`         the evidence snapshots of a file or directory
:func:`read_metadata`         the metadata records of a file (machine TOML, version, parameters)
:func:`read_log_config`       the machine and parameters a file was written with
:func:`load_history`          every indicator record of a machine, deduplicated and sorted
:func:`log_files`             the ``.mcap`` files of a path
============================  ==================================================================
"""

from __future__ import annotations

import json
import logging
import os
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.reader import SeekingReader
from mcap.records import Message, Metadata
from mcap.stream_reader import StreamReader
from pydantic import ValidationError

from schemas.evidence import EvidenceRecord
from schemas.machine import MachineConfig
from schemas.records import IndicatorRecord
from service.storage.errors import LogReadError
from service.storage.evidence_codec import decode_evidence_message
from service.storage.frame_codec import LoggedFrame, decode_frame_message
from service.storage.layout import (
    MAX_INVALID_MESSAGES,
    MAX_RECORD_BYTES,
    MCAP_MAGIC,
    META_MACHINE,
    META_PARAMETERS,
    holds_frames,
    holds_records,
    is_evidence_topic,
    is_frames_topic,
    is_indicators_topic,
)
from service.storage.record_codec import decode_record_message
from service.storage.scan import ScanResult, is_clean, scan_file

logger = logging.getLogger(__name__)


def log_files(path_or_dir: str | os.PathLike[str], kind: str | None = None) -> list[Path]:
    """The ``.mcap`` files of a path: the file itself, or a directory's files, sorted by path.

    Parameters
    ----------
    path_or_dir : path-like
        A file or a directory (searched recursively).
    kind : {None, "frames", "records"}
        In a directory, only the files that may hold frames (``.frames.mcap``,
        ``.snapshot.mcap`` and files of the earlier layout) or records (``.records.mcap`` and
        the earlier layout); a file given by name is always returned.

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
    if kind not in (None, "frames", "records"):
        raise ValueError(f"kind must be None, 'frames' or 'records', got {kind!r}")
    if p.is_dir():
        keep = {None: None, "frames": holds_frames, "records": holds_records}[kind]
        return sorted(
            q for q in p.rglob("*.mcap") if q.is_file() and (keep is None or keep(q.name))
        )
    if p.is_file():
        return [p]
    raise FileNotFoundError(f"{p}: no such file or directory")


# ---- decoded messages -----------------------------------------------------------------------
@dataclass(frozen=True)
class _Messages:
    """One kind of logged message: its topics, its decoder, its name in warnings and the files
    that hold it (:func:`log_files` ``kind``)."""

    topic_filter: Callable[[str], bool]
    decode: Callable[[Message], Any]
    what: str
    kind: str


_FRAMES = _Messages(
    is_frames_topic,
    lambda msg: decode_frame_message(msg.data, msg.publish_time),
    "frame message",
    "frames",
)
_RECORDS = _Messages(
    is_indicators_topic, lambda msg: decode_record_message(msg.data), "indicator record", "records"
)
_EVIDENCE = _Messages(
    is_evidence_topic, lambda msg: decode_evidence_message(msg.data), "evidence snapshot", "records"
)


def _iter_decoded(
    path_or_dir: str | os.PathLike[str],
    results: list[ScanResult] | None,
    stop: threading.Event | None,
    messages: _Messages,
) -> Iterator[Any]:
    """Decode the messages of one kind, file by file, skipping (with a warning) those that do
    not decode; a file with more than ``MAX_INVALID_MESSAGES`` of them is refused from there on
    (``corrupt``)."""
    what = messages.what
    for path in log_files(path_or_dir, messages.kind):
        if stop is not None and stop.is_set():
            return
        res = ScanResult(path)
        if results is not None:
            results.append(res)
        invalid = 0
        items = scan_file(path, res, topic_filter=messages.topic_filter, stop=stop)
        for ch, msg in items:  # type: ignore[misc]
            try:
                value = messages.decode(msg)
            except (ValidationError, ValueError, UnicodeDecodeError) as exc:
                invalid += 1
                if invalid <= MAX_INVALID_MESSAGES:
                    logger.warning("%s: %s: invalid %s: %s", path, ch.topic, what, exc)
                    continue
                items.close()  # type: ignore[attr-defined]
                res.refuse(
                    f"more than {MAX_INVALID_MESSAGES} invalid {what}s (MAX_INVALID_MESSAGES)"
                )
                logger.warning("%s: refused the rest: %s", path, res.error)
                break
            yield value


def iter_frames(
    path_or_dir: str | os.PathLike[str],
    results: list[ScanResult] | None = None,
    stop: threading.Event | None = None,
) -> Iterator[LoggedFrame]:
    """Every raw frame of a file or directory, in file order.

    Parameters
    ----------
    path_or_dir : path-like
        One MCAP file or a directory of them.
    results : list, optional
        Receives one :class:`~service.storage.scan.ScanResult` per file (integrity report).
    stop : threading.Event, optional
        Checked before every record: when set, reading stops.

    Yields
    ------
    LoggedFrame
    """
    return _iter_decoded(path_or_dir, results, stop, _FRAMES)


def iter_records(
    path_or_dir: str | os.PathLike[str],
    results: list[ScanResult] | None = None,
    stop: threading.Event | None = None,
) -> Iterator[IndicatorRecord]:
    """Every indicator record of a file or directory, in file order (duplicates kept).

    ``path_or_dir``, ``results`` and ``stop`` as for :func:`iter_frames`.

    Yields
    ------
    IndicatorRecord
    """
    return _iter_decoded(path_or_dir, results, stop, _RECORDS)


def iter_evidence(
    path_or_dir: str | os.PathLike[str],
    results: list[ScanResult] | None = None,
    stop: threading.Event | None = None,
) -> Iterator[EvidenceRecord]:
    """Every evidence snapshot of a file or directory, in file order.

    Bounded like the other readers (chunks opened with bounded memory); a message over
    ``MAX_EVIDENCE_MESSAGE_BYTES`` (1 MiB; a snapshot is ~0.1 MB) stops the file's read
    (``corrupt``) before it is decoded. ``path_or_dir``, ``results`` and ``stop`` as for
    :func:`iter_frames`.

    Yields
    ------
    EvidenceRecord
    """
    return _iter_decoded(path_or_dir, results, stop, _EVIDENCE)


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
                seeking = SeekingReader(fh, record_size_limit=MAX_RECORD_BYTES)
                # without a summary the library falls back to a reader that decompresses every
                # chunk without limits: scan below instead
                if seeking.get_summary() is None:
                    raise LogReadError("no summary section")
                for meta in seeking.iter_metadata():
                    out[meta.name] = dict(meta.metadata)
                return out
            except Exception as exc:
                logger.debug(
                    "%s: metadata index unusable (%s: %s): scanning", p, type(exc).__name__, exc
                )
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

    Reads the files of ``<log_dir>/<machine_id>/`` that hold records (``*.records.mcap`` and
    the earlier layout's ``*.mcap``; frame files are not opened), including files cut short by
    a crash (read up to their last complete chunk). Two records with the same bearing, sensor
    and window start are one point: the first one read (oldest file first) is kept.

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
    for path in sorted(q for q in mdir.glob("*.mcap") if holds_records(q.name)):
        try:
            for rec in iter_records(path, results):
                if rec.machine != machine_id:
                    continue
                seen.setdefault((rec.bearing, rec.window_start_ns, rec.sensor), rec)
        except LogReadError as exc:
            logger.warning("skipping unreadable log %s: %s", path, exc)
    return sorted(seen.values(), key=lambda r: (r.window_start_ns, r.bearing, r.sensor))


def read_log_config(
    path: str | os.PathLike[str], metadata: dict[str, dict[str, str]] | None = None
) -> tuple[MachineConfig, dict[str, Any]]:
    """The machine configuration and algorithm parameters a file was written with.

    Parameters
    ----------
    path : path-like
        An MCAP file written by :class:`~service.storage.logger.McapLogger`.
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
