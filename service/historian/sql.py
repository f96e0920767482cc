""":class:`SqlHistorian`: the historian on SQLite or PostgreSQL, the same SQL on both.

A write is one transaction: the batch is deduplicated (first record of a key wins), staged
in a temporary table, stripped of what is already stored, then inserted and added to the
rollups, the health series, the state changes and the latest records. So a record written
twice is stored once and counted once in every rollup, in any order and however late.
"""

from __future__ import annotations

import logging
import math
import threading
from array import array
from collections.abc import Iterable, Iterator, Sequence
from typing import Any, Protocol

from schemas.records import (
    HEALTH_CODED_SERIES,
    HEALTH_SERIES,
    HEALTH_STATES,
    INDICATOR_NAMES,
    RUL_SOURCES,
    BearingHealth,
    BearingIndicators,
    IndicatorRecord,
)

from .errors import HistorianConfigError, HistorianError, HistorianUnavailable
from .model import (
    DEFAULT_MAX_POINTS,
    DEFAULT_RESOLUTIONS_S,
    RAW,
    SERIES,
    BearingKey,
    HealthSample,
    StateChange,
    Trend,
    TrendBucket,
)
from .schema import (
    HEALTH_COLUMNS,
    HEALTH_KEY,
    MIGRATIONS,
    RECORD_COLUMNS,
    RECORD_KEY,
    SCHEMA_VERSION,
    create_statements,
    migration_statements,
    rollup_upsert,
    staging_statements,
)

logger = logging.getLogger(__name__)

_MIN_NS = -(2**63)
_MAX_NS = 2**63 - 1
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


class Backend(Protocol):
    """What :class:`SqlHistorian` needs of a database (:mod:`.dialects`)."""

    name: str
    table_suffix: str
    unavailable_errors: tuple[type[BaseException], ...]

    def describe(self) -> str: ...
    def connect(self) -> None: ...
    def sql(self, text: str) -> str: ...
    def json_text(self, column: str, key: str) -> str: ...
    def begin(self, machines: Sequence[str]) -> None: ...
    def commit(self) -> None: ...
    def rollback(self) -> None: ...
    def load(self, table: str, columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> None: ...
    def execute(self, text: str, params: Sequence[Any] = ()) -> list[tuple[Any, ...]]: ...
    def after_create(self) -> None: ...
    def flush(self) -> None: ...
    def close(self) -> None: ...


def _exists(staging: str, table: str, key: tuple[str, ...]) -> str:
    cond = " AND ".join(f"t.{k} = {staging}.{k}" for k in key)
    return f"DELETE FROM {staging} WHERE EXISTS (SELECT 1 FROM {table} t WHERE {cond})"


def _record_row(r: IndicatorRecord) -> tuple[Any, ...]:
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


def _health_row(r: IndicatorRecord, h: BearingHealth) -> tuple[Any, ...]:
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


def _record_of(row: Sequence[Any]) -> IndicatorRecord:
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


_SELECT_RECORDS = (
    f"SELECT {', '.join('r.' + c for c in RECORD_COLUMNS)}, h.detail FROM records r "
    "LEFT JOIN health h ON h.machine = r.machine AND h.bearing = r.bearing "
    "AND h.window_start_ns = r.window_start_ns"
)


def _floats(values: Sequence[float | None]) -> array[float]:
    return array("d", [math.nan if v is None else v for v in values])


def _range(start_ns: int | None, end_ns: int | None) -> tuple[int, int]:
    lo = _MIN_NS if start_ns is None else int(start_ns)
    hi = _MAX_NS if end_ns is None else int(end_ns)
    return lo, hi


class SqlHistorian:
    """The historian on one database connection (thread-safe: one lock serialises its use).

    Parameters
    ----------
    backend : Backend
        :class:`~service.historian.dialects.SqliteBackend` or
        :class:`~service.historian.dialects.PostgresBackend`.
    resolutions_s : sequence of int, optional
        Rollup bucket lengths (s) for a new database (default 60, 3600, 86400). An existing
        database keeps those it was created with; asking for others is an error.

    Notes
    -----
    A lost connection (server restarted) is reopened at the next call; the call that found
    it lost raises :class:`~service.historian.errors.HistorianUnavailable`.
    """

    def __init__(self, backend: Backend, resolutions_s: Sequence[int] | None = None) -> None:
        self._backend = backend
        self._lock = threading.Lock()
        self._asked = None if resolutions_s is None else tuple(int(r) for r in resolutions_s)
        if self._asked is not None:
            _check_resolutions(self._asked)
        self.resolutions_s: tuple[int, ...] = self._asked or DEFAULT_RESOLUTIONS_S
        self._connected = False
        self._closed = False
        with self._lock:
            try:
                self._guard(lambda: None)  # connects, creates the tables, reads the meta
            except BaseException:
                self._backend.close()
                raise

    # ---- connection -------------------------------------------------------------------------
    @property
    def backend_name(self) -> str:
        """``"sqlite"`` or ``"postgresql"``."""
        return self._backend.name

    @property
    def timescaledb(self) -> bool:
        """True when the tables are TimescaleDB hypertables."""
        return bool(getattr(self._backend, "timescaledb", False))

    def _connect(self) -> None:
        b = self._backend
        b.connect()
        for stmt in create_statements(b.table_suffix):
            b.execute(stmt)
        for stmt in staging_statements():
            b.execute(stmt)
        meta = dict(b.execute("SELECT key, value FROM meta"))
        if not meta:
            res = ",".join(str(r) for r in self.resolutions_s)
            b.execute(
                "INSERT INTO meta (key, value) VALUES (?, ?), (?, ?) ON CONFLICT DO NOTHING",
                ("schema_version", SCHEMA_VERSION, "resolutions_s", res),
            )
            meta = dict(b.execute("SELECT key, value FROM meta"))
        if meta.get("schema_version") in MIGRATIONS:
            meta["schema_version"] = self._migrate()
        if meta.get("schema_version") != SCHEMA_VERSION:
            raise HistorianConfigError(
                "schema_version",
                f"the database has schema version {meta.get('schema_version')}, this "
                f"clearmon reads version {SCHEMA_VERSION}",
            )
        stored = tuple(int(x) for x in meta["resolutions_s"].split(","))
        if self._asked is not None and self._asked != stored:
            raise HistorianConfigError(
                "resolutions_s",
                f"the database was created with {stored}; asked for {self._asked} (rollups "
                "cannot change resolution: rebuild into a new database with "
                "`clearmon historian import`)",
            )
        self.resolutions_s = stored
        b.after_create()
        self._connected = True
        logger.debug("historian %s open (resolutions %s s)", b.describe(), stored)

    def _migrate(self) -> str:
        """Bring an older database to :data:`SCHEMA_VERSION` (:data:`MIGRATIONS`), in one
        transaction; returns the version reached."""
        b = self._backend
        b.begin(())
        try:
            # the write lock first (SQLite: BEGIN IMMEDIATE; PostgreSQL: the meta row's lock),
            # so a second process opening the same old database waits, then sees the new version
            b.execute("UPDATE meta SET value = value WHERE key = 'schema_version'")
            version = dict(b.execute("SELECT key, value FROM meta"))["schema_version"]
            while version in MIGRATIONS:
                new, statements = migration_statements(version)
                for stmt in statements:
                    b.execute(stmt)
                b.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (new,))
                logger.info("historian %s: schema %s -> %s", b.describe(), version, new)
                version = new
            b.commit()
        except BaseException:
            b.rollback()
            raise
        return version

    def _guard(self, fn: Any, *args: Any) -> Any:
        """Run ``fn`` (lock held), turning the backend's errors into :class:`HistorianUnavailable`
        and dropping a broken connection so that the next call reconnects."""
        if self._closed:
            raise HistorianError("the historian is closed")
        try:
            if not self._connected:
                self._connect()
            return fn(*args)
        except self._backend.unavailable_errors as exc:
            try:
                self._backend.rollback()
            except Exception:  # the connection is gone: nothing to roll back
                pass
            self._backend.close()
            self._connected = False
            raise HistorianUnavailable(f"{self._backend.describe()}: {exc}") from exc

    # ---- writing ----------------------------------------------------------------------------
    def write(self, records: Iterable[IndicatorRecord]) -> int:
        """Store a batch of records in one transaction.

        Parameters
        ----------
        records : iterable of IndicatorRecord
            Any order, any lateness; duplicates (same machine, bearing, sensor and window
            start, within the batch or already stored) are skipped: the first one wins.

        Returns
        -------
        int
            Records that were new.

        Raises
        ------
        HistorianUnavailable
            The database could not be written; nothing of the batch was stored.
        """
        rows: dict[tuple[Any, ...], tuple[Any, ...]] = {}
        hrows: dict[tuple[Any, ...], tuple[Any, ...]] = {}
        for r in records:
            key = (r.machine, r.bearing, r.sensor, r.window_start_ns)
            if key in rows:
                continue
            rows[key] = _record_row(r)
            if r.health is not None:
                hkey = (r.machine, r.bearing, r.window_start_ns)
                if hkey not in hrows:
                    hrows[hkey] = _health_row(r, r.health)
        if not rows:
            return 0
        machines = sorted({k[0] for k in rows})
        with self._lock:
            n: int = self._guard(self._write, list(rows.values()), list(hrows.values()), machines)
        return n

    def _write(
        self, rows: list[tuple[Any, ...]], hrows: list[tuple[Any, ...]], machines: list[str]
    ) -> int:
        b = self._backend
        b.begin(machines)
        try:
            b.execute("DELETE FROM incoming")
            b.execute("DELETE FROM incoming_health")
            b.load("incoming", RECORD_COLUMNS, rows)
            b.execute(_exists("incoming", "records", RECORD_KEY))
            ((n,),) = b.execute("SELECT COUNT(*) FROM incoming")
            if n:
                cols = ", ".join(RECORD_COLUMNS)
                b.execute(f"INSERT INTO records ({cols}) SELECT {cols} FROM incoming")
                for res in self.resolutions_s:
                    b.execute(
                        rollup_upsert(
                            "rollups",
                            "incoming",
                            ("machine", "bearing", "sensor"),
                            INDICATOR_NAMES,
                            res,
                        )
                    )
                b.execute(
                    "INSERT INTO latest (machine, bearing, sensor, window_start_ns) "
                    "SELECT machine, bearing, sensor, MAX(window_start_ns) FROM incoming "
                    "WHERE TRUE GROUP BY machine, bearing, sensor "
                    "ON CONFLICT (machine, bearing, sensor) DO UPDATE SET "
                    "window_start_ns = excluded.window_start_ns "
                    "WHERE excluded.window_start_ns > latest.window_start_ns"
                )
            if hrows:
                b.load("incoming_health", HEALTH_COLUMNS, hrows)
                b.execute(_exists("incoming_health", "health", HEALTH_KEY))
                spans = b.execute(
                    "SELECT machine, bearing, MIN(window_start_ns), MAX(window_start_ns) "
                    "FROM incoming_health GROUP BY machine, bearing"
                )
                if spans:
                    cols = ", ".join(HEALTH_COLUMNS)
                    b.execute(f"INSERT INTO health ({cols}) SELECT {cols} FROM incoming_health")
                    for res in self.resolutions_s:
                        b.execute(
                            rollup_upsert(
                                "health_rollups",
                                "incoming_health",
                                ("machine", "bearing"),
                                HEALTH_SERIES,
                                res,
                            )
                        )
                    for machine, bearing, lo, hi in spans:
                        self._update_state_changes(machine, bearing, int(lo), int(hi))
            b.commit()
        except BaseException:
            b.rollback()
            raise
        return int(n)

    def prune(self, before_ns: int, machine: str | None = None) -> dict[str, int]:
        """Delete what is older than ``before_ns`` (``records_max_age_d``), in one transaction.

        Records, health rows and state changes whose window starts before ``before_ns`` go,
        and every rollup bucket that ends at or before it (``bucket_ns + resolution <=
        before_ns``); a bucket that straddles ``before_ns`` keeps its aggregate whole (it
        goes at a later prune). A bearing's ``latest`` row goes with its last record.

        Parameters
        ----------
        before_ns : int
            The cutoff (ns since the epoch): windows starting earlier are deleted.
        machine : str, optional
            Only this machine's rows (default: every machine's).

        Returns
        -------
        dict of str to int
            Rows deleted per table.

        Raises
        ------
        HistorianUnavailable
            The database could not be written; nothing was deleted.
        """
        with self._lock:
            out: dict[str, int] = self._guard(self._prune, int(before_ns), machine)
        return out

    def _prune(self, before_ns: int, machine: str | None) -> dict[str, int]:
        b = self._backend
        msel, mpar = ("", ()) if machine is None else (" AND machine = ?", (machine,))
        machines = (
            [machine]
            if machine is not None
            else [m for (m,) in b.execute("SELECT DISTINCT machine FROM latest ORDER BY 1")]
        )
        out: dict[str, int] = {}
        b.begin(machines)
        try:
            for table in ("records", "health", "state_changes", "latest"):
                where = f"WHERE window_start_ns < ?{msel}"
                ((n,),) = b.execute(f"SELECT COUNT(*) FROM {table} {where}", (before_ns, *mpar))
                if n:
                    b.execute(f"DELETE FROM {table} {where}", (before_ns, *mpar))
                out[table] = int(n)
            for table in ("rollups", "health_rollups"):
                out[table] = 0
                for res in self.resolutions_s:
                    where = f"WHERE resolution_s = ? AND bucket_ns <= ?{msel}"
                    par = (res, before_ns - res * 10**9, *mpar)
                    ((n,),) = b.execute(f"SELECT COUNT(*) FROM {table} {where}", par)
                    if n:
                        b.execute(f"DELETE FROM {table} {where}", par)
                    out[table] += int(n)
            b.commit()
        except BaseException:
            b.rollback()
            raise
        if any(out.values()):
            logger.info(
                "historian: pruned windows before %d ns%s: %s",
                before_ns,
                "" if machine is None else f" of {machine}",
                ", ".join(f"{k} {v}" for k, v in out.items() if v),
            )
        return out

    def _update_state_changes(self, machine: str, bearing: str, lo: int, hi: int) -> None:
        """Recompute the state changes that new health rows in ``[lo, hi]`` can affect: from
        the stored window before ``lo`` to the one after ``hi``."""
        b = self._backend
        mb = (machine, bearing)
        ((prev,),) = b.execute(
            "SELECT MAX(window_start_ns) FROM health "
            "WHERE machine = ? AND bearing = ? AND window_start_ns < ?",
            (*mb, lo),
        )
        ((nxt,),) = b.execute(
            "SELECT MIN(window_start_ns) FROM health "
            "WHERE machine = ? AND bearing = ? AND window_start_ns > ?",
            (*mb, hi),
        )
        a = lo if prev is None else int(prev)
        z = hi if nxt is None else int(nxt)
        rows = b.execute(
            "SELECT window_start_ns, state FROM health WHERE machine = ? AND bearing = ? "
            "AND window_start_ns >= ? AND window_start_ns <= ? ORDER BY window_start_ns",
            (*mb, a, z),
        )
        first = a + 1 if prev is not None else a  # changes at t in [first, z] are recomputed
        b.execute(
            "DELETE FROM state_changes WHERE machine = ? AND bearing = ? "
            "AND window_start_ns >= ? AND window_start_ns <= ?",
            (*mb, first, z),
        )
        changes = []
        last: str | None = None
        for i, (t, state) in enumerate(rows):
            if i == 0 and prev is not None:
                last = state
                continue
            if state != last:
                changes.append((machine, bearing, int(t), last, state))
            last = state
        if changes:
            b.load(
                "state_changes",
                ("machine", "bearing", "window_start_ns", "from_state", "to_state"),
                changes,
            )

    def flush(self) -> None:
        """Every :meth:`write` is committed when it returns; this checkpoints SQLite's WAL."""
        with self._lock:
            self._guard(self._backend.flush)

    def close(self) -> None:
        """Close the connection (idempotent)."""
        with self._lock:
            if not self._closed:
                self._closed = True
                self._backend.close()

    def __enter__(self) -> SqlHistorian:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- queries ----------------------------------------------------------------------------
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
            out.setdefault((row[0], row[1]), _record_of(row))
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
        lo, hi = _range(start_ns, end_ns)
        after: tuple[str, str, int] = ("", "", _MIN_NS)
        bsel = "" if bearing is None else " AND r.bearing = ?"
        bpar: tuple[str, ...] = () if bearing is None else (bearing,)
        while True:
            rows = self._query(
                f"{_SELECT_RECORDS} WHERE r.machine = ?{bsel} AND r.window_start_ns >= ? "
                "AND r.window_start_ns < ? AND (r.bearing, r.sensor, r.window_start_ns) > "
                f"(?, ?, ?) ORDER BY r.bearing, r.sensor, r.window_start_ns LIMIT {PAGE}",
                (machine, *bpar, lo, hi, *after),
            )
            for row in rows:
                yield _record_of(row)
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
        lo, hi = _range(start_ns, end_ns)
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
        lo, hi = _range(start_ns, end_ns)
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
        lo, hi = _range(start_ns, end_ns)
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
            f"{_SELECT_RECORDS} WHERE r.machine = ? AND r.bearing = ? AND r.window_start_ns = ? "
            "ORDER BY r.sensor",
            (machine, bearing, int(t_ns)),
        )
        return [_record_of(row) for row in rows]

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
        lo, hi = _range(start_ns, None)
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
            sensors[rows[i][0]] = (array("q", cols[1]), [_floats(c) for c in cols[2:]])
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
        health: list[array[Any]] = [_floats(c) for c in hcols[1:n]]
        health += [array("b", c) for c in hcols[n:]]
        return sensors, array("q", hcols[0]), health

    @staticmethod
    def _roll_where(table: str, key: str) -> str:
        return f"FROM {table} WHERE {key} AND resolution_s = ? AND bucket_ns >= ? AND bucket_ns < ?"

    @staticmethod
    def _roll_par(kpar: tuple[Any, ...], res: int, lo: int, hi: int) -> tuple[Any, ...]:
        r = res * 10**9
        first = max(lo - lo % r, _MIN_NS)  # the bucket holding lo (floor)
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


def _check_resolutions(res: tuple[int, ...]) -> None:
    if not res:
        raise HistorianConfigError("resolutions_s", "must name at least one resolution")
    if any(r <= 0 for r in res) or list(res) != sorted(set(res)):
        raise HistorianConfigError(
            "resolutions_s", "must be positive whole seconds in increasing order", res
        )
