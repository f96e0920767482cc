"""The historian on SQLite and on a real PostgreSQL server: idempotent writes, rollups equal
to numpy's over the same buckets, trends within a point budget, health series, state
changes, latest records, a historian built live equal to one rebuilt from the MCAP logs, and
errors that name the field and the rule."""

from __future__ import annotations

import itertools
import math
import sqlite3
import threading
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from _historian_data import HOP_NS, T0, make_records, shuffled_batches
from _postgres import PostgresServer, postgres_server

from clearmon.cli import main as clearmon_main
from schemas.machine import load_machine
from schemas.records import (
    HEALTH_SERIES,
    HEALTH_STATES,
    INDICATOR_NAMES,
    RUL_SOURCES,
    IndicatorRecord,
)
from service.historian.errors import HistorianConfigError
from service.historian.model import RAW, Historian
from service.historian.schema import MIGRATIONS
from service.historian.sql import SqlHistorian
from service.historian.url import open_historian
from service.storage.logger import McapLogger

_names = itertools.count()


@pytest.fixture(scope="module")
def pg() -> Iterator[PostgresServer]:
    with postgres_server() as server:
        yield server


@pytest.fixture(params=["sqlite", "postgresql"])
def url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """A fresh, empty historian database of each backend."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path}/historian.db"
    server: PostgresServer = request.getfixturevalue("pg")
    return server.create_database(f"h{next(_names)}")


@pytest.fixture(scope="module")
def records() -> list[IndicatorRecord]:
    return make_records(n_windows=700)  # 1 h 57 min: two 1 h buckets, ~117 1-min buckets


def unique(recs: list[IndicatorRecord]) -> dict[tuple[str, str, str, int], IndicatorRecord]:
    out: dict[tuple[str, str, str, int], IndicatorRecord] = {}
    for r in recs:
        out.setdefault((r.machine, r.bearing, r.sensor, r.window_start_ns), r)
    return out


def expected_rollups(
    recs: list[IndicatorRecord], res_s: int
) -> dict[tuple[str, str, str, int], dict[str, tuple[int, float, float, float]]]:
    """numpy's (count, min, mean, max) per bucket and indicator (absent values left out)."""
    groups: dict[tuple[str, str, str, int], list[IndicatorRecord]] = defaultdict(list)
    r_ns = res_s * 10**9
    for r in unique(recs).values():
        groups[(r.machine, r.bearing, r.sensor, r.window_start_ns // r_ns * r_ns)].append(r)
    out = {}
    for key, rs in groups.items():
        stats = {}
        for name in INDICATOR_NAMES:
            v = np.array(
                [
                    getattr(r.indicators, name)
                    for r in rs
                    if getattr(r.indicators, name) is not None
                ],
                dtype=float,
            )
            stats[name] = (
                (0, math.nan, math.nan, math.nan)
                if v.size == 0
                else (v.size, float(v.min()), float(v.mean()), float(v.max()))
            )
        out[key] = stats
    return out


def check_rollups(h: SqlHistorian, recs: list[IndicatorRecord]) -> None:
    rows = h.table_rows("rollups")
    for res in h.resolutions_s:
        want = expected_rollups(recs, res)
        got = {(r[0], r[1], r[2], r[4]): r for r in rows if r[3] == res}
        assert set(got) == set(want), res
        for key, stats in want.items():
            row = got[key]
            for i, name in enumerate(INDICATOR_NAMES):
                n, s, mn, mx = row[5 + 4 * i : 9 + 4 * i]
                wn, wmn, wmean, wmx = stats[name]
                assert n == wn, (key, name)
                if wn == 0:
                    assert s is None and mn is None and mx is None
                    continue
                assert (mn, mx) == (wmn, wmx), (key, name)  # exact: the same doubles
                assert s / n == pytest.approx(wmean, rel=1e-12), (key, name)


def open_(url: str) -> SqlHistorian:
    return open_historian(url)


class TestWrite:
    def test_protocol(self, url: str) -> None:
        with open_(url) as h:
            assert isinstance(h, Historian)

    def test_written_twice_stored_once(self, url: str, records: list[IndicatorRecord]) -> None:
        recs = records[:400]
        with open_(url) as h:
            assert h.write(recs) == 400
            before = {t: h.table_rows(t) for t in ("records", "rollups", "health_rollups")}
            assert h.write(recs) == 0
            assert h.write(recs[100:200] + records[400:450]) == 50  # half old, half new
            assert h.write(records[400:450]) == 0
            assert len(h.table_rows("records")) == 450
            check_rollups(h, records[:450])
            # the old part's buckets did not move
            h2 = {(r[0], r[1], r[2], r[3], r[4]): r for r in h.table_rows("rollups")}
            first = min(r.window_start_ns for r in records[400:450]) // (60 * 10**9)
            for r in before["rollups"]:
                if r[3] == 60 and r[4] // (60 * 10**9) < first:
                    assert h2[(r[0], r[1], r[2], r[3], r[4])] == r

    def test_schema_1_database_migrated_in_place(
        self, url: str, records: list[IndicatorRecord]
    ) -> None:
        # A version 1 database (before hf_energy): built here by dropping the columns that
        # MIGRATIONS["1"] adds from a new one holding records without hf_energy.
        old = [
            r.model_copy(update={"indicators": r.indicators.model_copy(update={"hf_energy": None})})
            for r in records[:300]
        ]
        with open_(url) as h:
            assert h.write(old) == 300
            before = {t: h.table_rows(t) for t in ("records", "rollups", "health", "latest")}
        drops = [f"ALTER TABLE {t} DROP COLUMN {c.split()[0]}" for t, c in MIGRATIONS["1"][1]]
        version = "UPDATE meta SET value = '1' WHERE key = 'schema_version'"
        if url.startswith("sqlite"):
            with sqlite3.connect(url.removeprefix("sqlite:///")) as conn:
                for stmt in [*drops, version]:
                    conn.execute(stmt)
                n_cols = len(conn.execute("SELECT * FROM records LIMIT 1").description)
        else:
            import psycopg

            with psycopg.connect(url, autocommit=True) as conn:
                for stmt in [*drops, version]:
                    conn.execute(stmt)
                cur = conn.execute("SELECT * FROM records LIMIT 1")
                n_cols = len(cur.description or ())
        assert n_cols == len(before["records"][0]) - 1  # a version 1 table: no hf_energy
        with open_(url) as h:  # opened: migrated, nothing lost, rows as before
            assert {t: h.table_rows(t) for t in before} == before
            assert h.write(records[300:]) == len(records) - 300  # new records with hf_energy
            check_rollups(h, old + records[300:])
        with open_(url) as h:  # the version stays 2: no second migration
            assert len(h.table_rows("records")) == len(records)

    def test_rollups_equal_numpy_under_disorder_and_duplicates(
        self, url: str, records: list[IndicatorRecord]
    ) -> None:
        with open_(url) as h:
            stored = sum(h.write(b) for b in shuffled_batches(records, seed=3))
            assert stored == len(records)
            check_rollups(h, records)
            # the health series rollups: one point per bearing and window
            rows = h.table_rows("health_rollups")
            hour = [r for r in rows if r[2] == 3600]
            per_bucket: dict[tuple[str, str, int], list[float]] = defaultdict(list)
            seen = set()
            for r in records:
                k = (r.machine, r.bearing, r.window_start_ns)
                if k in seen or r.health is None:
                    continue
                seen.add(k)
                if r.health.health_index is not None:
                    per_bucket[
                        (r.machine, r.bearing, r.window_start_ns // 3600 // 10**9 * 3600 * 10**9)
                    ].append(r.health.health_index)
            for r in hour:
                v = np.array(per_bucket[(r[0], r[1], r[3])])
                n, s, mn, mx = r[4:8]
                assert n == v.size and (mn, mx) == (v.min(), v.max())
                assert s / n == pytest.approx(v.mean(), rel=1e-12)

    def test_prune_by_age(self, url: str, records: list[IndicatorRecord]) -> None:
        """``prune(before)`` (records_max_age_d) deletes the windows before the cutoff and the
        rollup buckets that end by then; what is left equals a historian fed only the records
        at or after the cutoff, except the buckets that straddle it, which keep their whole
        aggregate; writing goes on as before."""
        cutoff = T0 + 333 * HOP_NS + HOP_NS // 3  # not on a bucket boundary
        old = [r for r in records if r.window_start_ns < cutoff]
        new = [r for r in records if r.window_start_ns >= cutoff]
        with open_(url) as h:
            h.write(records)
            before = {t: len(h.table_rows(t)) for t in ("records", "health", "state_changes")}
            counts = h.prune(cutoff)
            n_old = len(unique(old))
            assert counts["records"] == n_old == before["records"] - len(unique(new))
            assert counts["health"] == len({(r.bearing, r.window_start_ns) for r in old})
            assert sorted((r[1], r[2], r[3]) for r in h.table_rows("records")) == sorted(
                (r.bearing, r.sensor, r.window_start_ns) for r in unique(new).values()
            )
            assert min(r[2] for r in h.table_rows("health")) >= cutoff
            assert all(r[2] >= cutoff for r in h.table_rows("state_changes"))
            # rollups: a bucket is gone iff it ends by the cutoff; the others are untouched
            rows = h.table_rows("rollups")
            for res in h.resolutions_s:
                r_ns = res * 10**9
                want = expected_rollups(records, res)
                kept = {k: v for k, v in want.items() if k[3] + r_ns > cutoff}
                got = {(r[0], r[1], r[2], r[4]): r for r in rows if r[3] == res}
                assert set(got) == set(kept), res
                for key, stats in kept.items():
                    n, _, mn, mx = got[key][5:9]  # the first indicator's n, sum, min, max
                    wn, wmn, _, wmx = stats[INDICATOR_NAMES[0]]
                    assert (n, mn, mx) == (wn, wmn, wmx), key
            n_roll = sum(len(expected_rollups(records, res)) for res in h.resolutions_s)
            assert counts["rollups"] == n_roll - len(rows)
            t = h.trend("rig-a", "B1", "rms", max_points=10_000)
            assert t.points[0].t_ns >= cutoff and len(t.points) == len(
                {r.window_start_ns for r in new if r.bearing == "B1" and r.sensor == "acc1"}
            )
            assert h.prune(cutoff) == dict.fromkeys(counts, 0)  # nothing more
            assert h.write(old[:10]) == 10  # a late backfill is stored again (not refused)
            print("pruned", counts)

    def test_concurrent_writers_of_the_same_records(
        self, url: str, records: list[IndicatorRecord]
    ) -> None:
        """Two connections write the same records at once: each stored once, counted once."""
        recs = records[:600]
        open_(url).close()  # create the tables first
        stored = []

        def writer(seed: int) -> None:
            with open_(url) as h:
                stored.append(sum(h.write(b) for b in shuffled_batches(recs, seed=seed)))

        threads = [threading.Thread(target=writer, args=(s,)) for s in (5, 6)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert sum(stored) == len(recs)
        with open_(url) as h:
            check_rollups(h, recs)


@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def h(
    request: pytest.FixtureRequest,
    tmp_path_factory: pytest.TempPathFactory,
    records: list[IndicatorRecord],
) -> Iterator[SqlHistorian]:
    if request.param == "sqlite":
        u = f"sqlite:///{tmp_path_factory.mktemp('q')}/historian.db"
    else:
        u = request.getfixturevalue("pg").create_database(f"q{next(_names)}")
    with open_(u) as h:
        for b in shuffled_batches(records, seed=2):
            h.write(b)
        yield h


class TestQueries:
    def test_raw_within_budget(self, h: SqlHistorian, records: list[IndicatorRecord]) -> None:
        lo, hi = T0 + 100 * HOP_NS, T0 + 200 * HOP_NS
        t = h.trend("rig-a", "B1", "rms", lo, hi, max_points=100)
        assert t.resolution_s == RAW and t.sensor == "acc1" and t.sensors == ("acc1", "acc2")
        want = [
            (r.window_start_ns, r.indicators.rms)
            for r in records
            if r.bearing == "B1" and r.sensor == "acc1" and lo <= r.window_start_ns < hi
        ]
        assert [(p.t_ns, p.mean) for p in t.points] == want
        assert all(p.min == p.max == p.mean and p.count == 1 for p in t.points)
        t2 = h.trend("rig-a", "B1", "velocity_rms", lo, hi, sensor="acc2")
        assert t2.sensor == "acc2" and all(p.mean is None and p.count == 0 for p in t2.points)

    def test_rollup_resolution_chosen_by_budget(
        self, h: SqlHistorian, records: list[IndicatorRecord]
    ) -> None:
        # 700 windows over 1 h 57 min: 117 minute buckets, 3 hour buckets (T0 is not aligned)
        starts = {r.window_start_ns for r in records}
        n_min, n_hour = (len({t // (r * 10**9) for t in starts}) for r in (60, 3600))
        assert (len(starts), n_min, n_hour) == (700, 117, 3)
        assert h.trend("rig-a", "B1", "msb_se", max_points=700).resolution_s == RAW
        t = h.trend("rig-a", "B1", "msb_se", max_points=699)
        assert t.resolution_s == 60 and len(t.points) == 117
        assert h.trend("rig-a", "B1", "msb_se", max_points=117).resolution_s == 60
        t = h.trend("rig-a", "B1", "msb_se", max_points=116)
        assert t.resolution_s == 3600 and len(t.points) == 3
        t = h.trend("rig-a", "B1", "msb_se", max_points=2)
        assert t.resolution_s == 86400 and len(t.points) == 2  # the run crosses midnight UTC
        t = h.trend("rig-a", "B1", "msb_se", max_points=1)  # nothing fits: the coarsest
        assert t.resolution_s == 86400 and len(t.points) == 2
        # every bucket equals numpy's, and the spikes are kept by the max
        want = expected_rollups(records, 60)
        t = h.trend("rig-a", "B2", "msb_se", sensor="acc2", max_points=200)
        assert t.resolution_s == 60
        for p in t.points:
            n, mn, mean, mx = want[("rig-a", "B2", "acc2", p.t_ns)]["msb_se"]
            assert (p.count, p.min, p.max) == (n, mn, mx)
            assert p.mean == pytest.approx(mean, rel=1e-12)
        raw = [r.indicators.msb_se for r in records if r.bearing == "B2" and r.sensor == "acc2"]
        assert max(p.max for p in t.points if p.max is not None) == max(raw)
        assert max(raw) > 10 * float(np.median(raw))  # there is a spike to keep

    def test_range_of_buckets(self, h: SqlHistorian) -> None:
        # buckets overlapping [start, end): the one holding start is included
        start = T0 + 95 * HOP_NS
        t = h.trend("rig-a", "B1", "rms", start, start + 40 * 60 * 10**9, max_points=50)
        assert t.resolution_s == 60
        assert t.points[0].t_ns == start // (60 * 10**9) * 60 * 10**9
        assert len(t.points) == 41  # an unaligned 40 min range overlaps 41 minute buckets

    def test_health_series(self, h: SqlHistorian, records: list[IndicatorRecord]) -> None:
        mine = {r.window_start_ns: r.health for r in records if r.bearing == "B2"}
        hs = h.health_series("rig-a", "B2")
        assert [s.t_ns for s in hs] == sorted(mine)
        for s in hs:
            want = mine[s.t_ns]
            assert want is not None
            assert (s.state, s.health_index, s.rul_s, s.rul_low_s, s.rul_high_s) == (
                want.state,
                want.health_index,
                want.rul_s,
                want.rul_low_s,
                want.rul_high_s,
            )
        t = h.trend("rig-a", "B2", "health_index", max_points=10_000)
        assert t.resolution_s == RAW and t.sensor is None
        assert [p.mean for p in t.points] == [s.health_index for s in hs]
        for series in HEALTH_SERIES:
            t = h.trend("rig-a", "B2", series, max_points=5)
            assert t.resolution_s == 3600

    def test_coded_series_raw_rolled_and_latest(
        self, h: SqlHistorian, records: list[IndicatorRecord]
    ) -> None:
        """``state`` and ``rul_source`` codes per window; above the budget, per bucket of the
        health series' resolution, numpy's count/min/mean/max of the codes."""
        mine = {r.window_start_ns: r.health for r in records if r.bearing == "B2"}
        t_ns = np.array(sorted(mine))
        codes = {
            "state": [float(HEALTH_STATES.index(mine[t].state)) for t in t_ns],
            "rul_source": [
                math.nan if mine[t].rul_source is None else RUL_SOURCES.index(mine[t].rul_source)
                for t in t_ns
            ],
        }
        assert len(set(codes["state"])) > 1
        rs = np.array(codes["rul_source"], dtype=float)  # prior, and none while learning
        assert (rs == 0).any() and np.isnan(rs).any()
        for series, c in codes.items():
            t = h.trend("rig-a", "B2", series, max_points=10_000)
            assert t.resolution_s == RAW and t.sensor is None
            assert [p.t_ns for p in t.points] == list(t_ns)
            got = [math.nan if p.mean is None else p.mean for p in t.points]
            assert np.array_equal(got, c, equal_nan=True)
            roll = h.trend("rig-a", "B2", series, max_points=200)
            hi = h.trend("rig-a", "B2", "health_index", max_points=200)
            assert roll.resolution_s == hi.resolution_s == 60
            assert [p.t_ns for p in roll.points] == [p.t_ns for p in hi.points]
            b = t_ns // (60 * 10**9)
            v = np.array(c, dtype=float)
            for p in roll.points:
                sel = v[(b == p.t_ns // (60 * 10**9)) & ~np.isnan(v)]
                assert p.count == sel.size
                if sel.size:
                    assert (p.min, p.max) == (sel.min(), sel.max())
                    assert p.mean == pytest.approx(sel.mean(), rel=1e-12)
                else:
                    assert p.min is p.max is p.mean is None
            # the latest 50 windows, and the count of all
            last, total = h.series_values("rig-a", "B2", series, last=50)
            assert total == len(t_ns) and [x for x, _ in last] == list(t_ns[-50:])
            got = [math.nan if y is None else y for _, y in last]
            assert np.array_equal(got, c[-50:], equal_nan=True)
        vals, total = h.series_values("rig-a", "B1", "rms", sensor="acc2")
        want = [
            (r.window_start_ns, r.indicators.rms)
            for r in sorted(unique(records).values(), key=lambda r: r.window_start_ns)
            if r.bearing == "B1" and r.sensor == "acc2"
        ]
        assert vals == want and total == len(want)

    def test_state_changes(self, h: SqlHistorian, records: list[IndicatorRecord]) -> None:
        for bearing in ("B1", "B2"):
            seq = sorted(
                {
                    (r.window_start_ns, r.health.state)
                    for r in records
                    if r.bearing == bearing and r.health is not None
                }
            )
            want = [
                (t, prev[1] if prev else None, s)
                for prev, (t, s) in zip([None, *seq[:-1]], seq, strict=True)
                if prev is None or prev[1] != s
            ]
            got = [(c.t_ns, c.from_state, c.to_state) for c in h.state_changes("rig-a", bearing)]
            assert got == want and len(want) > 5
            lo, hi = want[2][0], want[5][0]
            got = [c.t_ns for c in h.state_changes("rig-a", bearing, lo, hi)]
            assert got == [w[0] for w in want[2:5]]

    def test_latest_and_records(self, h: SqlHistorian, records: list[IndicatorRecord]) -> None:
        latest = h.latest("rig-a")
        last_t = max(r.window_start_ns for r in records)
        assert [(r.bearing, r.sensor, r.window_start_ns) for r in latest] == [
            ("B1", "acc1", last_t),
            ("B2", "acc1", last_t),
        ]
        assert latest == [unique(records)[("rig-a", b, "acc1", last_t)] for b in ("B1", "B2")]
        assert h.latest("nope") == []
        back = list(h.records("rig-a"))
        want = sorted(
            unique(records).values(), key=lambda r: (r.bearing, r.sensor, r.window_start_ns)
        )
        assert back == want  # every field, health included, bit for bit
        lo, hi = T0 + 10 * HOP_NS, T0 + 20 * HOP_NS
        part = list(h.records("rig-a", "B2", lo, hi))
        assert len(part) == 20 and all(r.bearing == "B2" for r in part)
        assert [k.bearing for k in h.bearings()] == ["B1", "B2"]

    def test_unknown_bearing_and_errors(self, h: SqlHistorian) -> None:
        t = h.trend("rig-a", "B9", "rms")
        assert t.points == () and t.sensor is None
        with pytest.raises(HistorianConfigError, match="historian series: must be one of"):
            h.trend("rig-a", "B1", "nope")
        with pytest.raises(HistorianConfigError, match="historian max_points: must be >= 1"):
            h.trend("rig-a", "B1", "rms", max_points=0)
        with pytest.raises(HistorianConfigError, match="historian end_ns: must be greater"):
            h.trend("rig-a", "B1", "rms", 10, 10)
        with pytest.raises(HistorianConfigError, match="historian sensor: the health series"):
            h.trend("rig-a", "B1", "health_index", sensor="acc1")


class TestLiveEqualsRebuilt:
    def test_live_equals_import_from_logs(
        self, url: str, tmp_path: Path, records: list[IndicatorRecord]
    ) -> None:
        recs = records[:480]
        machine = load_machine("paper-spur").model_copy(update={"machine": "rig-a"})
        log_dir = tmp_path / "logs"
        with open_(url) as live:
            # the monitor's path: each record logged and written as it is computed, the
            # logs rotated by size (several files)
            with McapLogger(log_dir, machine, {}, rotate_bytes=16 * 1024, flush_s=0) as lg:
                for r in recs:
                    assert lg.write_record(r)
                    live.write([r])
            assert len(lg.files) > 2
            rebuilt_url = (
                url.replace("historian.db", "rebuilt.db")
                if "sqlite" in url
                else (url.rsplit("/", 1)[0] + "/" + url.rsplit("/", 1)[1] + "r")
            )
            if "postgresql" in url:
                import psycopg

                admin = url.rsplit("/", 1)[0] + "/postgres"
                with psycopg.connect(admin, autocommit=True) as c:
                    c.execute(f"CREATE DATABASE {rebuilt_url.rsplit('/', 1)[1]}")
            argv = ["historian", "import", str(log_dir), "--db", rebuilt_url, "--batch", "500"]
            assert clearmon_main(argv) == 0
            with open_(rebuilt_url) as rebuilt:
                for table in ("records", "health", "state_changes", "latest"):
                    assert rebuilt.table_rows(table) == live.table_rows(table), table
                for table in ("rollups", "health_rollups"):
                    a, b = rebuilt.table_rows(table), live.table_rows(table)
                    assert len(a) == len(b) > 0
                    for ra, rb in zip(a, b, strict=True):
                        assert np.allclose(
                            np.array(ra[5 if table == "rollups" else 4 :], dtype=float),
                            np.array(rb[5 if table == "rollups" else 4 :], dtype=float),
                            rtol=1e-12,
                            atol=0,
                            equal_nan=True,
                        )  # sums in another order: the last bits may differ
                        assert ra[:5] == rb[:5]
                check_rollups(rebuilt, recs)
                # a second import stores nothing and changes nothing
                before = rebuilt.table_rows("rollups")
            assert clearmon_main(argv) == 0
            with open_(rebuilt_url) as again:
                assert again.table_rows("rollups") == before
                assert len(again.table_rows("records")) == len(recs)


class TestConfig:
    @pytest.mark.parametrize(
        ("bad", "message"),
        [
            ("mysql://h/db", "historian url: scheme must be one of sqlite://, postgresql://"),
            ("", "historian url: must be a non-empty string"),
            ("sqlite://host/x.db", "historian url: a sqlite URL has no host"),
            ("sqlite://", "historian url: sqlite URL needs a file"),
            ("sqlite:///x.db?journal=off", "historian url: unknown sqlite option(s) journal"),
            ("sqlite:///x.db?busy_timeout_s=-1", "historian busy_timeout_s: must be a number"),
            ("postgresql://h/db?nonsense=1", "historian url: not a valid PostgreSQL URL"),
        ],
    )
    def test_bad_urls(self, bad: str, message: str) -> None:
        with pytest.raises(HistorianConfigError) as err:
            open_historian(bad)
        assert str(err.value).startswith(message), str(err.value)

    def test_resolutions(self, tmp_path: Path) -> None:
        u = f"sqlite:///{tmp_path}/r.db"
        with pytest.raises(HistorianConfigError, match="resolutions_s: must be positive"):
            open_historian(u, resolutions_s=(3600, 60))
        open_historian(u, resolutions_s=(10, 600)).close()
        with open_historian(u) as h:
            assert h.resolutions_s == (10, 600)  # kept from creation
        with pytest.raises(HistorianConfigError, match=r"created with \(10, 600\)"):
            open_historian(u, resolutions_s=(60,))

    def test_cli_errors(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        u = f"sqlite:///{tmp_path}/c.db"
        assert clearmon_main(["historian", "import", str(tmp_path / "none"), "--db", u]) == 2
        assert "no such file or directory" in capsys.readouterr().err
        assert clearmon_main(["historian", "import", str(tmp_path), "--db", "x://"]) == 2
        assert "historian url: scheme must be one of" in capsys.readouterr().err
        assert clearmon_main(["historian", "import", str(tmp_path), "--db", u, "--batch", "0"]) == 2
        assert "historian batch: must be >= 1" in capsys.readouterr().err

    def test_cli_prune(
        self, tmp_path: Path, records: list[IndicatorRecord], capsys: pytest.CaptureFixture[str]
    ) -> None:
        u = f"sqlite:///{tmp_path}/p.db"
        with open_(u) as h:
            h.write(records)
        argv = ["historian", "prune", "--db", u, "--older-than-d"]
        assert clearmon_main([*argv, "0"]) == 2
        assert "historian --older-than-d: must be > 0 (days)" in capsys.readouterr().err
        # the records are from 2023: a day's age keeps none of another machine's ...
        assert clearmon_main([*argv, "1", "--machine", "rig-z"]) == 0
        assert "deleted: records 0, health 0" in capsys.readouterr().out
        # ... and deletes every one of rig-a's
        assert clearmon_main([*argv, "1", "--machine", "rig-a"]) == 0
        n = len(unique(records))
        assert f"deleted: records {n}, health {n // 2}" in capsys.readouterr().out
        with open_(u) as h:
            assert h.table_rows("records") == [] and h.table_rows("rollups") == []
            assert h.latest() == []
