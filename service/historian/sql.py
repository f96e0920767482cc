""":class:`SqlHistorian`: the historian on SQLite or PostgreSQL, the same SQL on both.

A write is one transaction: the batch is deduplicated (first record of a key wins), staged
in a temporary table, stripped of what is already stored, then inserted and added to the
rollups, the health series, the state changes and the latest records. So a record written
twice is stored once and counted once in every rollup, in any order and however late.

This module holds the connection (opening, migration, a lost connection reopened) and the
writes (batches, pruning, state changes); the queries are :class:`.queries.HistorianQueries`,
which :class:`SqlHistorian` derives from, and the row codecs are in :mod:`.rows`.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterable, Sequence
from typing import Any, Protocol

from schemas.records import HEALTH_SERIES, INDICATOR_NAMES, IndicatorRecord

from .errors import HistorianConfigError, HistorianError, HistorianUnavailable
from .model import DEFAULT_RESOLUTIONS_S
from .queries import PAGE, TABLE_KEYS, HistorianQueries
from .rows import exists_sql, health_row, record_row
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

__all__ = ["PAGE", "TABLE_KEYS", "Backend", "SqlHistorian"]

logger = logging.getLogger(__name__)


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


class SqlHistorian(HistorianQueries):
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
            rows[key] = record_row(r)
            if r.health is not None:
                hkey = (r.machine, r.bearing, r.window_start_ns)
                if hkey not in hrows:
                    hrows[hkey] = health_row(r, r.health)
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
            b.execute(exists_sql("incoming", "records", RECORD_KEY))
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
                b.execute(exists_sql("incoming_health", "health", HEALTH_KEY))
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


def _check_resolutions(res: tuple[int, ...]) -> None:
    if not res:
        raise HistorianConfigError("resolutions_s", "must name at least one resolution")
    if any(r <= 0 for r in res) or list(res) != sorted(set(res)):
        raise HistorianConfigError(
            "resolutions_s", "must be positive whole seconds in increasing order", res
        )
