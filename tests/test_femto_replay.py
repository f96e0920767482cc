"""A real FEMTO run to failure replayed through the pipeline answers what ``clearmon analyze``
answers: ``clearmon simulate --dataset BearingX_Y.npz`` -> ``clearmon monitor`` (MCAP logs) ->
``clearmon api``, window by window, for the bearing's health (state, health index, onset, RUL
band and its source) and the indicators.

Bearing3_1 (515 snapshots, 0.1 s every 10 s) goes through the whole health life cycle at the
femto preset: 100 windows learning, ``ok`` with the life prior's RUL, ``watch`` from window
240 and ``alarm`` for the last 20 windows (the states of the preset's high band,
``hf_energy``); the RUL follows the preset's ``rul_indicators`` (``rms``, ``peak``): the priors'
answer until the last 20 windows, the degradation model's in them. Ages are
differences of window times, so the replay must keep each snapshot's start (its offset in the
run); with the first record at a whole second the monitor's times in seconds are exact and the
answers equal analyze's bit for bit.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import time
import urllib.request
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _ci import require
from _util import clearmon, free_port, wait_for

from clearmon.processes import stop_process
from schemas import keys
from schemas.records import HEALTH_SERIES, MonitorStatus
from service.storage.reader import iter_records
from service.zenoh_io import loopback_options, open_node

pytestmark = [pytest.mark.slow, pytest.mark.data]

RUN = "femto/learning/Bearing3_1.npz"
SNAPSHOTS = 515
SENSORS = ("horiz", "vert")
BEARING = "bearing"
T0_NS = 1_700_000_000 * 10**9  # a whole second: the monitor's times in seconds are exact
HEALTH_FIELDS = (
    "state",
    "health_index",
    "deviations",
    "indicator_states",
    "onset_s",
    "age_s",
    "rul_s",
    "rul_low_s",
    "rul_high_s",
    "rul_source",
    "sensor_faults",
    "missing_sensors",
    "baseline_windows",
)
API_FIELDS = (
    "state",
    "health_index",
    "onset_s",
    "age_s",
    "rul_s",
    "rul_low_s",
    "rul_high_s",
    "rul_source",
)
ANALYZE = [sys.executable, "-m", "clearmon.cli", "analyze"]


def _http(url: str) -> Any:
    with urllib.request.urlopen(url, timeout=30) as r:
        return json.loads(r.read())


def _iso_ns(text: str) -> int:
    t = datetime.fromisoformat(text.replace("Z", "+00:00")).astimezone(UTC)
    return round(t.replace(microsecond=0).timestamp()) * 10**9 + t.microsecond * 1000


def test_replayed_femto_run_has_the_health_of_analyze(tmp_path: Path, shared_data: Path):
    run = shared_data / RUN
    require(run.is_file(), f"{run} is not present")
    # the reference: `clearmon analyze --json` on the same file, run beside the pipeline
    analyze_out = tmp_path / "analyze.jsonl"
    with analyze_out.open("w") as fh:
        ana = subprocess.Popen(
            [*ANALYZE, str(run), "--machine", "femto", "--json"],
            stdout=fh,
            stderr=subprocess.DEVNULL,
            stdin=subprocess.DEVNULL,
        )
    port, http_port = free_port(), free_port()
    ep = f"tcp/127.0.0.1:{port}"
    logs = tmp_path / "logs"
    mon = clearmon(
        "monitor",
        "--machine",
        "femto",
        "--log-dir",
        str(logs),
        "--monitor-id",
        "femto-replay",
        "--status-interval",
        "0.5",
        "--listen",
        ep,
        output=tmp_path / "monitor.log",
        log_level="INFO",
    )
    api = clearmon(
        "api",
        "--host",
        "127.0.0.1",
        "--port",
        str(http_port),
        "--connect",
        ep,
        output=tmp_path / "api.log",
    )
    base = f"http://127.0.0.1:{http_port}/api/machines/femto"
    try:
        with open_node(loopback_options(port, serve=False)) as client:
            statuses: list[MonitorStatus] = []
            client.subscribe(
                keys.status("femto", "femto-replay"),
                lambda k, p: statuses.append(MonitorStatus.model_validate_json(p)),
            )
            assert wait_for(
                lambda: client.alive(keys.alive("femto", "femto-replay")) != [], 30.0
            ), (tmp_path / "monitor.log").read_text()[-3000:]
            sim = clearmon(
                "simulate",
                "--machine",
                "femto",
                "--dataset",
                str(run),
                "--rate",
                "max",
                "--start-ns",
                str(T0_NS),
                "--connect",
                ep,
                log_level="INFO",
            )
            out, _ = sim.communicate(timeout=120)
            assert sim.returncode == 0, out[-3000:]
            n_windows = SNAPSHOTS * len(SENSORS)
            assert wait_for(
                lambda: bool(statuses) and statuses[-1].windows_computed >= n_windows, 60.0
            ), statuses[-1:]
            assert statuses[-1].windows_computed == n_windows
            assert statuses[-1].frames_dropped == {}
        # the API serves what the monitor computed
        assert wait_for(lambda: _api_ready(base), 30.0), (tmp_path / "api.log").read_text()[-3000:]
        api_series = {
            name: _http(f"{base}/bearings/{BEARING}/trend?indicator={name}&limit=1000")
            for name in HEALTH_SERIES
        }
        api_health = _http(f"{base}/bearings/{BEARING}/health")
    finally:
        stop_process(api, timeout_s=30.0)
        stop_process(mon, timeout_s=30.0)
    assert ana.wait(120) == 0
    rows = [json.loads(line) for line in analyze_out.read_text().splitlines()]
    assert len(rows) == SNAPSHOTS * len(SENSORS)

    logged = {(r.sensor, r.window_start_ns): r for r in iter_records(logs)}
    assert len(logged) == len(rows)
    # the replay kept every snapshot's start: window times are the run's, 10 s apart
    starts = sorted({t for _, t in logged})
    assert len(starts) == SNAPSHOTS
    assert {b - a for a, b in itertools.pairwise(starts)} == {10 * 10**9}
    expected_keys = {(r["sensor"], T0_NS + round(r["run_time_s"] * 1e9)) for r in rows}
    assert set(logged) == expected_keys

    # per window and sensor: the logged health and indicators are analyze's, exactly
    per_window: dict[int, dict[str, Any]] = {}
    for row in rows:
        t_ns = T0_NS + round(row["run_time_s"] * 1e9)
        rec = logged[(row["sensor"], t_ns)]
        want = row["bearings"][BEARING]
        got_health = rec.health.model_dump(mode="json")
        for name in HEALTH_FIELDS:
            assert got_health[name] == want["health"][name], (name, row["sensor"], t_ns)
        got_ind = rec.indicators.model_dump(mode="json")
        assert got_ind == {k: want[k] for k in got_ind}, (row["sensor"], t_ns)
        # both sensors' rows of a window carry the same (fused) health
        assert per_window.setdefault(t_ns, want["health"]) == want["health"]

    # the run covers the whole life cycle, so every part of the answer was compared
    seq = [per_window[t] for t in sorted(per_window)]
    assert [h["state"] for h in seq[:100]] == ["learning"] * 100
    assert all(h["rul_s"] is None for h in seq[:100])
    assert seq[100]["state"] == "ok" and seq[100]["rul_source"] == "prior"
    assert [h["state"] for h in seq[100:]] == ["ok"] * 140 + ["watch"] * 255 + ["alarm"] * 20
    assert [h["rul_source"] for h in seq[100:]] == ["prior"] * 395 + ["model"] * 20
    assert seq[-1]["onset_s"] is not None and seq[-1]["onset_s"] < seq[-1]["age_s"]
    assert seq[-1]["rul_low_s"] < seq[-1]["rul_s"] < seq[-1]["rul_high_s"]

    # the API's health series (one point per window) and its latest health are the same
    for name, page in api_series.items():
        assert page["total"] == SNAPSHOTS and page["next"] is None, name
        got = {_iso_ns(p["time"]): p["value"] for p in page["points"]}
        assert got == {t: h[name] for t, h in per_window.items()}, name
    last = seq[-1]
    for name in API_FIELDS:
        assert api_health[name] == last[name], name


def _api_ready(base: str) -> bool:
    try:
        page = _http(f"{base}/bearings/{BEARING}/trend?indicator=rul_s&limit=1")
    except OSError:
        return False
    return page.get("total") == SNAPSHOTS


def test_demo_plays_a_femto_run_to_its_end(tmp_path: Path, shared_data: Path):
    """``clearmon demo --machine femto --dataset RUN --until-done``: the first 150 snapshots of
    Bearing3_1 (the FEMTO .npz layout) through simulator, monitor and API, then exit 0."""
    src = shared_data / RUN
    require(src.is_file(), f"{src} is not present")
    n = 150
    with np.load(src) as z:
        run = tmp_path / "Bearing3_1.npz"  # the name gives the run's condition (1500 rpm)
        np.savez(
            run,
            acc_milli_g=z["acc_milli_g"][:n],
            time_of_day=z["time_of_day"][:n],
            names=z["names"][:n],
        )
    data = tmp_path / "data"
    port = free_port()
    t = time.monotonic()
    p = clearmon(
        "demo",
        "--machine",
        "femto",
        "--dataset",
        str(run),
        "--until-done",
        "--port",
        str(port),
        "--data-dir",
        str(data),
    )
    try:
        out, _ = p.communicate(timeout=120)
    finally:
        stop_process(p, timeout_s=30.0)
    elapsed = time.monotonic() - t
    assert p.returncode == 0, out[-3000:]
    assert elapsed < 60, elapsed
    assert f"dashboard at http://127.0.0.1:{port}/" in out
    assert f"all {n * len(SENSORS)} windows computed" in out
    # the final health, from the API: learned over 100 windows, then ok with the prior's RUL
    (line,) = [ln for ln in out.splitlines() if ln.startswith(f"{BEARING}: ")]
    assert line.startswith(f"{BEARING}: OK       index ")
    assert "age 0.4 h" in line and line.endswith(", prior)")
    # a fresh log folder for the run, holding every window of both sensors
    (logs,) = (data / "mcap").glob("Bearing3_1-*")
    recs = list(iter_records(logs))
    assert len({(r.sensor, r.window_start_ns) for r in recs}) == n * len(SENSORS)
    assert {r.health.state for r in recs} == {"learning", "ok"}
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    assert str(data) not in ps  # no process of the demo left
