"""What the historian answers, and the :class:`Historian` protocol its stores implement."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from schemas.records import HEALTH_CODED_SERIES, HEALTH_SERIES, INDICATOR_NAMES, IndicatorRecord

#: Rollup resolutions kept by default (s): 1 min, 1 h, 1 day.
DEFAULT_RESOLUTIONS_S: tuple[int, ...] = (60, 3600, 86400)
#: Default point budget of a trend answer.
DEFAULT_MAX_POINTS = 1000
#: Series a trend may name: the indicators (one series per sensor), then the health series
#: and the coded health series (``state``, ``rul_source``; one per bearing).
SERIES: tuple[str, ...] = INDICATOR_NAMES + HEALTH_SERIES + HEALTH_CODED_SERIES
#: Resolution reported for a trend of raw windows (no rollup).
RAW = 0


@dataclass(frozen=True)
class TrendBucket:
    """One point of a trend answer.

    For raw windows (``resolution_s == 0``) ``t_ns`` is the window start and ``min``,
    ``mean`` and ``max`` are the window's value (``count`` 1, or 0 and None where the value
    is absent). For a rollup, ``t_ns`` is the bucket start and the values are the minimum,
    mean and maximum over the bucket's ``count`` windows (None when none had a value).
    """

    t_ns: int
    min: float | None
    mean: float | None
    max: float | None
    count: int


@dataclass(frozen=True)
class Trend:
    """A trend answer: the points of one series over a range, and how they were served.

    Attributes
    ----------
    resolution_s : int
        0 for raw windows, else the rollup's bucket length (s): the finest resolution whose
        number of points over the range fits ``max_points`` (the coarsest if none fits).
    points : tuple of TrendBucket
        Sorted by time. Rollup buckets are those overlapping ``[start_ns, end_ns)``.
    sensor : str or None
        The sensor whose series this is (None for the health series).
    sensors : tuple of str
        Sensors with a series of this bearing.
    """

    machine: str
    bearing: str
    series: str
    resolution_s: int
    points: tuple[TrendBucket, ...]
    sensor: str | None
    sensors: tuple[str, ...] = ()
    max_points: int | None = None


@dataclass(frozen=True)
class HealthSample:
    """A bearing's health after one window (times in ns since the epoch, RUL in s)."""

    t_ns: int
    state: str
    health_index: float | None
    rul_s: float | None
    rul_low_s: float | None
    rul_high_s: float | None


@dataclass(frozen=True)
class StateChange:
    """A change of a bearing's health state at window start ``t_ns`` (``from_state`` is None
    for the bearing's first window)."""

    t_ns: int
    from_state: str | None
    to_state: str


@dataclass(frozen=True)
class BearingKey:
    """A bearing of a machine."""

    machine: str
    bearing: str


@runtime_checkable
class Historian(Protocol):
    """Indicator records, health and state changes of many monitors, with rollups.

    Writers call :meth:`write` with batches of records; readers ask trends, health series,
    state changes and the latest records. Every method may raise
    :class:`~service.historian.errors.HistorianUnavailable` when the database is down;
    :class:`~service.historian.buffered.BufferedHistorianWriter` keeps a writer going then.
    """

    def write(self, records: Iterable[IndicatorRecord]) -> int:
        """Store records (idempotent: a record already stored is skipped); return how many
        were new."""
        ...

    def flush(self) -> None:
        """Make every accepted record durable."""
        ...

    def close(self) -> None:
        """Release the connection (idempotent)."""
        ...

    def trend(
        self,
        machine: str,
        bearing: str,
        series: str = "msb_se",
        start_ns: int | None = None,
        end_ns: int | None = None,
        max_points: int | None = DEFAULT_MAX_POINTS,
        sensor: str | None = None,
    ) -> Trend:
        """One series over ``[start_ns, end_ns)``, raw or rolled up to fit ``max_points``."""
        ...

    def health_series(
        self,
        machine: str,
        bearing: str,
        start_ns: int | None = None,
        end_ns: int | None = None,
        limit: int | None = None,
    ) -> list[HealthSample]:
        """The bearing's health per window over ``[start_ns, end_ns)``."""
        ...

    def state_changes(
        self, machine: str, bearing: str, start_ns: int | None = None, end_ns: int | None = None
    ) -> list[StateChange]:
        """The bearing's health state changes over ``[start_ns, end_ns)``."""
        ...

    def latest(self, machine: str | None = None) -> list[IndicatorRecord]:
        """The latest record of every bearing (of one machine, or of all)."""
        ...

    def prune(self, before_ns: int, machine: str | None = None) -> dict[str, int]:
        """Delete the windows older than ``before_ns`` (ns), and the rollup buckets that end
        by then; return the rows deleted per table."""
        ...

    def records(
        self,
        machine: str,
        bearing: str | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[IndicatorRecord]:
        """Stored records over ``[start_ns, end_ns)``, by (window start, bearing, sensor)."""
        ...

    def bearings(self, machine: str | None = None) -> list[BearingKey]:
        """Bearings with at least one record."""
        ...
