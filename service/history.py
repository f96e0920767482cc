"""The monitor's in-memory trend store: indicator records per bearing, queried by time range.

:class:`TrendHistory` keeps, per bearing,

- one indicator series per sensor that watches it (FEMTO: ``horiz`` and ``vert``), one point
  per window start (a record seen twice, e.g. rebuilt from the logs and then replayed, is
  stored once);
- one health series (:data:`~schemas.records.HEALTH_SERIES`: health index, median RUL and its
  10-90 % band) with one point per window, from the records' ``health`` (every record of a
  window carries the same health, so the first one of the window is kept), and with it the
  coded series of :data:`~schemas.records.HEALTH_CODED_SERIES` (the state and the RUL's
  source as codes, one byte each);
- the bearing's latest record (the current health, served with the health series),

sorted by window start, and answers trend queries: one series, a half-open time range
``[start_ns, end_ns)``, ``offset``, ``limit`` and, for indicators, ``sensor`` (default: the
bearing's first sensor in sorted order; the reply names it and lists the others).
:func:`parse_trend_query` validates the parameters of a Zenoh query once, at the edge, and
raises :class:`TrendQueryError` with a message meant for the caller.

It is thread-safe: the monitor's worker adds records while Zenoh threads answer queries.
"""

from __future__ import annotations

import bisect
import json
import threading
from array import array
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from schemas.records import (
    HEALTH_CODED_SERIES,
    HEALTH_SERIES,
    HEALTH_STATES,
    INDICATOR_NAMES,
    RUL_SOURCES,
    IndicatorRecord,
    TrendPoint,
    TrendReply,
)

_NAN = float("nan")  # an absent value (velocity RMS of a sensor that is no accelerometer)

#: Default and largest number of points in one reply.
DEFAULT_LIMIT = 10_000
MAX_LIMIT = 1_000_000
#: Parameters a trend query may carry.
TREND_PARAMS: tuple[str, ...] = ("indicator", "start_ns", "end_ns", "limit", "offset", "sensor")
_I64 = 2**63
#: Series a trend query may name: the indicators (per sensor), then the health series and the
#: coded health series (one per bearing).
TREND_SERIES: tuple[str, ...] = INDICATOR_NAMES + HEALTH_SERIES + HEALTH_CODED_SERIES
#: The series of one point per bearing and window (no sensor).
BEARING_SERIES: tuple[str, ...] = HEALTH_SERIES + HEALTH_CODED_SERIES
_NO_CODE = -1  # a coded value that is absent (no RUL: no source)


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
        ``indicator`` (default ``msb_se``, one of :data:`TREND_SERIES`: an indicator, a
        health series or a coded health series), ``start_ns`` and ``end_ns`` (integers, ns
        since the epoch, half-open range), ``limit`` (1..1 000 000, default 10 000),
        ``offset`` (>= 0), ``sensor`` (optional, indicators only).

    Raises
    ------
    TrendQueryError
        On an unknown parameter or indicator, a non-integer, a value out of range,
        ``end_ns <= start_ns``, or a sensor given with a health series.
    """
    unknown = sorted(set(params) - set(TREND_PARAMS))
    if unknown:
        raise TrendQueryError(
            f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(TREND_PARAMS)}"
        )
    indicator = params.get("indicator") or "msb_se"
    if indicator not in TREND_SERIES:
        raise TrendQueryError(
            f"unknown indicator {indicator[:40]!r}; known: {', '.join(TREND_SERIES)}"
        )
    start = _int_param(params, "start_ns", -_I64, _I64 - 1)
    end = _int_param(params, "end_ns", -_I64, _I64 - 1)
    if start is not None and end is not None and end <= start:
        raise TrendQueryError(f"end_ns ({end}) must be greater than start_ns ({start})")
    limit = _int_param(params, "limit", 1, MAX_LIMIT)
    offset = _int_param(params, "offset", 0, _I64 - 1)
    sensor = params.get("sensor") or None
    if sensor is not None and indicator in BEARING_SERIES:
        raise TrendQueryError(
            f"{indicator} is one series per bearing (every sensor's record of a window carries "
            "the same health): give no sensor"
        )
    return TrendQuery(
        indicator=indicator,
        start_ns=start,
        end_ns=end,
        limit=DEFAULT_LIMIT if limit is None else limit,
        offset=0 if offset is None else offset,
        sensor=sensor,
    )


class _Columns:
    """Points of one series in columns sorted by window start, one point per start.

    One ``array`` of window starts and one per value (8 bytes each): 72 bytes a point for the
    eight indicators, against ~400 as tuples of Python floats.
    """

    def __init__(self, n_cols: int, n_codes: int = 0) -> None:
        self.t = array("q")
        # values, then small integer codes (state, RUL source): one byte a point, -1 absent
        self.cols: list[array[Any]] = [array("d") for _ in range(n_cols)]
        self.cols += [array("b") for _ in range(n_codes)]

    def __len__(self) -> int:
        return len(self.t)

    def add(self, t: int, vals: list[float]) -> bool:
        if not self.t or t > self.t[-1]:  # the usual case: in time order
            self.t.append(t)
            for col, v in zip(self.cols, vals, strict=True):
                col.append(v)
            return True
        i = bisect.bisect_left(self.t, t)
        if i < len(self.t) and self.t[i] == t:
            return False
        self.t.insert(i, t)
        for col, v in zip(self.cols, vals, strict=True):
            col.insert(i, v)
        return True

    def drop_oldest(self, n: int) -> None:
        if n > 0:
            del self.t[:n]
            for col in self.cols:
                del col[:n]


def _value(v: float | None) -> float:
    return _NAN if v is None else float(v)


class _Bearing:
    """One bearing: an indicator series per sensor, one health series, the latest record."""

    def __init__(self) -> None:
        self.sensors: dict[str, _Columns] = {}
        self.health = _Columns(len(HEALTH_SERIES), len(HEALTH_CODED_SERIES))
        self.latest: IndicatorRecord | None = None

    def __len__(self) -> int:
        return sum(len(s) for s in self.sensors.values())

    def add(self, rec: IndicatorRecord) -> bool:
        t = rec.window_start_ns
        if self.latest is None or t >= self.latest.window_start_ns:
            self.latest = rec
        h = rec.health
        if h is not None:
            self.health.add(
                t,
                [
                    _value(h.health_index),
                    _value(h.rul_s),
                    _value(h.rul_low_s),
                    _value(h.rul_high_s),
                    HEALTH_STATES.index(h.state),
                    _NO_CODE if h.rul_source is None else RUL_SOURCES.index(h.rul_source),
                ],
            )
        series = self.sensors.get(rec.sensor)
        if series is None:
            series = self.sensors[rec.sensor] = _Columns(len(INDICATOR_NAMES))
            self.sensors = dict(sorted(self.sensors.items()))
        ind = rec.indicators
        return series.add(t, [_value(getattr(ind, name)) for name in INDICATOR_NAMES])

    def trim(self, max_points: int) -> None:
        # Drop the oldest points in batches of 1 % (a front deletion moves whole columns),
        # counted over the bearing's sensors, oldest first by (window start, sensor).
        extra = len(self) - max_points
        if extra > max_points // 100:
            series = list(self.sensors.values())
            cut = [0] * len(series)
            for _ in range(extra):
                k = min(
                    (j for j, s in enumerate(series) if cut[j] < len(s)),
                    key=lambda j: series[j].t[cut[j]],
                )
                cut[k] += 1
            for s, n in zip(series, cut, strict=True):
                s.drop_oldest(n)
        extra = len(self.health) - max_points
        if extra > max_points // 100:
            self.health.drop_oldest(extra)


class TrendHistory:
    """Indicator trends per bearing and sensor, and health trends per bearing.

    Parameters
    ----------
    machine : str
        Machine id (copied into replies).
    max_points : int, optional
        Most indicator points kept per bearing (over its sensors), and most health points;
        the oldest go first. Default: no limit.
    """

    def __init__(self, machine: str, max_points: int | None = None):
        self.machine = machine
        self.max_points = max_points
        self._series: dict[str, _Bearing] = {}
        self._lock = threading.Lock()

    def add(self, rec: IndicatorRecord) -> bool:
        """Store one record; return False if its indicator point was already there."""
        with self._lock:
            series = self._series.setdefault(rec.bearing, _Bearing())
            added = series.add(rec)
            if self.max_points is not None:
                series.trim(self.max_points)
            return added

    def extend(self, records: Iterable[IndicatorRecord]) -> int:
        """Store many records; return how many were new."""
        return sum(1 for r in records if self.add(r))

    def load_columns(
        self,
        bearing: str,
        sensors: Mapping[str, tuple[array[int], list[array[float]]]],
        health_t: array[int],
        health: list[array[Any]],
        latest: IndicatorRecord | None,
    ) -> int:
        """Load a bearing's whole series at once (a restart from the historian), in place of
        one :meth:`add` per record; only into a bearing that holds nothing yet.

        Parameters
        ----------
        bearing : str
            The bearing.
        sensors : mapping
            Per sensor the window starts (ns, ``array('q')``, increasing, unique) and one
            ``array('d')`` per indicator of :data:`INDICATOR_NAMES` (NaN where absent).
        health_t : array
            Window starts of the health series (ns, increasing, unique).
        health : list of array
            One ``array('d')`` per :data:`HEALTH_SERIES` (NaN where absent), then the codes
            ``array('b')`` of :data:`HEALTH_CODED_SERIES` (-1 where absent).
        latest : IndicatorRecord or None
            The bearing's latest record (its health is the bearing's health now).

        Returns
        -------
        int
            Indicator points loaded.

        Raises
        ------
        ValueError
            If the bearing already has points, or a column's length differs from its times.
        """
        n_h = len(HEALTH_SERIES) + len(HEALTH_CODED_SERIES)
        if len(health) != n_h or any(len(c) != len(health_t) for c in health):
            raise ValueError(f"health: {n_h} columns of {len(health_t)} values expected")
        for sensor, (t, cols) in sensors.items():
            if len(cols) != len(INDICATOR_NAMES) or any(len(c) != len(t) for c in cols):
                raise ValueError(
                    f"sensor {sensor}: {len(INDICATOR_NAMES)} columns of {len(t)} values expected"
                )
        with self._lock:
            if self._series.get(bearing):
                raise ValueError(f"bearing {bearing} already holds points")
            b = self._series[bearing] = _Bearing()
            for sensor in sorted(sensors):
                t, cols = sensors[sensor]
                c = b.sensors[sensor] = _Columns(len(INDICATOR_NAMES))
                c.t, c.cols = t, list(cols)
            b.health.t, b.health.cols = health_t, list(health)
            b.latest = latest
            n = len(b)
            if self.max_points is not None:
                b.trim(self.max_points)
            return n

    def bearings(self) -> list[str]:
        """Bearings with at least one point."""
        with self._lock:
            return sorted(self._series)

    def sensors(self, bearing: str) -> list[str]:
        """Sensors with an indicator series of ``bearing``, sorted."""
        with self._lock:
            s = self._series.get(bearing)
            return list(s.sensors) if s else []

    def count(self, bearing: str | None = None) -> int:
        """Indicator points of one bearing (over its sensors), or of all."""
        with self._lock:
            if bearing is not None:
                s = self._series.get(bearing)
                return len(s) if s else 0
            return sum(len(s) for s in self._series.values())

    def latest(self, bearing: str) -> IndicatorRecord | None:
        """The bearing's latest record (by window start), whose ``health`` is its health now."""
        with self._lock:
            s = self._series.get(bearing)
            return s.latest if s else None

    def query(self, bearing: str, q: TrendQuery) -> TrendReply:
        """Answer a trend query for one bearing (an unknown bearing has no points)."""
        total, pts, sensor, sensors, latest = self._select(bearing, q)
        points = [TrendPoint(t_ns=t, value=v) for t, v in pts]
        return TrendReply(
            machine=self.machine,
            bearing=bearing,
            indicator=q.indicator,
            points=points,
            total=total,
            sensor=sensor,
            sensors=sensors,
            latest=latest,
        )

    def query_json(self, bearing: str, q: TrendQuery) -> bytes:
        """:meth:`query` as :class:`~schemas.records.TrendReply` JSON, built without models
        (the hot path of the trend queryable). Values are finite by construction, except an
        absent value (velocity RMS of a sensor that is no accelerometer, a health value not
        known yet), written as ``null``."""
        total, pts, sensor, sensors, latest = self._select(bearing, q)
        body = ",".join(
            f'{{"t_ns":{t},"value":{v!r}}}' if v == v else f'{{"t_ns":{t},"value":null}}'
            for t, v in pts
        )
        head = json.dumps({"machine": self.machine, "bearing": bearing, "indicator": q.indicator})[
            :-1
        ]
        tail = json.dumps({"sensor": sensor, "sensors": sensors})[1:-1]
        rec = "null" if latest is None else latest.model_dump_json()
        return f'{head},"points":[{body}],"total":{total},{tail},"latest":{rec}}}'.encode()

    def _select(
        self, bearing: str, q: TrendQuery
    ) -> tuple[int, list[tuple[int, float]], str | None, list[str], IndicatorRecord | None]:
        """``(total, points, sensor, sensors, latest)`` of a query."""
        with self._lock:
            b = self._series.get(bearing)
            if b is None:
                return 0, [], None, [], None
            sensors = list(b.sensors)
            if q.indicator in BEARING_SERIES:
                series: _Columns | None = b.health
                col = BEARING_SERIES.index(q.indicator)
                sensor, latest = None, b.latest
            else:
                sensor = q.sensor if q.sensor is not None else (sensors[0] if sensors else None)
                series = b.sensors.get(sensor) if sensor is not None else None
                col = INDICATOR_NAMES.index(q.indicator)
                latest = None
            if series is None:
                return 0, [], sensor, sensors, latest
            t = series.t
            lo = 0 if q.start_ns is None else bisect.bisect_left(t, q.start_ns)
            hi = len(t) if q.end_ns is None else bisect.bisect_left(t, q.end_ns)
            values = series.cols[col]
            total = max(hi - lo, 0)
            a = lo + min(q.offset, total)
            b_end = min(hi, a + q.limit)
            vals: list[float] = values[a:b_end].tolist()
            if values.typecode == "b":  # a code: a number, NaN (null) when absent
                vals = [float(v) if v >= 0 else _NAN for v in vals]
            return (
                total,
                list(zip(t[a:b_end], vals, strict=True)),
                sensor,
                sensors,
                latest,
            )
