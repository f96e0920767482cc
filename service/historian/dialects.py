"""The small adapter between SQLite and PostgreSQL: connection, placeholders, transactions,
bulk loading and which errors mean "the database is unavailable".

Everything else (tables, upserts, queries) is the same SQL on both (:mod:`.schema`,
:mod:`.sql`).
"""

from __future__ import annotations

import logging
import sqlite3
from collections.abc import Sequence
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)

#: Chunk length of TimescaleDB hypertables when the extension is installed (ns): 7 days.
HYPERTABLE_CHUNK_NS = 7 * 86400 * 10**9
#: Staged rows from which PostgreSQL's statistics of the staging table are refreshed.
ANALYZE_ROWS = 1000


class SqliteBackend:
    """An SQLite file (or ``:memory:``): WAL journal, one writer at a time across processes
    (``BEGIN IMMEDIATE``, waiting up to ``busy_timeout_s`` for the lock).

    Parameters
    ----------
    path : str
        File path, or ``":memory:"``.
    busy_timeout_s : float
        How long a writer waits for another process's write lock (s).
    """

    name = "sqlite"
    table_suffix = "WITHOUT ROWID"
    #: Errors of a database that cannot be written now (locked, full, I/O, gone).
    unavailable_errors: tuple[type[BaseException], ...] = (sqlite3.OperationalError,)

    def __init__(self, path: str, busy_timeout_s: float = 30.0) -> None:
        self.path = path
        self.busy_timeout_s = busy_timeout_s
        self.conn: sqlite3.Connection | None = None

    def describe(self) -> str:
        return f"sqlite:///{self.path}"

    def connect(self) -> None:
        if self.path != ":memory:":
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        conn = sqlite3.connect(
            self.path, isolation_level=None, check_same_thread=False, timeout=self.busy_timeout_s
        )
        if self.path != ":memory:":
            conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=NORMAL")
        conn.execute(f"PRAGMA busy_timeout={int(self.busy_timeout_s * 1000)}")
        conn.execute("PRAGMA temp_store=MEMORY")
        self.conn = conn

    def sql(self, text: str) -> str:
        return text

    def json_text(self, column: str, key: str) -> str:
        """SQL of the text at ``key`` of the JSON object in ``column``."""
        return f"json_extract({column}, '$.{key}')"

    def begin(self, machines: Sequence[str]) -> None:
        assert self.conn is not None
        self.conn.execute("BEGIN IMMEDIATE")  # the write lock, before reading what exists

    def commit(self) -> None:
        assert self.conn is not None
        self.conn.execute("COMMIT")

    def rollback(self) -> None:
        if self.conn is not None and self.conn.in_transaction:
            self.conn.execute("ROLLBACK")

    def load(self, table: str, columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        assert self.conn is not None
        marks = ", ".join("?" * len(columns))
        self.conn.executemany(f"INSERT INTO {table} ({', '.join(columns)}) VALUES ({marks})", rows)

    def execute(self, text: str, params: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        assert self.conn is not None
        return self.conn.execute(text, params).fetchall()

    def after_create(self) -> None:
        """Nothing beyond the shared tables."""

    def flush(self) -> None:
        if self.conn is not None and self.path != ":memory:":
            self.conn.execute("PRAGMA wal_checkpoint(PASSIVE)")

    def close(self) -> None:
        if self.conn is not None:
            try:
                self.conn.close()
            finally:
                self.conn = None


class PostgresBackend:
    """A PostgreSQL database through psycopg 3 (autocommit; explicit transactions for
    writes). Writers of one machine take a transaction-level advisory lock on it, so that
    "skip what is stored, add the rest to the rollups" is never raced by another writer.

    TimescaleDB: when the extension is installed in the database (``pg_extension``, checked
    at start), ``records`` and ``health`` become hypertables on ``window_start_ns``.

    Parameters
    ----------
    conninfo : str
        A ``postgresql://`` URL or libpq connection string.
    connect_timeout_s : float
        Connection timeout (s).
    """

    name = "postgresql"
    table_suffix = ""

    def __init__(self, conninfo: str, connect_timeout_s: float = 5.0) -> None:
        import psycopg

        self.conninfo = conninfo
        self.connect_timeout_s = connect_timeout_s
        self.conn: psycopg.Connection[tuple[Any, ...]] | None = None
        self.unavailable_errors: tuple[type[BaseException], ...] = (
            psycopg.OperationalError,
            psycopg.InterfaceError,
        )
        self.timescaledb = False

    def describe(self) -> str:
        import psycopg.conninfo

        info = psycopg.conninfo.conninfo_to_dict(self.conninfo)
        info.pop("password", None)
        return " ".join(f"{k}={v}" for k, v in sorted(info.items()))

    def connect(self) -> None:
        import psycopg

        self.conn = psycopg.connect(
            self.conninfo, autocommit=True, connect_timeout=max(1, round(self.connect_timeout_s))
        )

    def sql(self, text: str) -> str:
        return text.replace("%", "%%").replace("?", "%s")

    def json_text(self, column: str, key: str) -> str:
        """SQL of the text at ``key`` of the JSON object in ``column``."""
        return f"(({column})::json ->> '{key}')"

    def begin(self, machines: Sequence[str]) -> None:
        assert self.conn is not None
        self.conn.execute("BEGIN")
        for m in sorted(set(machines)):  # one order: no deadlock between writers
            self.conn.execute("SELECT pg_advisory_xact_lock(hashtext(%s))", (f"clearmon:{m}",))

    def commit(self) -> None:
        assert self.conn is not None
        self.conn.execute("COMMIT")

    def rollback(self) -> None:
        if self.conn is not None and not self.conn.closed:
            self.conn.execute("ROLLBACK")

    def load(self, table: str, columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        assert self.conn is not None
        with self.conn.cursor() as cur:
            with cur.copy(f"COPY {table} ({', '.join(columns)}) FROM STDIN") as copy:
                for row in rows:
                    copy.write_row(row)
            if len(rows) >= ANALYZE_ROWS:  # the planner's estimate of the staging table
                cur.execute(f"ANALYZE {table}")

    def execute(self, text: str, params: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        assert self.conn is not None
        cur = self.conn.execute(self.sql(text) if params else text, params or None)
        return cur.fetchall() if cur.description is not None else []

    def after_create(self) -> None:
        rows = self.execute("SELECT 1 FROM pg_extension WHERE extname = 'timescaledb'")
        self.timescaledb = bool(rows)
        if not self.timescaledb:
            logger.info("PostgreSQL without TimescaleDB: plain tables")
            return
        for table in ("records", "health"):
            self.execute(
                f"SELECT create_hypertable('{table}', 'window_start_ns', "
                f"chunk_time_interval => {HYPERTABLE_CHUNK_NS}, if_not_exists => TRUE, "
                "migrate_data => TRUE)"
            )
        logger.info("TimescaleDB found: records and health are hypertables")

    def flush(self) -> None:
        """Every write is committed at once: nothing to do."""

    def close(self) -> None:
        if self.conn is not None:
            try:
                self.conn.close()
            finally:
                self.conn = None
