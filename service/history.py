"""The monitor's in-memory trend store: indicator records per bearing, queried by time range.

:class:`TrendHistory` keeps, per bearing, one point per ``(sensor, window start)`` (a record
seen twice, e.g. rebuilt from the logs and then replayed, is stored once), sorted by window
start, and answers trend queries: one indicator, a half-open time range
``[start_ns, end_ns)``, ``offset`` and ``limit``. :func:`parse_trend_query` validates the
parameters of a Zenoh query once, at the edge, and raises :class:`TrendQueryError` with a
message meant for the caller.

It is thread-safe: the monitor's worker adds records while Zenoh threads answer queries.
"""

from __future__ import annotations

import bisect
import json
import threading
from array import array
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from schemas.records import INDICATOR_NAMES, IndicatorRecord, TrendPoint, TrendReply

_NAN = float("nan")  # an absent value (velocity RMS of a sensor that is no accelerometer)

#: Default and largest number of points in one reply.
DEFAULT_LIMIT = 10_000
MAX_LIMIT = 1_000_000
#: Parameters a trend query may carry.
TREND_PARAMS: tuple[str, ...] = ("indicator", "start_ns", "end_ns", "limit", "offset", "sensor")
_I64 = 2**63


class TrendQueryError(ValueError):
    """A trend query's parameters are invalid (the message is returned to the caller)."""


@dataclass(frozen=True)
class TrendQuery:
    """A validated trend query."""

    indicator: str = "msb_se"
    start_ns: int | None = None
    end_ns: int | None = None
    limit: int = DEFAULT_LIMIT
    offset: int = 0
    sensor: str | None = None


def _int_param(params: Mapping[str, str], name: str, lo: int, hi: int) -> int | None:
    raw = params.get(name)
    if raw is None or raw == "":
        return None
    try:
        v = int(raw)
    except ValueError:
        raise TrendQueryError(f"{name} must be an integer, got {raw[:40]!r}") from None
    if not lo <= v <= hi:
        raise TrendQueryError(f"{name} must be in {lo}..{hi}, got {v}")
    return v


def parse_trend_query(params: Mapping[str, str]) -> TrendQuery:
    """Validate the parameters of a trend query.

    Parameters
    ----------
    params : mapping of str to str
        ``indicator`` (default ``msb_se``, one of :data:`schemas.records.INDICATOR_NAMES`),
        ``start_ns`` and ``end_ns`` (integers, ns since the epoch, half-open range),
        ``limit`` (1..1 000 000, default 10 000), ``offset`` (>= 0), ``sensor`` (optional).

    Raises
    ------
    TrendQueryError
        On an unknown parameter or indicator, a non-integer, a value out of range, or
        ``end_ns <= start_ns``.
    """
    unknown = sorted(set(params) - set(TREND_PARAMS))
    if unknown:
        raise TrendQueryError(
            f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(TREND_PARAMS)}"
        )
    indicator = params.get("indicator") or "msb_se"
    if indicator not in INDICATOR_NAMES:
        raise TrendQueryError(
            f"unknown indicator {indicator[:40]!r}; known: {', '.join(INDICATOR_NAMES)}"
        )
    start = _int_param(params, "start_ns", -_I64, _I64 - 1)
    end = _int_param(params, "end_ns", -_I64, _I64 - 1)
    if start is not None and end is not None and end <= start:
        raise TrendQueryError(f"end_ns ({end}) must be greater than start_ns ({start})")
    limit = _int_param(params, "limit", 1, MAX_LIMIT)
    offset = _int_param(params, "offset", 0, _I64 - 1)
    sensor = params.get("sensor") or None
    return TrendQuery(
        indicator=indicator,
        start_ns=start,
        end_ns=end,
        limit=DEFAULT_LIMIT if limit is None else limit,
        offset=0 if offset is None else offset,
        sensor=sensor,
    )


class _BearingSeries:
    """Points of one bearing in columns, sorted by ``(window_start_ns, sensor)``.

    One ``array`` per indicator (8 bytes a value), one of window starts and one of sensor
    numbers: 76 bytes a point, against ~400 as tuples of Python floats.
    """

    def __init__(self) -> None:
        self.t = array("q")
        self.sensor = array("I")  # index into self.sensors
        self.sensors: list[str] = []
        self._sensor_ix: dict[str, int] = {}
        self.cols = [array("d") for _ in INDICATOR_NAMES]

    def __len__(self) -> int:
        return len(self.t)

    def _ix(self, sensor: str) -> int:
        ix = self._sensor_ix.get(sensor)
        if ix is None:
            ix = self._sensor_ix[sensor] = len(self.sensors)
            self.sensors.append(sensor)
        return ix

    def add(self, rec: IndicatorRecord) -> bool:
        t, sensor = rec.window_start_ns, rec.sensor
        ind = rec.indicators
        vals = [_NAN if (v := getattr(ind, name)) is None else float(v) for name in INDICATOR_NAMES]
        n = len(self.t)
        names = self.sensors
        if n == 0 or t > self.t[-1] or (t == self.t[-1] and sensor > names[self.sensor[-1]]):
            self.t.append(t)  # the usual case: in time order
            self.sensor.append(self._ix(sensor))
            for col, v in zip(self.cols, vals, strict=True):
                col.append(v)
            return True
        i = bisect.bisect_left(self.t, t)
        while i < n and self.t[i] == t and names[self.sensor[i]] < sensor:
            i += 1
        if i < n and self.t[i] == t and names[self.sensor[i]] == sensor:
            return False
        self.t.insert(i, t)
        self.sensor.insert(i, self._ix(sensor))
        for col, v in zip(self.cols, vals, strict=True):
            col.insert(i, v)
        return True

    def trim(self, max_points: int) -> None:
        # drop the oldest in batches of 1 % (a front deletion moves the whole column)
        extra = len(self.t) - max_points
        if extra > max_points // 100:
            del self.t[:extra]
            del self.sensor[:extra]
            for col in self.cols:
                del col[:extra]


class TrendHistory:
    """Indicator trends per bearing, deduplicated by ``(sensor, window start)``.

    Parameters
    ----------
    machine : str
        Machine id (copied into replies).
    max_points : int, optional
        Most points kept per bearing; the oldest go first. Default: no limit.
    """

    def __init__(self, machine: str, max_points: int | None = None):
        self.machine = machine
        self.max_points = max_points
        self._series: dict[str, _BearingSeries] = {}
        self._lock = threading.Lock()

    def add(self, rec: IndicatorRecord) -> bool:
        """Store one record; return False if that point was already there."""
        with self._lock:
            series = self._series.setdefault(rec.bearing, _BearingSeries())
            added = series.add(rec)
            if added and self.max_points is not None:
                series.trim(self.max_points)
            return added

    def extend(self, records: Iterable[IndicatorRecord]) -> int:
        """Store many records; return how many were new."""
        return sum(1 for r in records if self.add(r))

    def bearings(self) -> list[str]:
        """Bearings with at least one point."""
        with self._lock:
            return sorted(self._series)

    def count(self, bearing: str | None = None) -> int:
        """Points of one bearing (or of all)."""
        with self._lock:
            if bearing is not None:
                s = self._series.get(bearing)
                return len(s) if s else 0
            return sum(len(s) for s in self._series.values())

    def query(self, bearing: str, q: TrendQuery) -> TrendReply:
        """Answer a trend query for one bearing (an unknown bearing has no points)."""
        total, pts = self._select(bearing, q)
        points = [TrendPoint(t_ns=t, value=v) for t, v in pts]
        return TrendReply(
            machine=self.machine, bearing=bearing, indicator=q.indicator, points=points, total=total
        )

    def query_json(self, bearing: str, q: TrendQuery) -> bytes:
        """:meth:`query` as :class:`~schemas.records.TrendReply` JSON, built without models
        (the hot path of the trend queryable). Values are finite by construction, except an
        absent velocity RMS, written as ``null``."""
        total, pts = self._select(bearing, q)
        body = ",".join(
            f'{{"t_ns":{t},"value":{v!r}}}' if v == v else f'{{"t_ns":{t},"value":null}}'
            for t, v in pts
        )
        head = json.dumps({"machine": self.machine, "bearing": bearing, "indicator": q.indicator})[
            :-1
        ]
        return f'{head},"points":[{body}],"total":{total}}}'.encode()

    def _select(self, bearing: str, q: TrendQuery) -> tuple[int, list[tuple[int, float]]]:
        col = INDICATOR_NAMES.index(q.indicator)
        with self._lock:
            s = self._series.get(bearing)
            if s is None:
                return 0, []
            t = s.t
            lo = 0 if q.start_ns is None else bisect.bisect_left(t, q.start_ns)
            hi = len(t) if q.end_ns is None else bisect.bisect_left(t, q.end_ns)
            values = s.cols[col]
            if q.sensor is None:
                total = hi - lo
                a = lo + min(q.offset, total)
                b = min(hi, a + q.limit)
                return total, list(zip(t[a:b], values[a:b], strict=True))
            ix = s._sensor_ix.get(q.sensor)
            matching = [] if ix is None else [i for i in range(lo, hi) if s.sensor[i] == ix]
            sel = matching[q.offset : q.offset + q.limit]
            return len(matching), [(t[i], values[i]) for i in sel]
