"""The historian's row codecs: an indicator record to its ``records`` and ``health`` rows and
back, the records' select, the time range of a query and the staging table's filter."""

from __future__ import annotations

import math
from array import array
from collections.abc import Sequence
from typing import Any

from schemas.records import (
    INDICATOR_NAMES,
    BearingHealth,
    BearingIndicators,
    IndicatorRecord,
)

from .schema import RECORD_COLUMNS

#: The earliest and latest times a query may name (ns since the epoch, int64).
MIN_NS = -(2**63)
MAX_NS = 2**63 - 1


def exists_sql(staging: str, table: str, key: tuple[str, ...]) -> str:
    """SQL deleting the rows of ``staging`` whose ``key`` is already in ``table``."""
    cond = " AND ".join(f"t.{k} = {staging}.{k}" for k in key)
    return f"DELETE FROM {staging} WHERE EXISTS (SELECT 1 FROM {table} t WHERE {cond})"


def record_row(r: IndicatorRecord) -> tuple[Any, ...]:
    """A record's row of the ``records`` table (``RECORD_COLUMNS``; times in ns, SI units)."""
    ind = r.indicators
    return (
        r.machine,
        r.bearing,
        r.sensor,
        r.window_start_ns,
        r.window_s,
        r.rpm,
        r.first_seq,
        r.last_seq,
        r.monitor,
        r.version,
        ind.msb_se,
        ind.msb_coherence,
        ind.bpfo_envelope,
        ind.rms,
        ind.kurtosis,
        ind.crest_factor,
        ind.peak,
        ind.velocity_rms,
        ind.hf_energy,
    )


def health_row(r: IndicatorRecord, h: BearingHealth) -> tuple[Any, ...]:
    """A record's row of the ``health`` table (``HEALTH_COLUMNS``; RUL in s)."""
    return (
        r.machine,
        r.bearing,
        r.window_start_ns,
        h.state,
        h.health_index,
        h.rul_s,
        h.rul_low_s,
        h.rul_high_s,
        h.model_dump_json(),
    )


_N_REC = len(RECORD_COLUMNS)
_IND0 = RECORD_COLUMNS.index(INDICATOR_NAMES[0])


def record_of(row: Sequence[Any]) -> IndicatorRecord:
    """The record of a row read by :data:`SELECT_RECORDS` (its columns, then the health detail)."""
    ind = dict(zip(INDICATOR_NAMES, row[_IND0:_N_REC], strict=True))
    detail = row[_N_REC]
    return IndicatorRecord(
        machine=row[0],
        bearing=row[1],
        sensor=row[2],
        window_start_ns=int(row[3]),
        window_s=row[4],
        rpm=row[5],
        first_seq=int(row[6]),
        last_seq=int(row[7]),
        monitor=row[8],
        version=int(row[9]),
        indicators=BearingIndicators(**ind),
        health=None if detail is None else BearingHealth.model_validate_json(detail),
    )


#: The records joined with their health detail (read by :func:`record_of`).
SELECT_RECORDS = (
    f"SELECT {', '.join('r.' + c for c in RECORD_COLUMNS)}, h.detail FROM records r "
    "LEFT JOIN health h ON h.machine = r.machine AND h.bearing = r.bearing "
    "AND h.window_start_ns = r.window_start_ns"
)


def floats(values: Sequence[float | None]) -> array[float]:
    """Values as an array of doubles, None as NaN."""
    return array("d", [math.nan if v is None else v for v in values])


def time_range(start_ns: int | None, end_ns: int | None) -> tuple[int, int]:
    """A query's time range (ns since the epoch), an open end as the int64 limit."""
    lo = MIN_NS if start_ns is None else int(start_ns)
    hi = MAX_NS if end_ns is None else int(end_ns)
    return lo, hi
