"""A historian that is down or locked never stops a writer: the BufferedHistorianWriter
queues, retries and, past its bound, drops the oldest records and counts them. On a real
PostgreSQL server stopped mid-write (as if it crashed) and restarted, and on an SQLite file
whose write lock another process holds."""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from _historian_data import make_records
from _postgres import PostgresServer, postgres_server
from _util import wait_for

from schemas.records import IndicatorRecord
from service.historian.buffered import BufferedHistorianWriter
from service.historian.errors import HistorianConfigError, HistorianUnavailable
from service.historian.url import open_historian


@pytest.fixture(scope="module")
def pg() -> Iterator[PostgresServer]:
    with postgres_server() as server:
        yield server


@pytest.fixture(scope="module")
def records() -> list[IndicatorRecord]:
    return make_records(n_windows=150, bearings=("B1",), sensors=("acc1", "acc2"))  # 300


def keys(recs: list[IndicatorRecord]) -> set[tuple[str, int]]:
    return {(r.sensor, r.window_start_ns) for r in recs}


def stored_keys(url: str) -> set[tuple[str, int]]:
    with open_historian(url) as h:
        return {(r[2], r[3]) for r in h.table_rows("records")}


def test_postgres_stopped_mid_write_and_restarted(
    pg: PostgresServer, records: list[IndicatorRecord]
) -> None:
    url = pg.create_database("faults1")
    w = BufferedHistorianWriter(
        lambda: open_historian(url), max_records=10_000, batch=20, retry_s=0.1
    )
    try:
        for r in records[:100]:  # a monitor's pace: one record at a time
            w.write([r])
        assert w.flush(20)
        pg.stop("immediate")  # as if the server crashed
        t0 = time.monotonic()
        for r in records[100:]:
            w.write([r])  # never blocks, never raises
        assert time.monotonic() - t0 < 0.5
        assert wait_for(lambda: not w.status().ok, 20.0, step=0.02), w.status()
        st = w.status()
        assert st.queued == 200 and st.lost == 0 and st.failures >= 1 and st.error
        pg.start()
        assert w.flush(30)
        st = w.status()
        assert st.ok and st.error is None and st.queued == 0 and st.lost == 0
        assert st.written == 300
    finally:
        w.close()
    assert stored_keys(url) == keys(records)
    with open_historian(url) as h:  # counted once in the rollups, retries included
        assert sum(r[5] for r in h.table_rows("rollups") if r[3] == 86400) == 300


def test_postgres_down_longer_than_the_buffer(
    pg: PostgresServer, records: list[IndicatorRecord]
) -> None:
    url = pg.create_database("faults2")
    w = BufferedHistorianWriter(lambda: open_historian(url), max_records=50, batch=10, retry_s=0.1)
    try:
        for i in range(0, 60, 30):
            w.write(records[i : i + 30])
            assert w.flush(20)
        pg.stop("fast")
        w.write(records[60:260])  # 200 records into a buffer of 50: the 150 oldest are lost
        assert wait_for(lambda: w.status().failures >= 1, 20.0, step=0.02), w.status()
        assert w.lost == 150 and w.status().queued == 50
        pg.start()
        assert w.flush(30)
        assert w.status().ok and w.lost == 150
    finally:
        w.close()
    assert stored_keys(url) == keys(records[:60] + records[210:260])


def test_down_at_start_and_closed_while_down(records: list[IndicatorRecord]) -> None:
    # nothing listens on port 9 of loopback: every connection is refused
    url = "postgresql://postgres@127.0.0.1:9/none?connect_timeout=1"
    with pytest.raises(HistorianUnavailable):
        open_historian(url)
    w = BufferedHistorianWriter(lambda: open_historian(url), max_records=100, retry_s=0.05)
    w.write(records[:30])
    assert wait_for(lambda: w.status().failures >= 1, 20.0, step=0.02), w.status()
    assert not w.status().ok and "127.0.0.1" in (w.status().error or "")
    w.close(timeout_s=0.2)
    assert w.lost == 30 and w.status().queued == 0
    assert w.write(records[30:40]) == 0 and w.lost == 40  # after close: counted as lost


def test_sqlite_locked_by_another_process(tmp_path: Path, records: list[IndicatorRecord]) -> None:
    path = tmp_path / "h.db"
    url = f"sqlite:///{path}?busy_timeout_s=0.05"
    open_historian(url).close()
    w = BufferedHistorianWriter(lambda: open_historian(url), max_records=1000, retry_s=0.05)
    other = sqlite3.connect(path, isolation_level=None)
    try:
        other.execute("BEGIN IMMEDIATE")  # another writer holds the lock
        w.write(records[:100])
        assert wait_for(lambda: w.status().failures >= 2, 20.0, step=0.02), w.status()
        assert not w.status().ok and "locked" in (w.status().error or "")
        other.execute("COMMIT")
        assert w.flush(20) and w.status().ok and w.lost == 0
    finally:
        other.close()
        w.close()
    assert stored_keys(url) == keys(records[:100])


def test_bad_settings() -> None:
    for kw, msg in [
        ({"max_records": 0}, "historian max_records: must be >= 1"),
        ({"batch": 0}, "historian batch: must be >= 1"),
        ({"retry_s": -1.0}, "historian retry_s: must be >= 0"),
    ]:
        with pytest.raises(HistorianConfigError, match=msg):
            BufferedHistorianWriter(lambda: open_historian("sqlite:///:memory:"), **kw)  # type: ignore[arg-type]
