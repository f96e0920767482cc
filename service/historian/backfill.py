"""Rebuild or backfill a historian from records read elsewhere (the MCAP logs, the ground
truth: ``clearmon historian import`` reads them with the storage package's readers)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from schemas.records import IndicatorRecord

from .errors import HistorianConfigError
from .model import Historian

#: Records per write of an import.
DEFAULT_IMPORT_BATCH = 5000


@dataclass
class ImportCounts:
    """Records read and records that were new (an import run twice stores nothing new)."""

    read: int = 0
    stored: int = 0

    def add(self, other: ImportCounts) -> None:
        """Add another count to this one."""
        self.read += other.read
        self.stored += other.stored


def import_records(
    historian: Historian,
    records: Iterable[IndicatorRecord],
    batch: int = DEFAULT_IMPORT_BATCH,
) -> ImportCounts:
    """Write ``records`` to ``historian`` in batches of ``batch``.

    Idempotent: records already stored are skipped (and not counted again in the rollups),
    so an import can be repeated, interrupted and resumed, or run over logs whose records a
    monitor also wrote live.

    Parameters
    ----------
    historian : Historian
        Where to write.
    records : iterable of IndicatorRecord
        In any order.
    batch : int
        Records per transaction (>= 1).

    Returns
    -------
    ImportCounts

    Raises
    ------
    HistorianConfigError
        If ``batch < 1``.
    HistorianUnavailable
        If the database fails; the batches written before stay written.
    """
    if batch < 1:
        raise HistorianConfigError("batch", "must be >= 1", batch)
    counts = ImportCounts()
    buf: list[IndicatorRecord] = []
    for rec in records:
        buf.append(rec)
        if len(buf) >= batch:
            counts.stored += historian.write(buf)
            counts.read += len(buf)
            buf = []
    if buf:
        counts.stored += historian.write(buf)
        counts.read += len(buf)
    return counts
