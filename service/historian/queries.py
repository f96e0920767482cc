"""The queries of :class:`~service.historian.sql.SqlHistorian` (:class:`HistorianQueries`, a
mixin on its connection): bearings and sensors, latest records, records, the health series,
state changes, a trend within a point budget (raw windows or a rollup), a whole series and
the history columns a monitor loads at restart."""

from __future__ import annotations

import threading
from array import array
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any

from schemas.records import (
    HEALTH_CODED_SERIES,
    HEALTH_SERIES,
    HEALTH_STATES,
    INDICATOR_NAMES,
    RUL_SOURCES,
    IndicatorRecord,
)

from .errors import HistorianConfigError
from .model import (
    DEFAULT_MAX_POINTS,
    RAW,
    SERIES,
    BearingKey,
    HealthSample,
    StateChange,
    Trend,
    TrendBucket,
)
from .rows import MIN_NS, SELECT_RECORDS, floats, record_of, time_range
from .schema import HEALTH_KEY, RECORD_COLUMNS, RECORD_KEY

if TYPE_CHECKING:
    from .sql import Backend

#: The historian's tables and their keys.
TABLE_KEYS: dict[str, tuple[str, ...]] = {
    "records": RECORD_KEY,
    "health": HEALTH_KEY,
    "rollups": ("machine", "bearing", "sensor", "resolution_s", "bucket_ns"),
    "health_rollups": ("machine", "bearing", "resolution_s", "bucket_ns"),
    "state_changes": HEALTH_KEY,
    "latest": ("machine", "bearing", "sensor"),
}
#: Records per page of :meth:`SqlHistorian.records`.
PAGE = 10_000


class HistorianQueries:
    """The read side of :class:`~service.historian.sql.SqlHistorian`, which provides the
    connection: its backend, its lock and :meth:`~service.historian.sql.SqlHistorian._guard`
    (the lock held, errors turned into :class:`~service.historian.errors.HistorianUnavailable`)."""

    _backend: Backend
    _lock: threading.Lock
    _guard: Callable[..., Any]
    resolutions_s: tuple[int, ...]

    def table_rows(self, table: str) -> list[tuple[Any, ...]]:
        """Every row of one of the historian's tables (:data:`TABLE_KEYS`), in key order: for
        checks (two historians hold the same data) and tests."""
        if table not in TABLE_KEYS:
            raise HistorianConfigError("table", f"must be one of {', '.join(TABLE_KEYS)}", table)
        return self._query(f"SELECT * FROM {table} ORDER BY {', '.join(TABLE_KEYS[table])}")

    def _query(self, text: str, params: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        b = self._backend
        with self._lock:
            rows: list[tuple[Any, ...]] = self._guard(b.execute, text, params)
        return rows

    def bearings(self, machine: str | None = None) -> list[BearingKey]:
        """Bearings with at least one record, sorted (of one machine, or of all)."""
        if machine is None:
            rows = self._query("SELECT DISTINCT machine, bearing FROM latest ORDER BY 1, 2")
        else:
            rows = self._query(
                "SELECT DISTINCT machine, bearing FROM latest WHERE machine = ? ORDER BY 1, 2",
                (machine,),
            )
        return [BearingKey(m, b) for m, b in rows]

    def sensors(self, machine: str, bearing: str) -> list[str]:
        """Sensors with records of a bearing, sorted."""
        rows = self._query(
            "SELECT sensor FROM latest WHERE machine = ? AND bearing = ? ORDER BY sensor",
            (machine, bearing),
        )
        return [s for (s,) in rows]

    def latest(self, machine: str | None = None) -> list[IndicatorRecord]:
        """The latest record (by window start; on a tie, the first sensor in sorted order) of
        every bearing, sorted by (machine, bearing): with its health, what a restarted
        monitor resumes from."""
        where, params = ("", ()) if machine is None else (" AND l.machine = ?", (machine,))
        # driven from the small table ``latest`` (CROSS JOIN: SQLite keeps this join order)
        rows = self._query(
            f"SELECT {', '.join('r.' + c for c in RECORD_COLUMNS)}, h.detail FROM latest l "
            "CROSS JOIN records r LEFT JOIN health h ON h.machine = r.machine AND "
            "h.bearing = r.bearing AND h.window_start_ns = r.window_start_ns "
            "WHERE r.machine = l.machine AND r.bearing = l.bearing AND r.sensor = l.sensor "
            f"AND r.window_start_ns = l.window_start_ns{where} "
            "ORDER BY r.machine, r.bearing, r.window_start_ns DESC, r.sensor",
            params,
        )
        out: dict[tuple[str, str], IndicatorRecord] = {}
        for row in rows:
            out.setdefault((row[0], row[1]), record_of(row))
        return list(out.values())

    def records(
        self,
        machine: str,
        bearing: str | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[IndicatorRecord]:
        """Stored records of a machine (or one bearing) over ``[start_ns, end_ns)``.

        Yields
        ------
        IndicatorRecord
            Sorted by (bearing, sensor, window start), read in pages of :data:`PAGE`.
        """
        lo, hi = time_range(start_ns, end_ns)
        after: tuple[str, str, int] = ("", "", MIN_NS)
        bsel = "" if bearing is None else " AND r.bearing = ?"
        bpar: tuple[str, ...] = () if bearing is None else (bearing,)
        while True:
            rows = self._query(
                f"{SELECT_RECORDS} WHERE r.machine = ?{bsel} AND r.window_start_ns >= ? "
                "AND r.window_start_ns < ? AND (r.bearing, r.sensor, r.window_start_ns) > "
                f"(?, ?, ?) ORDER BY r.bearing, r.sensor, r.window_start_ns LIMIT {PAGE}",
                (machine, *bpar, lo, hi, *after),
            )
            for row in rows:
                yield record_of(row)
            if len(rows) < PAGE:
                return
            after = (rows[-1][1], rows[-1][2], int(rows[-1][3]))

    def health_series(
        self,
        machine: str,
        bearing: str,
        start_ns: int | None = None,
        end_ns: int | None = None,
        limit: int | None = None,
    ) -> list[HealthSample]:
        """The bearing's health per window over ``[start_ns, end_ns)``, oldest first (at most
        ``limit`` windows, from the start)."""
        lo, hi = time_range(start_ns, end_ns)
        lim = "" if limit is None else f" LIMIT {int(limit)}"
        rows = self._query(
            f"SELECT window_start_ns, state, {', '.join(HEALTH_SERIES)} FROM health "
            "WHERE machine = ? AND bearing = ? AND window_start_ns >= ? AND window_start_ns < ? "
            f"ORDER BY window_start_ns{lim}",
            (machine, bearing, lo, hi),
        )
        return [HealthSample(int(t), s, *vals) for t, s, *vals in rows]

    def state_changes(
        self, machine: str, bearing: str, start_ns: int | None = None, end_ns: int | None = None
    ) -> list[StateChange]:
        """The bearing's state changes over ``[start_ns, end_ns)``, oldest first (the first
        window of a bearing counts as a change from None)."""
        lo, hi = time_range(start_ns, end_ns)
        rows = self._query(
            "SELECT window_start_ns, from_state, to_state FROM state_changes "
            "WHERE machine = ? AND bearing = ? AND window_start_ns >= ? AND window_start_ns < ? "
            "ORDER BY window_start_ns",
            (machine, bearing, lo, hi),
        )
        return [StateChange(int(t), f, s) for t, f, s in rows]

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
        """One series of a bearing over ``[start_ns, end_ns)`` within a point budget.

        Parameters
        ----------
        machine, bearing : str
            The bearing.
        series : str
            An indicator (one series per sensor), a health series or a coded health series
            (``state``: 0 learning .. 3 alarm; ``rul_source``: 0 prior, 1 model) (:data:`SERIES`).
        start_ns, end_ns : int, optional
            Half-open range of window starts (ns since the epoch); default: everything.
        max_points : int, optional
            Point budget: raw windows when they fit, else the finest rollup whose number of
            buckets over the range fits (the coarsest if none does). None: always raw. The
            coded series have no rollup table: at the resolution the health series would be
            served at, their buckets are computed from the windows in the range (a cost that
            grows with the range).
        sensor : str, optional
            Indicators only; default the bearing's first sensor in sorted order.

        Returns
        -------
        Trend
            ``resolution_s`` says what was served (0: raw windows); rollup points carry the
            min, mean and max of their bucket, so a spike is never averaged away.

        Raises
        ------
        HistorianConfigError
            An unknown series, ``max_points < 1``, ``end_ns <= start_ns`` or a sensor with a
            health series.
        """
        if series not in SERIES:
            raise HistorianConfigError("series", f"must be one of {', '.join(SERIES)}", series)
        if max_points is not None and max_points < 1:
            raise HistorianConfigError("max_points", "must be >= 1", max_points)
        lo, hi = time_range(start_ns, end_ns)
        if hi <= lo:
            raise HistorianConfigError("end_ns", f"must be greater than start_ns ({lo})", hi)
        coded = series in HEALTH_CODED_SERIES
        health = series in HEALTH_SERIES or coded
        if health and sensor is not None:
            raise HistorianConfigError(
                "sensor", "the health series are one per bearing: give no sensor", sensor
            )
        sensors = tuple(self.sensors(machine, bearing))
        if not health and sensor is None:
            sensor = sensors[0] if sensors else None
        if not health and sensor is None:
            return Trend(machine, bearing, series, RAW, (), None, sensors, max_points)
        kpar: tuple[str, ...]
        if health:
            raw_t, roll_t = "health", "health_rollups"
            key, kpar = "machine = ? AND bearing = ?", (machine, bearing)
        else:
            assert sensor is not None
            raw_t, roll_t = "records", "rollups"
            key, kpar = "machine = ? AND bearing = ? AND sensor = ?", (machine, bearing, sensor)
        raw_sql = f"FROM {raw_t} WHERE {key} AND window_start_ns >= ? AND window_start_ns < ?"
        with self._lock:
            chosen: int | None = None
            if max_points is None or self._fits(raw_sql, (*kpar, lo, hi), max_points):
                chosen = RAW
            else:
                for res in self.resolutions_s:
                    if self._fits(
                        self._roll_where(roll_t, key), self._roll_par(kpar, res, lo, hi), max_points
                    ):
                        chosen = res
                        break
                if chosen is None:
                    chosen = self.resolutions_s[-1]
            value = self._code_sql(series) if coded else series
            if chosen == RAW:
                rows = self._guard(
                    self._backend.execute,
                    f"SELECT window_start_ns, {value} {raw_sql} ORDER BY window_start_ns",
                    (*kpar, lo, hi),
                )
                pts = tuple(
                    TrendBucket(int(t), f, f, f, 0 if v is None else 1)
                    for t, v in rows
                    for f in (None if v is None else float(v),)
                )
            elif coded:  # no rollup of codes: the health windows grouped into the buckets
                step = chosen * 10**9
                ((t_min,),) = self._guard(
                    self._backend.execute, f"SELECT MIN(window_start_ns) {raw_sql}", (*kpar, lo, hi)
                )
                first = (int(t_min if t_min is not None else lo) // step) * step
                rows = self._guard(
                    self._backend.execute,
                    f"SELECT (window_start_ns - ?) / ?, COUNT({value}), SUM({value}), "
                    f"MIN({value}), MAX({value}) {raw_sql} GROUP BY 1 ORDER BY 1",
                    (first, step, *kpar, lo, hi),
                )
                pts = tuple(
                    TrendBucket(
                        first + int(k) * step,
                        None if mn is None else float(mn),
                        None if not n else float(sm) / n,
                        None if mx is None else float(mx),
                        int(n),
                    )
                    for k, n, sm, mn, mx in rows
                )
            else:
                rows = self._guard(
                    self._backend.execute,
                    f"SELECT bucket_ns, {series}_n, {series}_sum, {series}_min, {series}_max "
                    f"{self._roll_where(roll_t, key)} ORDER BY bucket_ns",
                    self._roll_par(kpar, chosen, lo, hi),
                )
                pts = tuple(
                    TrendBucket(int(t), mn, None if not n else s / n, mx, int(n))
                    for t, n, s, mn, mx in rows
                )
        return Trend(machine, bearing, series, chosen, pts, sensor, sensors, max_points)

    def _code_sql(self, series: str) -> str:
        """SQL of a coded health series' value per window (``HEALTH_CODED_SERIES``): the state
        (0 learning .. 3 alarm) or the RUL's source (0 prior, 1 model, NULL without a RUL)."""
        if series == "state":
            col, names = "state", HEALTH_STATES
        else:
            col, names = self._backend.json_text("detail", "rul_source"), RUL_SOURCES
        cases = " ".join(f"WHEN '{n}' THEN {i}" for i, n in enumerate(names))
        return f"(CASE {col} {cases} END)"

    def series_values(
        self,
        machine: str,
        bearing: str,
        series: str,
        last: int | None = None,
        sensor: str | None = None,
    ) -> tuple[list[tuple[int, float | None]], int]:
        """The raw windows of one series, the latest ``last`` of them (oldest first), and how
        many windows the series has in all.

        Parameters
        ----------
        machine, bearing : str
            The bearing.
        series : str
            An indicator, a health series or a coded health series (:data:`SERIES`).
        last : int, optional
            Most windows returned (the latest); None: every window.
        sensor : str, optional
            Indicators only; default the bearing's first sensor in sorted order.

        Returns
        -------
        list of (int, float or None), int
            ``(window start in ns, value)`` pairs, and the number of windows of the series.
        """
        if series not in SERIES:
            raise HistorianConfigError("series", f"must be one of {', '.join(SERIES)}", series)
        coded = series in HEALTH_CODED_SERIES
        kpar: tuple[str, ...]
        if coded or series in HEALTH_SERIES:
            table, key, kpar = "health", "machine = ? AND bearing = ?", (machine, bearing)
        else:
            if sensor is None:
                sensors = self.sensors(machine, bearing)
                if not sensors:
                    return [], 0
                sensor = sensors[0]
            table = "records"
            key, kpar = "machine = ? AND bearing = ? AND sensor = ?", (machine, bearing, sensor)
        value = self._code_sql(series) if coded else series
        lim = "" if last is None else f" LIMIT {max(0, int(last))}"
        rows = self._query(
            f"SELECT window_start_ns, {value} FROM {table} WHERE {key} "
            f"ORDER BY window_start_ns DESC{lim}",
            kpar,
        )
        ((total,),) = self._query(f"SELECT COUNT(*) FROM {table} WHERE {key}", kpar)
        return [(int(t), None if v is None else float(v)) for t, v in reversed(rows)], int(total)

    def records_at(self, machine: str, bearing: str, t_ns: int) -> list[IndicatorRecord]:
        """The bearing's records of the window starting at ``t_ns``, by sensor."""
        rows = self._query(
            f"{SELECT_RECORDS} WHERE r.machine = ? AND r.bearing = ? AND r.window_start_ns = ? "
            "ORDER BY r.sensor",
            (machine, bearing, int(t_ns)),
        )
        return [record_of(row) for row in rows]

    def history_columns(
        self, machine: str, bearing: str, start_ns: int | None = None
    ) -> tuple[dict[str, tuple[array[int], list[array[float]]]], array[int], list[array[Any]]]:
        """A bearing's stored series from ``start_ns`` on, as columns (a monitor's restart:
        :meth:`~service.history.TrendHistory.load_columns`), without building a record each.

        Returns
        -------
        sensors : dict
            Per sensor the window starts (``array('q')``) and one ``array('d')`` per
            indicator (NaN where absent).
        health_t : array
            The health windows' starts.
        health : list of array
            One ``array('d')`` per health series (NaN where absent), then the codes of the
            state and the RUL's source (``array('b')``, -1 where absent).
        """
        lo, hi = time_range(start_ns, None)
        rows = self._query(
            f"SELECT sensor, window_start_ns, {', '.join(INDICATOR_NAMES)} FROM records "
            "WHERE machine = ? AND bearing = ? AND window_start_ns >= ? AND window_start_ns < ? "
            "ORDER BY sensor, window_start_ns",
            (machine, bearing, lo, hi),
        )
        sensors: dict[str, tuple[array[int], list[array[float]]]] = {}
        i = 0
        while i < len(rows):
            j = i
            while j < len(rows) and rows[j][0] == rows[i][0]:
                j += 1
            cols = list(zip(*rows[i:j], strict=True))
            sensors[rows[i][0]] = (array("q", cols[1]), [floats(c) for c in cols[2:]])
            i = j
        codes = ", ".join(f"COALESCE({self._code_sql(c)}, -1)" for c in HEALTH_CODED_SERIES)
        hrows = self._query(
            f"SELECT window_start_ns, {', '.join(HEALTH_SERIES)}, {codes} FROM health "
            "WHERE machine = ? AND bearing = ? AND window_start_ns >= ? AND window_start_ns < ? "
            "ORDER BY window_start_ns",
            (machine, bearing, lo, hi),
        )
        n = 1 + len(HEALTH_SERIES)
        hcols = list(zip(*hrows, strict=True)) if hrows else [()] * (n + len(HEALTH_CODED_SERIES))
        health: list[array[Any]] = [floats(c) for c in hcols[1:n]]
        health += [array("b", c) for c in hcols[n:]]
        return sensors, array("q", hcols[0]), health

    @staticmethod
    def _roll_where(table: str, key: str) -> str:
        return f"FROM {table} WHERE {key} AND resolution_s = ? AND bucket_ns >= ? AND bucket_ns < ?"

    @staticmethod
    def _roll_par(kpar: tuple[Any, ...], res: int, lo: int, hi: int) -> tuple[Any, ...]:
        r = res * 10**9
        first = max(lo - lo % r, MIN_NS)  # the bucket holding lo (floor)
        return (*kpar, res, first, hi)

    def _fits(self, where_sql: str, params: Sequence[Any], budget: int) -> bool:
        """Whether at most ``budget`` rows match (reads at most ``budget + 1``)."""
        b = self._backend
        ((n,),) = self._guard(
            b.execute,
            f"SELECT COUNT(*) FROM (SELECT 1 {where_sql} LIMIT {int(budget) + 1}) AS s",
            params,
        )
        return int(n) <= budget
