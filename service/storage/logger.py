"""The monitor's log writer: frames, indicator records and evidence to rotated MCAP files.

Files ``<log_dir>/<machine>/<machine>-<YYYYmmddTHHMMSSZ>-<n>.records.mcap`` (records, evidence,
health, events) and ``...-<n>.frames.mcap`` (frames only, so that raw frames can be deleted
without touching the records) with ``split_frames=True``; otherwise the earlier layout, one
``<machine>-<YYYYmmddTHHMMSSZ>-<n>.mcap`` file for everything, each rotated by size or age;
metadata records at the start of every file (the machine TOML, versions and logging session,
algorithm parameters, and whatever ``extra_metadata`` returns: the monitor's health state);
channels ``/<sensor>/frames`` (:mod:`service.storage.frame_codec`) and
``/<bearing>/indicators`` (:mod:`service.storage.record_codec`), ``/<bearing>/evidence``
(:mod:`service.storage.evidence_codec`); log time = frame start or window end, publish time =
receive time.

Crash safety: :meth:`McapLogger.maybe_flush` closes the current chunk at most every
``flush_s`` seconds and flushes (and by default fsyncs) the file, so a killed process loses at
most the messages of the last ``flush_s`` seconds; the readers read a file up to its last
complete chunk and :mod:`service.storage.recovery` rewrites it at the next start.

Storage errors (disk full, permissions) never raise into the caller: the logger sets
``ok = False`` and ``error``, drops what it cannot write (counted), and retries opening a new
file every ``retry_s`` seconds.

Over 500 lines on purpose: :class:`McapLogger` is one state machine (two rotated streams that
share one failure, retry and counter state), and its failure paths read best in one place.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import mcap
import numpy as np
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import Writer

from schemas.evidence import EvidenceRecord
from schemas.machine import MachineConfig, machine_to_toml
from schemas.records import IndicatorRecord
from schemas.version import software_version
from service.storage.evidence_codec import encode_evidence_message, evidence_json_schema
from service.storage.frame_codec import encode_frame_message, frame_descriptor_set
from service.storage.layout import (
    EVIDENCE_SCHEMA_NAME,
    FRAME_MESSAGE_NAME,
    FRAMES_FILE_SUFFIX,
    META_MACHINE,
    META_PARAMETERS,
    META_SOFTWARE,
    META_SPANS,
    RECORD_SCHEMA_NAME,
    RECORDS_FILE_SUFFIX,
    evidence_topic,
    frames_topic,
    indicators_topic,
)
from service.storage.record_codec import encode_record_message, record_json_schema
from service.storage.recovery import recover_dir
from service.storage.spans import FileSpans, FrameRuns, FrameSpan
from service.storage.writer import COMPRESSIONS, DEFAULT_CHUNK_BYTES, start_writer

logger = logging.getLogger(__name__)

MiB = 1024 * 1024


def _utc_stamp(t_ns: int) -> str:
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(t_ns / 1e9))


class _Stream:
    """One series of rotated files (records, or frames) and the state of its open file."""

    def __init__(self, suffix: str):
        self.suffix = suffix
        self.file: IO[bytes] | None = None
        self.writer: Writer | None = None
        self.path: Path | None = None
        self.channels: dict[str, int] = {}
        self.schemas: dict[str, int] = {}
        self.seq: dict[int, int] = {}
        self.opened_mono = 0.0
        self.rotate_s = 3600.0
        #: split layout: what the open file holds, written as ``META_SPANS`` at its end
        self.spans = FileSpans()


class McapLogger:
    """Writes a monitor's frames, indicator records and evidence to rotated MCAP files.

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
        Chunk compression: ``"zstd"`` (default, the ``mcap`` library's level 3) or ``"none"``
        (noisy float32 samples shrink by only ~8 % while zstd costs ~30 % of the write time;
        see ``docs/storage.md``).
    recover : bool
        At construction, rewrite this machine's files that were not closed properly
        (:func:`recover_dir`); failures are logged, never raised.
    opener : callable, optional
        ``opener(path) -> binary file`` used instead of ``open(path, "xb")`` (tests inject
        write faults through it).
    extra_metadata : callable, optional
        Called at every file start; the metadata records it returns are written after the
        machine's (the monitor's health state: a file can be audited or resumed alone).
    split_frames : bool
        True: frames into their own ``.frames.mcap`` files, the rest into ``.records.mcap``
        files, so that frames can be deleted apart; False (default for now): the earlier
        layout, everything in one ``.mcap`` file.
    on_frames_closed : callable, optional
        ``on_frames_closed(path)`` after a frames file was closed at a rotation (the monitor
        applies its retention policy there); exceptions are logged, never raised.
    frames_rotate_s : float, optional
        With ``split_frames``, the age at which a frames file is rotated (default
        ``rotate_s``): retention removes or keeps whole files, so they are kept short.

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
        split_frames: bool = False,
        on_frames_closed: Callable[[Path], None] | None = None,
        frames_rotate_s: float | None = None,
    ) -> None:
        if rotate_bytes <= 0 or rotate_s <= 0 or flush_s < 0 or chunk_size <= 0:
            raise ValueError("rotate_bytes, rotate_s and chunk_size must be > 0, flush_s >= 0")
        if compression not in COMPRESSIONS:
            raise ValueError(
                f"compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}"
            )
        self.compression = compression
        self.log_dir = Path(log_dir)
        self.machine = machine
        self.machine_dir = self.log_dir / machine.machine
        self.params = dict(params)
        self.rotate_bytes = int(rotate_bytes)
        self.rotate_s = float(rotate_s)
        if frames_rotate_s is not None and not frames_rotate_s > 0:
            raise ValueError(f"frames_rotate_s must be > 0, got {frames_rotate_s}")
        self.flush_s = float(flush_s)
        self.monitor_id = monitor_id
        self.chunk_size = int(chunk_size)
        self.retry_s = float(retry_s)
        self.fsync = fsync
        self._opener = opener
        self._extra_metadata = extra_metadata
        self.session_ns = time.time_ns()
        self._machine_toml = machine_to_toml(machine)
        self._schema_data = {
            FRAME_MESSAGE_NAME: frame_descriptor_set(),
            RECORD_SCHEMA_NAME: record_json_schema(),
            EVIDENCE_SCHEMA_NAME: evidence_json_schema(),
        }
        self.ok = True
        self.error: str | None = None
        self.path: Path | None = None
        self.files: list[Path] = []
        self.messages_written = 0
        self.messages_dropped = 0
        self.files_opened = 0
        self.split_frames = split_frames
        self._on_frames_closed = on_frames_closed
        self._rec = _Stream(RECORDS_FILE_SUFFIX if split_frames else ".mcap")
        self._frm = _Stream(FRAMES_FILE_SUFFIX) if split_frames else self._rec
        self._frm.rotate_s = float(frames_rotate_s or rotate_s) if split_frames else self.rotate_s
        self._rec.rotate_s = self.rotate_s
        #: per sensor, the run of contiguous frames logged (the window grid's rule)
        self._runs = FrameRuns()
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

    # the records stream's open file, under the names the monitor and the tests know
    @property
    def _writer(self) -> Writer | None:
        return self._rec.writer

    @property
    def _file(self) -> IO[bytes] | None:
        return self._rec.file

    @property
    def frames_path(self) -> Path | None:
        """The frames file being written (the records file's path when not split)."""
        return self._frm.path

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
        span = self._runs.span(frame) if self.split_frames else None
        return self._write(
            self._frm,
            frames_topic(frame.sensor),
            FRAME_MESSAGE_NAME,
            SchemaEncoding.Protobuf,
            MessageEncoding.Protobuf,
            {"machine": str(frame.machine), "sensor": str(frame.sensor)},
            int(frame.start_ns),
            data,
            receive_ns,
            int(frame.seq),
            span,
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
        return self._write_window(
            rec,
            indicators_topic(rec.bearing),
            RECORD_SCHEMA_NAME,
            encode_record_message(rec),
            receive_ns,
        )

    def write_evidence(self, rec: EvidenceRecord, receive_ns: int | None = None) -> bool:
        """Log one evidence snapshot on ``/<bearing>/evidence`` (log time: the window end, as
        its window's records); ``receive_ns`` and the return value as for :meth:`write_record`.
        """
        return self._write_window(
            rec,
            evidence_topic(rec.bearing),
            EVIDENCE_SCHEMA_NAME,
            encode_evidence_message(rec),
            receive_ns,
        )

    def _write_window(
        self,
        rec: IndicatorRecord | EvidenceRecord,
        topic: str,
        schema_name: str,
        data: bytes,
        receive_ns: int | None,
    ) -> bool:
        """Write one JSON message about a bearing's window, logged at the window's end."""
        return self._write(
            self._rec,
            topic,
            schema_name,
            SchemaEncoding.JSONSchema,
            MessageEncoding.JSON,
            {"machine": rec.machine, "bearing": rec.bearing},
            rec.window_start_ns + round(rec.window_s * 1e9),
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
        if self._rec.writer is None:
            self._ensure_open(now)
            return
        rotated = False
        for st in self._streams():
            if st.writer is not None and now - st.opened_mono >= st.rotate_s:
                self._rotate(st)
                rotated = True
        if not rotated and now - self._last_flush_mono >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        """Close the current chunks and flush (and fsync) the files now."""
        try:
            for st in self._streams():
                if st.writer is None or st.file is None:
                    continue
                try:
                    st.writer.flush()
                    if self.fsync:
                        os.fsync(st.file.fileno())
                except Exception as exc:
                    self._fail(exc, st=st)
        finally:
            self._last_flush_mono = time.monotonic()

    def _streams(self) -> tuple[_Stream, ...]:
        return (self._rec,) if self._frm is self._rec else (self._rec, self._frm)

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
            "frames_path": str(self._frm.path) if self._frm.path else None,
            "messages_written": self.messages_written,
            "messages_dropped": self.messages_dropped,
            "files_opened": self.files_opened,
        }

    # ---- internals ----------------------------------------------------------------------------
    def _write(
        self,
        st: _Stream,
        topic: str,
        schema_name: str,
        schema_encoding: str,
        message_encoding: str,
        channel_meta: dict[str, str],
        log_time: int,
        data: bytes,
        receive_ns: int | None,
        sequence: int | None,
        span: FrameSpan | None = None,
    ) -> bool:
        if st.writer is None and not self._ensure_open(st=st):
            self.messages_dropped += 1
            return False
        writer = st.writer
        assert writer is not None
        try:
            cid = st.channels.get(topic)
            if cid is None:
                sid = st.schemas.get(schema_name)
                if sid is None:
                    sdata = self._schema_data[schema_name]
                    sid = writer.register_schema(schema_name, schema_encoding, sdata)
                    st.schemas[schema_name] = sid
                cid = writer.register_channel(topic, message_encoding, sid, channel_meta)
                st.channels[topic] = cid
            if sequence is None:
                sequence = st.seq.get(cid, 0)
                st.seq[cid] = sequence + 1
            writer.add_message(
                channel_id=cid,
                log_time=max(0, int(log_time)),
                data=data,
                publish_time=time.time_ns() if receive_ns is None else int(receive_ns),
                sequence=sequence & 0xFFFFFFFF,
            )
        except Exception as exc:
            self._fail(exc, st=st)
            self.messages_dropped += 1
            return False
        self.messages_written += 1
        if self.split_frames:
            st.spans.add(span, log_time)
        self._after_write(st)
        return True

    def _after_write(self, st: _Stream) -> None:
        now = time.monotonic()
        size = st.file.tell() if st.file is not None else 0  # chunks written
        if size >= self.rotate_bytes or now - st.opened_mono >= st.rotate_s:
            self._rotate(st)
        elif now - self._last_flush_mono >= self.flush_s:
            self.flush()

    def _rotate(self, st: _Stream | None = None) -> None:
        st = self._rec if st is None else st
        closed = st.path if st.writer is not None else None
        self._finish_stream(st)
        if st is self._rec:
            self._ensure_open(force=True)
        # a frames file is opened again at the next frame: none is left empty at the end
        if closed is not None and st is self._frm and self._on_frames_closed is not None:
            try:
                self._on_frames_closed(closed)
            except Exception as exc:  # never let retention stop the logger
                logger.error("after closing %s: %s: %s", closed, type(exc).__name__, exc)

    def _new_path(self, now_ns: int, suffix: str = ".mcap") -> Path:
        stamp = _utc_stamp(now_ns)
        while True:
            p = self.machine_dir / f"{self.machine.machine}-{stamp}-{self._n}{suffix}"
            self._n += 1
            if not p.exists():
                return p

    def _ensure_open(
        self, now: float | None = None, force: bool = False, st: _Stream | None = None
    ) -> bool:
        st = self._rec if st is None else st
        if st.writer is not None:
            return True
        if self._closed:
            return False
        now = time.monotonic() if now is None else now
        if not force and now < self._retry_at:
            return False
        if st is not self._rec and self._rec.writer is None and not self._ensure_open(now, force):
            return False  # storage is failing: the records stream retries first
        path: Path | None = None
        try:
            self.machine_dir.mkdir(parents=True, exist_ok=True)
            path = self._new_path(time.time_ns(), st.suffix)
            fh = self._opener(path) if self._opener is not None else open(path, "xb")
            st.file = fh
            st.path = path
            if st is self._rec:
                self.path = path
            writer = start_writer(fh, chunk_size=self.chunk_size, compression=self.compression)
            # frames files carry the machine, versions and parameters (they replay alone);
            # the health state goes with the records it starts
            meta = self._metadata() if st is self._rec else self._base_metadata()
            for name, data in meta.items():
                writer.add_metadata(name, data)
            fh.flush()
            st.writer = writer
        except Exception as exc:
            self._fail(exc, path, st=st)
            if path is not None and self._opener is None:
                # a file that failed while being opened holds no message: do not leave one
                # behind per retry while the disk is full
                try:
                    path.unlink(missing_ok=True)
                except OSError:
                    pass
            return False
        st.channels.clear()
        st.schemas.clear()
        st.seq.clear()
        st.spans = FileSpans()
        st.opened_mono = self._last_flush_mono = time.monotonic()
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
            assert self._rec.writer is not None
            self._rec.writer.add_metadata(name, data)
        except Exception as exc:
            self._fail(exc, self.path)
            return False
        self._rotate(self._rec)
        return True

    def _metadata(self) -> dict[str, dict[str, str]]:
        extra = self._extra_metadata() if self._extra_metadata is not None else {}
        return {**self._base_metadata(), **extra}

    def _base_metadata(self) -> dict[str, dict[str, str]]:
        return {
            META_MACHINE: {"machine": self.machine.machine, "toml": self._machine_toml},
            META_SOFTWARE: {
                "clearmon": software_version(),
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
        for st in self._streams():
            self._finish_stream(st)

    def _finish_stream(self, st: _Stream) -> None:
        writer, fh = st.writer, st.file
        st.writer, st.file = None, None
        if writer is None or fh is None:
            return
        try:
            if self.split_frames and st.spans.spans:
                writer.add_metadata(META_SPANS, st.spans.metadata())
            writer.finish()
            fh.flush()
            if self.fsync:
                os.fsync(fh.fileno())
            fh.close()
        except Exception as exc:
            self._fail(exc, st.path, fh=fh, st=st)

    def _fail(
        self,
        exc: BaseException,
        path: Path | None = None,
        fh: IO[bytes] | None = None,
        st: _Stream | None = None,
    ) -> None:
        st = self._rec if st is None else st
        where = path or st.path or self.path
        msg = f"{where}: {type(exc).__name__}: {exc}"
        if self.ok or msg != self.error:
            logger.error("storage error, dropping messages until it clears: %s", msg)
        self.ok, self.error = False, msg
        handle = fh or st.file
        st.writer, st.file = None, None
        if handle is not None:
            try:
                handle.close()
            except Exception:  # the buffer cannot be written either: the fd is closed anyway
                pass
        self._retry_at = time.monotonic() + self.retry_s
