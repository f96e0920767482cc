"""A real monitor on loopback Zenoh writing to a historian (``--historian``): every record it
computes is stored; a historian that is down never stops it, and it says so in its status,
in ``/readyz`` and in ``/metrics``."""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest
from _fixtures import MACHINE, gear_signal
from _util import clearmon, free_port, wait_for
from conftest_api import loopback_config
from fastapi.testclient import TestClient

from dashboard_api import build_settings, create_app
from dashboard_api.zenoh_client import MonitorClient
from schemas import keys
from schemas.frames import encode_frame
from schemas.machine import MachineConfig
from schemas.records import HEALTH_STATES, RUL_SOURCES, IndicatorRecord
from service import monitor as monitor_mod
from service import zenoh_io
from service.historian.url import open_historian
from service.history import parse_trend_query

FS = 5120.0
T0 = 1_700_000_000_000_000_000


def frames(seconds: float, t0: int = T0, seq0: int = 0) -> list[bytes]:
    """Frames of 512 samples of the synthetic gearbox signal, from ``t0``."""
    x = gear_signal(int(seconds * FS), FS)
    return [
        encode_frame(
            "stream-rig",
            "acc1",
            seq0 + k,
            t0 + round(lo / FS * 1e9),
            FS,
            x[lo : lo + 512],
            unit="g",
        )
        for k, lo in enumerate(range(0, x.size, 512))
    ]


def feed(port: int, raws: list[bytes]) -> None:
    """Publish frames to the monitor listening on ``port``."""
    with zenoh_io.open_node(zenoh_io.loopback_options(port, serve=False)) as feeder:
        pub = feeder.publisher(keys.frames("stream-rig", "acc1"))
        assert wait_for(lambda: pub.matching)
        for raw in raws:
            pub.put(raw)


def key(r: IndicatorRecord) -> tuple[str, str, int]:
    return (r.bearing, r.sensor, r.window_start_ns)


def test_monitor_writes_every_record_to_sqlite(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'h.db'}"
    port = free_port()
    settings = monitor_mod.MonitorSettings(
        monitor_id="h1", status_interval_s=0.3, historian_url=url
    )
    emitted: list[IndicatorRecord] = []
    with monitor_mod.Monitor(MACHINE, zenoh_io.loopback_options(port, serve=True), settings) as mon:
        inner = mon.core.on_records

        def spy(records: list[IndicatorRecord]) -> None:
            emitted.extend(records)
            inner(records)

        mon.core.on_records = spy
        feed(port, frames(2.5))
        assert wait_for(lambda: mon.core.counters.windows_computed == 4)
        assert mon.historian is not None
        assert wait_for(lambda: mon.historian is not None and mon.historian.status().written == 8)
        st = mon.status()
        assert (st.historian_ok, st.historian_error, st.historian_lost) == (True, None, 0)
        assert st.historian_queued == 0
    assert len(emitted) == 8  # 4 windows x 2 bearings x 1 sensor
    h = open_historian(url)
    try:
        stored = sorted(h.records("stream-rig"), key=key)
    finally:
        h.close()
    assert [r.model_dump() for r in stored] == [r.model_dump() for r in sorted(emitted, key=key)]


def test_monitor_without_historian_reports_none() -> None:
    port = free_port()
    settings = monitor_mod.MonitorSettings(monitor_id="h0", status_interval_s=0.3)
    with monitor_mod.Monitor(MACHINE, zenoh_io.loopback_options(port, serve=True), settings) as mon:
        st = mon.status()
        assert mon.historian is None
        assert (st.historian_ok, st.historian_error, st.historian_lost) == (None, None, None)


def test_historian_down_never_stops_the_monitor() -> None:
    """A PostgreSQL URL whose server is not there: windows are computed all the same, the
    status says the historian fails, the 8 records overflow a queue of 3 (5 lost), and the API
    lists it as a problem of ``/readyz`` and exports the loss."""
    dead = free_port()
    url = f"postgresql://clearmon@127.0.0.1:{dead}/clearmon?connect_timeout=2"
    port = free_port()
    settings = monitor_mod.MonitorSettings(
        monitor_id="hd",
        status_interval_s=0.3,
        historian_url=url,
        historian_max_records=3,
        historian_close_s=0.5,
    )
    with monitor_mod.Monitor(MACHINE, zenoh_io.loopback_options(port, serve=True), settings) as mon:
        feed(port, frames(2.5))
        assert wait_for(lambda: mon.core.counters.windows_computed == 4)
        assert wait_for(lambda: mon.status().historian_lost == 5)
        st = mon.status()
        assert st.historian_ok is False
        assert st.historian_error is not None and "Unavailable" in st.historian_error
        assert st.historian_queued == 3
        assert st.storage_ok is True
        client = MonitorClient.open(loopback_config([], [f"tcp/127.0.0.1:{port}"]))
        try:
            assert wait_for(
                lambda: any(c.status.historian_lost == 5 for c in client.statuses().values())
            )
            api = TestClient(create_app(build_settings(), client), base_url="http://127.0.0.1")
            r = api.get("/readyz")
            assert r.status_code == 503
            (problem,) = r.json()["problems"]
            assert problem.startswith("stream-rig/hd: historian error: HistorianUnavailable")
            assert problem.endswith("(3 record(s) queued, 5 lost)")
            text = api.get("/metrics").text
            lab = '{machine="stream-rig",monitor="hd"}'
            assert f"clearmon_monitor_historian_lost_total{lab} 5" in text
            assert f"clearmon_monitor_historian_ok{lab} 0" in text
            assert f"clearmon_monitor_windows_computed_total{lab} 4" in text
        finally:
            client.close()
    # closed while down: the 3 still queued are lost too
    assert mon.historian is not None and mon.historian.status().lost == 8


def test_cli_refuses_a_bad_historian_url(tmp_path: Path) -> None:
    proc = clearmon(
        "monitor",
        "--machine",
        "paper-spur",
        "--log-dir",
        str(tmp_path),
        "--historian",
        "mysql://db/x",
    )
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert "historian url: scheme must be one of sqlite://, postgresql://, postgres://" in out


@pytest.mark.parametrize("days", ["-1", "nan"])
def test_cli_refuses_a_bad_reload_window(
    days: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from clearmon.cli import main

    argv = ["monitor", "--machine", "paper-spur", "--log-dir", str(tmp_path)]
    assert main([*argv, f"--history-reload-d={days}"]) == 2
    assert f"--history-reload-d must be >= 0 (days), got {float(days)}" in capsys.readouterr().err


def _ns(iso: str) -> int:
    dt = datetime.fromisoformat(iso.replace("Z", "+00:00"))
    return (dt - datetime(1970, 1, 1, tzinfo=UTC)) // timedelta(microseconds=1) * 1000


@contextmanager
def monitor_into_historian(
    tmp_path: Path, machine: MachineConfig, monitor_id: str
) -> Iterator[tuple[str, list[IndicatorRecord], MonitorClient]]:
    """A real monitor of ``machine`` that has taken 10 s of frames (19 windows of 2 bearings)
    into an SQLite historian of 1 s and 2 s rollups: the historian's URL, the records the
    monitor emitted, and a client of its Zenoh network (the monitor runs until the exit)."""
    url = f"sqlite:///{tmp_path / 'h.db'}"
    open_historian(url, resolutions_s=(1, 2)).close()  # resolutions fixed at creation
    port = free_port()
    settings = monitor_mod.MonitorSettings(
        monitor_id=monitor_id, status_interval_s=0.3, historian_url=url
    )
    emitted: list[IndicatorRecord] = []
    with monitor_mod.Monitor(machine, zenoh_io.loopback_options(port, serve=True), settings) as mon:
        inner = mon.core.on_records

        def spy(records: list[IndicatorRecord]) -> None:
            emitted.extend(records)
            inner(records)

        mon.core.on_records = spy
        feed(port, frames(10.0))
        assert wait_for(lambda: mon.core.counters.windows_computed == 19)
        assert wait_for(lambda: mon.historian is not None and mon.historian.status().written == 38)
        client = MonitorClient.open(loopback_config([], [f"tcp/127.0.0.1:{port}"]))
        try:
            assert wait_for(lambda: client.monitor_infos("stream-rig"))
            yield url, emitted, client
        finally:
            client.close()


def test_api_trend_from_the_historian_a_monitor_writes(tmp_path: Path) -> None:
    """The monitor writes into an SQLite historian of 1 s and 2 s rollups; the API over it
    serves the whole range raw (equal to the records the monitor computed), and within a
    small ``max_points`` the 2 s rollup, equal to numpy's min/mean/max/count per bucket."""
    with monitor_into_historian(tmp_path, MACHINE, "ha") as (url, emitted, client):
        app = create_app(build_settings(historian_url=url, cache_s=0), client)
        with TestClient(app, base_url="http://127.0.0.1") as api:
            base = "/api/machines/stream-rig/bearings/B1/trend"
            recs = sorted((r for r in emitted if r.bearing == "B1"), key=key)
            assert len(recs) == 19
            t = api.get(base, params={"indicator": "rms"}).json()
            assert t["resolution_s"] == 0 and t["total"] == 19 and t["next"] is None
            assert [_ns(p["time"]) for p in t["points"]] == [r.window_start_ns for r in recs]
            assert [p["value"] for p in t["points"]] == [r.indicators.rms for r in recs]
            assert all(p["count"] == 1 for p in t["points"])
            assert t["sensor"] == "acc1"
            # the same through the monitor (no historian): the same values
            plain = TestClient(
                create_app(build_settings(cache_s=0), client), base_url="http://127.0.0.1"
            )
            m = plain.get(base, params={"indicator": "rms"}).json()
            assert "resolution_s" not in m
            assert [p["value"] for p in m["points"]] == [p["value"] for p in t["points"]]

            t_ns = np.array([r.window_start_ns for r in recs])
            v = np.array([r.indicators.rms for r in recs])
            n1 = np.unique(t_ns // 1_000_000_000).size
            b2 = t_ns // 2_000_000_000
            assert np.unique(b2).size < n1 - 1
            t = api.get(base, params={"indicator": "rms", "max_points": n1 - 1}).json()
            assert t["resolution_s"] == 2 and t["max_points"] == n1 - 1
            got = [
                (
                    _ns(p["time"]),
                    p["min"],
                    p["value"],
                    p["max"],
                    p["count"],
                )
                for p in t["points"]
            ]
            want = [
                (
                    int(b) * 2_000_000_000,
                    v[b2 == b].min(),
                    v[b2 == b].mean(),
                    v[b2 == b].max(),
                    int((b2 == b).sum()),
                )
                for b in np.unique(b2)
            ]
            assert len(got) == len(want) == np.unique(b2).size
            for g, w in zip(got, want, strict=True):
                assert g[0] == w[0] and g[4] == w[4]
                assert g[1] == w[1] and g[3] == w[3]
                assert g[2] == pytest.approx(w[2], rel=1e-12)
            # a health series too: one per bearing
            hi = api.get(base, params={"indicator": "health_index"}).json()
            assert hi["resolution_s"] == 0 and hi["sensor"] is None and hi["total"] == 19


def test_api_trend_historian_down_is_503() -> None:
    port = free_port()
    settings = monitor_mod.MonitorSettings(monitor_id="hx", status_interval_s=0.3)
    with monitor_mod.Monitor(MACHINE, zenoh_io.loopback_options(port, serve=True), settings):
        client = MonitorClient.open(loopback_config([], [f"tcp/127.0.0.1:{port}"]))
        try:
            assert wait_for(lambda: client.monitor_infos("stream-rig"))
            dead = f"postgresql://clearmon@127.0.0.1:{free_port()}/x?connect_timeout=2"
            app = create_app(build_settings(historian_url=dead), client)
            with TestClient(app, base_url="http://127.0.0.1") as api:
                r = api.get("/api/machines/stream-rig/bearings/B1/trend")
                assert r.status_code == 503
                assert r.json()["detail"].startswith("historian unavailable:")
        finally:
            client.close()


def test_restart_rebuilds_the_history_from_the_historian(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A monitor that logged 19 windows to MCAP and to a historian, restarted: with the
    historian its trend history is read from it, and equals the one read from the logs."""
    url = f"sqlite:///{tmp_path / 'h.db'}"
    logs = tmp_path / "logs"
    port = free_port()
    s = monitor_mod.MonitorSettings(
        monitor_id="hr", status_interval_s=0.3, log_dir=logs, historian_url=url
    )
    with monitor_mod.Monitor(MACHINE, zenoh_io.loopback_options(port, serve=True), s) as mon:
        feed(port, frames(10.0))
        assert wait_for(lambda: mon.core.counters.windows_computed == 19)
    answers = {}
    caplog.set_level(logging.INFO, logger="service.monitor.node")
    for name, url_or_none in (("historian", url), ("logs", None)):
        s2 = monitor_mod.MonitorSettings(monitor_id="hr", log_dir=logs, historian_url=url_or_none)
        with monitor_mod.Monitor(
            MACHINE, zenoh_io.loopback_options(free_port(), serve=True), s2
        ) as again:
            q = parse_trend_query({"indicator": "rms", "limit": "100"})
            answers[name] = [
                (again.history.count(b.id), again.history.query_json(b.id, q))
                for b in MACHINE.bearings
            ]
            for series in ("msb_se", "velocity_rms", "health_index", "rul_s", "state"):
                qs = parse_trend_query({"indicator": series, "limit": "100"})
                answers[name] += [again.history.query_json(b.id, qs) for b in MACHINE.bearings]
            answers[name] += [again.history.latest(b.id) for b in MACHINE.bearings]
            assert again.core.health.header_metadata()  # health resumed from the logs
    assert [n for n, _ in answers["historian"][:2]] == [19, 19]
    assert answers["historian"] == answers["logs"]
    # restarted with a short reload window: only the windows that start within it of each
    # bearing's latest are read into memory (the rest stay in the historian for the API)
    hop_s = MACHINE.indicator.hop_s
    s3 = monitor_mod.MonitorSettings(
        monitor_id="hr", log_dir=logs, historian_url=url, history_reload_s=4 * hop_s
    )
    with monitor_mod.Monitor(MACHINE, zenoh_io.loopback_options(free_port(), serve=True), s3) as m3:
        assert [m3.history.count(b.id) for b in MACHINE.bearings] == [5, 5]  # latest - 4 hops on
        assert [m3.history.latest(b.id) for b in MACHINE.bearings] == answers["logs"][-2:]
    text = caplog.text
    assert "trend history rebuilt from the historian: 38 records (38 new)" in text
    assert text.count(f"trend history rebuilt from {logs}: 38 records (38 new)") == 1


def test_api_health_series_changes_and_monotonicity_from_the_historian(tmp_path: Path) -> None:
    """A monitor (baseline of 5 windows) writes an SQLite historian of 1 s and 2 s rollups;
    the API over it answers the coded health series, the state changes, the monotonicity and
    Table 11 from the historian, equal to the API over the monitor alone and to the records
    the monitor computed; above the point budget the state code of a bucket is its worst."""
    machine = MACHINE.model_copy(
        update={"health": MACHINE.health.model_copy(update={"baseline_windows": 5})}
    )
    with monitor_into_historian(tmp_path, machine, "hh") as (url, emitted, client):
        hist = TestClient(
            create_app(build_settings(historian_url=url, cache_s=0), client),
            base_url="http://127.0.0.1",
        )
        plain = TestClient(
            create_app(build_settings(cache_s=0), client), base_url="http://127.0.0.1"
        )
        recs = sorted((r for r in emitted if r.bearing == "B1"), key=key)
        assert len(recs) == 19 and all(r.health is not None for r in recs)
        states = [r.health.state for r in recs if r.health is not None]
        codes = [float(HEALTH_STATES.index(s)) for s in states]
        base = "/api/machines/stream-rig/bearings/B1"
        # the coded series, raw: the monitor's codes
        for series, want in (
            ("state", codes),
            (
                "rul_source",
                [
                    None
                    if r.health is None or r.health.rul_source is None
                    else float(RUL_SOURCES.index(r.health.rul_source))
                    for r in recs
                ],
            ),
        ):
            h = hist.get(f"{base}/trend", params={"indicator": series}).json()
            m = plain.get(f"{base}/trend", params={"indicator": series}).json()
            assert h["resolution_s"] == 0 and "resolution_s" not in m
            assert [p["value"] for p in h["points"]] == want == [p["value"] for p in m["points"]]
            assert [p["time"] for p in h["points"]] == [p["time"] for p in m["points"]]
        # above the budget: the 2 s buckets of the health series, the worst state of each
        t_ns = np.array([r.window_start_ns for r in recs])
        b2 = t_ns // 2_000_000_000
        c = np.array(codes)
        n1 = np.unique(t_ns // 1_000_000_000).size
        h = hist.get(f"{base}/trend", params={"indicator": "state", "max_points": n1 - 1})
        hi = hist.get(
            f"{base}/trend", params={"indicator": "health_index", "max_points": n1 - 1}
        ).json()
        h = h.json()
        assert h["resolution_s"] == hi["resolution_s"] == 2
        assert [p["time"] for p in h["points"]] == [p["time"] for p in hi["points"]]
        got = [(_ns(p["time"]), p["value"], p["min"], p["count"]) for p in h["points"]]
        want_b = [
            (int(b) * 2_000_000_000, c[b2 == b].max(), c[b2 == b].min(), int((b2 == b).sum()))
            for b in np.unique(b2)
        ]
        assert got == want_b
        assert {p["value"] for p in h["points"]} == {0.0, 1.0}  # learning, then ok
        # the state changes: None -> learning at the first window, learning -> ok after 5
        want_changes = [(recs[0].window_start_ns, None, "learning")] + [
            (r.window_start_ns, a, b)
            for r, a, b in zip(recs[1:], states, states[1:], strict=False)
            if a != b
        ]
        assert [x[1:] for x in want_changes] == [(None, "learning"), ("learning", "ok")]
        assert want_changes[1][0] == recs[5].window_start_ns
        for api, source in ((hist, "historian"), (plain, "monitor")):
            r = api.get(f"{base}/state-changes").json()
            assert r["source"] == source
            assert [
                (c["window_start_ns"], c["from_state"], c["to_state"]) for c in r["changes"]
            ] == want_changes
            assert [_ns(c["time"]) for c in r["changes"]] == [w[0] for w in want_changes]
        # a range after the first change: only the second
        start = datetime.fromtimestamp(recs[2].window_start_ns / 1e9, UTC).isoformat()
        r = hist.get(f"{base}/state-changes", params={"start": start}).json()
        assert [(c["from_state"], c["to_state"]) for c in r["changes"]] == [("learning", "ok")]
        assert hist.get(f"{base}/state-changes", params={"start": "x"}).status_code == 422
        assert hist.get("/api/machines/stream-rig/bearings/B9/state-changes").status_code == 404
        # monotonicity and Table 11: the same numbers from the historian as from the monitor
        for ind, n in (("rms", 19), ("msb_se", 19), ("health_index", 19 - 5)):
            for q in ({}, {"method": "rank", "instants": 5}):
                h = hist.get(f"{base}/monotonicity", params={"indicator": ind, **q}).json()
                m = plain.get(f"{base}/monotonicity", params={"indicator": ind, **q}).json()
                assert h == m and h["n"] == n and h["value"] is not None
        h = hist.get("/api/machines/stream-rig/monotonicity").json()
        assert h == plain.get("/api/machines/stream-rig/monotonicity").json()
        v = [r.indicators.rms for r in recs]
        assert h["rows"][0]["cells"]["rms"]["n"] == len(v) == 19


def test_monitor_prunes_its_historian_by_records_max_age(tmp_path: Path) -> None:
    """``[retention] records_max_age_d``: the monitor's historian writer deletes the
    machine's windows older than the age (every ``historian_prune_every_s``): of two runs a
    day apart, with the cutoff between them, only the second run's records stay."""
    url = f"sqlite:///{tmp_path / 'h.db'}"
    day = 86_400 * 10**9
    cutoff = T0 + day // 2
    age_d = (time.time_ns() - cutoff) / day  # the cutoff moves on by the test's seconds only
    machine = MACHINE.model_copy(
        update={"retention": MACHINE.retention.model_copy(update={"records_max_age_d": age_d})}
    )
    port = free_port()
    settings = monitor_mod.MonitorSettings(
        monitor_id="hp", status_interval_s=0.3, historian_url=url, historian_prune_every_s=0.5
    )
    first, second = frames(10.0), frames(10.0, t0=T0 + day, seq0=1000)
    with monitor_mod.Monitor(machine, zenoh_io.loopback_options(port, serve=True), settings) as mon:
        feed(port, first)
        assert wait_for(lambda: mon.historian is not None and mon.historian.status().written == 38)
        time.sleep(0.6)  # the next write prunes
        feed(port, second)
        assert wait_for(lambda: mon.core.counters.windows_computed == 38)
        assert wait_for(lambda: mon.historian is not None and mon.historian.status().written == 76)
    with open_historian(url) as h:
        t = sorted(r[3] for r in h.table_rows("records"))
        assert len(t) == 38 and t[0] >= T0 + day  # the second run's 19 windows x 2 bearings
        assert all(r[2] >= T0 + day for r in h.table_rows("health"))
        assert h.trend("stream-rig", "B1", "rms", max_points=None).points[0].t_ns == t[0]
        assert all(r[4] + r[3] * 10**9 > cutoff for r in h.table_rows("rollups"))
