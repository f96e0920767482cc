"""Historian benchmark: trend answers over a month (default) or a year (``--full``) of one
bearing at 10 s windows, and ingest rows/s against the monitor's record rate.

Stores: SQLite (the embedded default), DuckDB (the embedded alternative, through the same
SQL with a benchmark-only backend) and PostgreSQL (a throwaway local server, when installed).
The big databases are built once through the historian's own write path (batches of
5000) and cached (``$CLEARMON_BENCH_CACHE`` or ``/var/tmp/clearmon-bench``); a rebuild
happens only when the cache is missing.

``python bench/bench_historian.py [--full] [--quick] [--no-duckdb]`` or ``clearmon bench
--only historian``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import pwd
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from schemas.records import (
    INDICATOR_NAMES,
    BearingHealth,
    BearingIndicators,
    IndicatorRecord,
)
from service.historian.sql import SqlHistorian
from service.historian.url import open_historian

HOP_NS = 10 * 10**9
T0 = 1_704_067_200 * 10**9  # 2024-01-01T00:00:00Z
MONTH = 30 * 86400 // 10  # 259 200 windows
YEAR = 365 * 86400 // 10  # 3 153 600 windows
BUILD_BATCH = 5000
REPEAT = 7
GOAL_MS = 300.0
HEADROOM = 10.0


def cache_dir() -> Path:
    # not under /root: the PostgreSQL cluster runs as the postgres user, who must reach it
    d = Path(os.environ.get("CLEARMON_BENCH_CACHE") or "/var/tmp/clearmon-bench")
    d.mkdir(parents=True, exist_ok=True)
    return d


# ---- data -----------------------------------------------------------------------------------
def records(n: int, start: int = 0, bearing: str = "B1", seed: int = 0) -> Iterator[list[Any]]:
    """Windows ``start..start+n`` of one bearing and sensor, every indicator and a health,
    in batches of :data:`BUILD_BATCH` (built without validation: the values are valid)."""
    rng = np.random.default_rng(seed + start)
    for b0 in range(start, start + n, BUILD_BATCH):
        k = np.arange(b0, min(b0 + BUILD_BATCH, start + n))
        vals = rng.lognormal(0.0, 0.3, size=(k.size, len(INDICATOR_NAMES)))
        spikes = rng.random(k.size) < 0.001
        vals[spikes, 0] *= 50.0
        hi = rng.gamma(2.0, 1.0, size=k.size)
        out = []
        for i, kk in enumerate(k.tolist()):
            state = ("ok", "watch", "alarm")[(kk // 20_000) % 3] if kk >= 100 else "learning"
            health = BearingHealth.model_construct(
                state=state,
                health_index=float(hi[i]),
                deviations={"rms": float(hi[i]), "peak": float(hi[i]) / 2},
                indicator_states={"rms": state, "peak": state},
                onset_s=None,
                age_s=10.0 * kk,
                rul_s=max(1e9 - 10.0 * kk, 0.0),
                rul_low_s=5e8,
                rul_high_s=2e9,
                rul_source="prior",
                sensor_faults={},
                missing_sensors=[],
                baseline_windows=100,
            )
            ind = BearingIndicators.model_construct(
                **dict(zip(INDICATOR_NAMES, vals[i].tolist(), strict=True))
            )
            out.append(
                IndicatorRecord.model_construct(
                    version=1,
                    machine="bench",
                    sensor="acc1",
                    bearing=bearing,
                    window_start_ns=T0 + kk * HOP_NS,
                    window_s=10.0,
                    rpm=1500.0,
                    first_seq=kk * 100,
                    last_seq=kk * 100 + 99,
                    monitor="bench",
                    indicators=ind,
                    health=health,
                )
            )
        yield out


# ---- stores ---------------------------------------------------------------------------------
class DuckdbBackend:
    """DuckDB for the comparison only (the same SQL as SQLite and PostgreSQL)."""

    name = "duckdb"
    table_suffix = ""

    def __init__(self, path: str) -> None:
        import duckdb

        self.path = path
        self.conn: Any = None
        self.unavailable_errors: tuple[type[BaseException], ...] = (duckdb.IOException,)
        self._duckdb = duckdb

    def describe(self) -> str:
        return f"duckdb:{self.path}"

    def connect(self) -> None:
        self.conn = self._duckdb.connect(self.path)

    def begin(self, machines: Sequence[str]) -> None:
        self.conn.execute("BEGIN TRANSACTION")

    def commit(self) -> None:
        self.conn.execute("COMMIT")

    def rollback(self) -> None:
        try:
            self.conn.execute("ROLLBACK")
        except Exception:
            pass

    def load(self, table: str, columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        # one multi-row INSERT per 500 rows: DuckDB's executemany is ~10x slower
        one = "(" + ", ".join("?" * len(columns)) + ")"
        for i in range(0, len(rows), 500):
            part = rows[i : i + 500]
            flat = [v for row in part for v in row]
            self.conn.execute(
                f"INSERT INTO {table} ({', '.join(columns)}) VALUES "
                + ", ".join([one] * len(part)),
                flat,
            )

    def execute(self, text: str, params: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        cur = self.conn.execute(text, list(params))
        try:
            return list(cur.fetchall())
        except self._duckdb.InvalidInputException:
            return []

    def after_create(self) -> None:
        pass

    def flush(self) -> None:
        self.conn.execute("CHECKPOINT")

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
            self.conn = None


class LocalPostgres:
    """A local PostgreSQL cluster in the cache (as the ``postgres`` user when root)."""

    def __init__(self, base: Path) -> None:
        found = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"))
        if not found:
            raise FileNotFoundError("PostgreSQL is not installed (/usr/lib/postgresql/*/bin)")
        self.bindir = found[-1].parent
        self.base = base
        self.data = base / "data"
        self.user = "postgres" if os.geteuid() == 0 else None
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = int(s.getsockname()[1])

    def _run(self, *args: str) -> None:
        cmd = [str(self.bindir / args[0]), *args[1:]]
        if self.user:
            cmd = ["runuser", "-u", self.user, "--", *cmd]
        subprocess.run(cmd, check=True, capture_output=True, timeout=300)

    def start(self) -> None:
        self.base.mkdir(parents=True, exist_ok=True)
        if self.user:
            pw = pwd.getpwnam(self.user)
            os.chown(self.base, pw.pw_uid, pw.pw_gid)
        if not (self.data / "PG_VERSION").exists():
            shutil.rmtree(self.data, ignore_errors=True)
            self._run(
                "initdb",
                "-D",
                str(self.data),
                "-U",
                "postgres",
                "-A",
                "trust",
                "--locale=C",
                "-E",
                "UTF8",
            )
        if (self.data / "postmaster.pid").exists():  # left running by an interrupted run
            try:
                self._run("pg_ctl", "-D", str(self.data), "-m", "fast", "-w", "stop")
            except subprocess.CalledProcessError:
                pass
        opts = f"-c listen_addresses=127.0.0.1 -p {self.port} -k {self.base}"
        self._run(
            "pg_ctl", "-D", str(self.data), "-l", str(self.base / "log"), "-w", "-o", opts, "start"
        )

    def url(self, db: str) -> str:
        return f"postgresql://postgres@127.0.0.1:{self.port}/{db}"

    def create(self, db: str) -> str:
        import psycopg

        with psycopg.connect(self.url("postgres"), autocommit=True) as c:
            c.execute(f"DROP DATABASE IF EXISTS {db}")
            c.execute(f"CREATE DATABASE {db}")
        return self.url(db)

    def stop(self) -> None:
        self._run("pg_ctl", "-D", str(self.data), "-m", "fast", "-w", "stop")


def _timed_build(h: SqlHistorian, n: int) -> float:
    t0 = time.perf_counter()
    for batch in records(n):
        h.write(batch)
    h.flush()
    return n / (time.perf_counter() - t0)


def _cached(label: str, backend: str, n: int, opener: Callable[[bool], SqlHistorian]) -> dict:
    """Open the cached database, building it first (``opener(True)``: a fresh one)."""
    done = cache_dir() / f"{backend}-{label}.json"
    if done.exists():
        info = json.loads(done.read_text())
        info["cached"] = True
        return info | {"historian": opener(False)}
    h = opener(True)
    print(f"bench_historian: building {backend} {label} ({n} windows)...", file=sys.stderr)
    rate = _timed_build(h, n)
    info = {"windows": n, "build_rows_per_s": round(rate), "build_batch": BUILD_BATCH}
    done.write_text(json.dumps(info))
    return info | {"historian": h, "cached": False}


def _ms(fn: Callable[[], Any], repeat: int) -> dict[str, float]:
    fn()  # warm the cache
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return {"median_ms": round(statistics.median(ts), 2), "max_ms": round(max(ts), 2)}


def _queries(h: SqlHistorian, n: int, repeat: int) -> dict[str, Any]:
    end = T0 + n * HOP_NS
    mid = T0 + (n // 2) * HOP_NS
    out: dict[str, Any] = {}
    full = h.trend("bench", "B1", "msb_se", T0, end, max_points=1000)
    out["trend_all_1000"] = _ms(lambda: h.trend("bench", "B1", "msb_se", T0, end, 1000), repeat)
    out["trend_all_1000"] |= {"resolution_s": full.resolution_s, "points": len(full.points)}
    wk = h.trend("bench", "B1", "rms", mid, mid + 7 * 86400 * 10**9, max_points=1000)
    out["trend_week_1000"] = _ms(
        lambda: h.trend("bench", "B1", "rms", mid, mid + 7 * 86400 * 10**9, 1000), repeat
    ) | {"resolution_s": wk.resolution_s, "points": len(wk.points)}
    raw = h.trend("bench", "B1", "rms", end - 1000 * HOP_NS, end, max_points=1000)
    out["trend_raw_1000"] = _ms(
        lambda: h.trend("bench", "B1", "rms", end - 1000 * HOP_NS, end, 1000), repeat
    ) | {"resolution_s": raw.resolution_s, "points": len(raw.points)}
    out["health_all_1000"] = _ms(
        lambda: h.trend("bench", "B1", "health_index", T0, end, 1000), repeat
    )
    out["state_changes_all"] = _ms(lambda: h.state_changes("bench", "B1", T0, end), repeat)
    out["latest"] = _ms(lambda: h.latest("bench"), repeat)
    # the spike is kept: the served maximum is the raw maximum
    assert max(p.max for p in full.points if p.max is not None) > 10.0
    return out


def _ingest(h: SqlHistorian, n: int, batch: int) -> float:
    """rows/s of ``n`` new records (a second bearing) written in batches of ``batch``."""
    recs = [r for b in records(n, bearing="B2", seed=7) for r in b]
    t0 = time.perf_counter()
    for i in range(0, n, batch):
        h.write(recs[i : i + batch])
    return n / (time.perf_counter() - t0)


def monitor_record_rate() -> dict[str, Any]:
    """The monitor's peak record rate from bench/results.json: ingest with indicators on
    (frames/s x frame length / window length x bearings per window)."""
    res = json.loads((Path(__file__).parent / "results.json").read_text())
    mon = res["transport"]["monitor"]
    frame_s = res["transport"]["frame"]["frame_s"]
    window_s, bearings = res["dsp"]["window_s"], res["dsp"]["bearings"]
    rate = mon["frames_per_s"] * frame_s / window_s * bearings
    return {
        "records_per_s": round(rate, 1),
        "from": f"transport.monitor: {mon['frames_per_s']} frames/s of {frame_s} s, "
        f"{window_s} s windows, {bearings} bearings",
    }


def run(quick: bool = False, full: bool = False, duckdb: bool = True) -> dict[str, Any]:
    """Build (or reuse) the stores, time the queries and the ingest."""
    repeat = 3 if quick else REPEAT
    sizes = {"month": MONTH} | ({"year": YEAR} if full else {})
    n_ingest = 5000 if quick else 20_000
    out: dict[str, Any] = {"monitor": monitor_record_rate(), "goal_ms": GOAL_MS}
    need = out["monitor"]["records_per_s"] * HEADROOM
    tmp = Path(tempfile.mkdtemp(prefix="bench-historian-"))
    pg: LocalPostgres | None = None
    try:
        stores: list[tuple[str, Callable[[str, bool], SqlHistorian]]] = []

        def sqlite(label: str, fresh: bool) -> SqlHistorian:
            p = cache_dir() / f"historian-{label}.db"
            if fresh:
                for q in p.parent.glob(p.name + "*"):
                    q.unlink()
            return open_historian(f"sqlite:///{p}")

        stores.append(("sqlite", sqlite))
        if duckdb and importlib.util.find_spec("duckdb") is None:
            out["duckdb"] = {"skipped": "duckdb is not installed (pip install duckdb)"}
            duckdb = False
        if duckdb:

            def duck(label: str, fresh: bool) -> SqlHistorian:
                p = cache_dir() / f"historian-{label}.duckdb"
                if fresh and p.exists():
                    p.unlink()
                return SqlHistorian(DuckdbBackend(str(p)))

            stores.append(("duckdb", duck))
        try:
            pg = LocalPostgres(cache_dir() / "postgres")
            pg.start()
        except (FileNotFoundError, subprocess.CalledProcessError) as exc:
            err = getattr(exc, "stderr", b"") or b""
            out["postgresql"] = {"skipped": f"{exc} {err.decode(errors='replace')[-500:]}"}
            pg = None
        if pg is not None:
            server = pg

            def postgres(label: str, fresh: bool) -> SqlHistorian:
                url = server.create(f"bench_{label}") if fresh else server.url(f"bench_{label}")
                return open_historian(url)

            stores.append(("postgresql", postgres))
        for name, opener in stores:
            res: dict[str, Any] = {}
            for label, n in sizes.items():
                info = _cached(label, name, n, lambda fresh, o=opener, lb=label: o(lb, fresh))
                h = info.pop("historian")
                try:
                    res[label] = info | _queries(h, n, repeat)
                    res[label]["goal_met"] = res[label]["trend_all_1000"]["median_ms"] < GOAL_MS
                finally:
                    h.close()
            # ingest into an empty store: the writer's batches (1000) and one record a write
            if name == "sqlite":
                fresh_h = open_historian(f"sqlite:///{tmp}/ingest.db")
            elif name == "duckdb":
                fresh_h = SqlHistorian(DuckdbBackend(str(tmp / "ingest.duckdb")))
            else:
                assert pg is not None
                fresh_h = open_historian(pg.create("bench_ingest"))
            try:
                r1000 = _ingest(fresh_h, n_ingest, 1000)
                # DuckDB: ~5 single-record writes/s (a transaction of ~15 statements each)
                n1 = 50 if name == "duckdb" else (500 if quick else 2000)
                r1 = _ingest_single(fresh_h, n1)
            finally:
                fresh_h.close()
            res["ingest_rows_per_s_batch_1000"] = round(r1000)
            res["ingest_rows_per_s_batch_1"] = round(r1)
            res["ingest_ratio_to_monitor"] = round(r1000 / out["monitor"]["records_per_s"], 1)
            res["ingest_goal_met"] = r1000 >= need
            out[name] = res
    finally:
        if pg is not None:
            pg.stop()
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def _ingest_single(h: SqlHistorian, n: int) -> float:
    recs = [r for b in records(n, start=10**7, bearing="B3", seed=9) for r in b]
    t0 = time.perf_counter()
    for r in recs:
        h.write([r])
    return n / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--full", action="store_true", help="also a year of 10 s windows (3.15 M)")
    p.add_argument("--quick", action="store_true", help="fewer repeats, smaller ingest")
    p.add_argument("--no-duckdb", action="store_true", help="leave DuckDB out")
    a = p.parse_args()
    print(json.dumps(run(quick=a.quick, full=a.full, duckdb=not a.no_duckdb), indent=1))


if __name__ == "__main__":
    main()
