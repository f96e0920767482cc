"""Recovery: a file cut short (crash, full disk) rewritten into a complete, indexed file.

:func:`recover_dir` runs at a logger's start (:class:`~service.storage.logger.McapLogger`,
``recover=True``); :func:`recover_file` rewrites one file next to itself and renames it over
the original, so a crash during recovery leaves the original intact.
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

from mcap.records import Channel, Metadata, Schema

from service.storage.errors import LogReadError
from service.storage.layout import CORRUPT_SUFFIX, META_RECOVERY, RECOVERING_SUFFIX
from service.storage.scan import ScanResult, is_clean, scan_file
from service.storage.writer import start_writer

logger = logging.getLogger(__name__)


def recover_file(path: str | os.PathLike[str], keep_original: bool = False) -> Path:
    """Rewrite a file cut short (crash, full disk) into a complete, indexed MCAP file.

    Everything up to the last complete chunk is kept: metadata, schemas, channels and
    messages in their original order and times, plus a ``clearmon.recovery`` metadata record.
    The new file is written next to the old one (``<name>.recovering``), fsynced, and then
    atomically renamed over it, so a crash during recovery leaves the original intact.

    Parameters
    ----------
    path : path-like
        The file.
    keep_original : bool
        Keep the original as ``<name>.corrupt`` instead of replacing it.

    Returns
    -------
    Path
        ``path`` (now complete); or ``<name>.corrupt`` when nothing could be read (no MCAP
        header), in which case the file was renamed so it is not tried again.

    Raises
    ------
    OSError
        If the rewrite cannot be written (e.g. disk full); the original is left in place.
    """
    src = Path(path)
    tmp = src.with_name(src.name + RECOVERING_SUFFIX)
    res = ScanResult(src)
    try:
        items = scan_file(src, res, raw_records=True)
        with open(tmp, "wb") as fh:
            writer = start_writer(fh, note=" (recovered)")
            schema_ids: dict[int, int] = {}
            channel_ids: dict[int, int] = {}
            for item in items:
                if isinstance(item, Metadata):
                    writer.add_metadata(item.name, dict(item.metadata))
                elif isinstance(item, Schema):
                    schema_ids[item.id] = writer.register_schema(
                        item.name, item.encoding, item.data
                    )
                elif isinstance(item, Channel):
                    channel_ids[item.id] = writer.register_channel(
                        item.topic,
                        item.message_encoding,
                        schema_ids.get(item.schema_id, 0),
                        dict(item.metadata),
                    )
                else:
                    ch, msg = item
                    writer.add_message(
                        channel_ids[ch.id], msg.log_time, msg.data, msg.publish_time, msg.sequence
                    )
            writer.add_metadata(
                META_RECOVERY,
                {
                    "recovered_ns": str(time.time_ns()),
                    "original_bytes": str(src.stat().st_size),
                    "messages": str(res.messages),
                    "stopped_at": res.error or "",
                },
            )
            writer.finish()
            fh.flush()
            os.fsync(fh.fileno())
    except LogReadError as exc:
        tmp.unlink(missing_ok=True)
        dest = src.with_name(src.name + CORRUPT_SUFFIX)
        os.replace(src, dest)
        logger.warning("%s is not readable (%s): renamed to %s", src, exc, dest.name)
        return dest
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if keep_original:
        os.replace(src, src.with_name(src.name + CORRUPT_SUFFIX))
    os.replace(tmp, src)
    _fsync_dir(src.parent)
    logger.warning(
        "recovered %s: %d messages kept (%s)", src, res.messages, res.error or "complete"
    )
    return src


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def recover_dir(log_dir: str | os.PathLike[str], machine_id: str) -> list[Path]:
    """Recover every file of a machine that was not closed properly.

    Call it at start-up, before a new logger opens its file (the logger does by default).
    Left-over ``.recovering`` files of an interrupted recovery are removed.

    Parameters
    ----------
    log_dir : path-like
        Root log directory.
    machine_id : str
        The machine.

    Returns
    -------
    list of Path
        The files recovered (or renamed ``.corrupt``).
    """
    mdir = Path(log_dir) / machine_id
    if not mdir.is_dir():
        return []
    for stale in mdir.glob("*.mcap" + RECOVERING_SUFFIX):
        stale.unlink(missing_ok=True)
    done: list[Path] = []
    for path in sorted(mdir.glob("*.mcap")):
        if is_clean(path):
            continue
        try:
            done.append(recover_file(path))
        except OSError as exc:
            logger.error("cannot recover %s now (%s); it stays readable as it is", path, exc)
    return done
