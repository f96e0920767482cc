"""PostgreSQL end to end, every part a real process: ``clearmon monitor --historian
postgresql://...`` on a real server (``tests/_postgres.py``) writes what it computes,
``clearmon api --historian`` reads trends, rollups and state changes from it, and a
restarted monitor rebuilds its trend history from the historian, then goes on writing."""

from __future__ import annotations

import json
import signal
import subprocess
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _fixtures import MACHINE
from _postgres import postgres_server
from _util import clearmon, free_port, wait_for
from test_monitor_historian import T0, frames

from schemas import keys
from schemas.machine import machine_to_toml
from schemas.records import IndicatorRecord
from service.historian.url import open_historian
from service.zenoh_io import TransportOptions, open_node

pytestmark = pytest.mark.slow


def _get(url: str) -> Any:
    with urllib.request.urlopen(url, timeout=5) as r:
        return json.loads(r.read())


def _stop(proc: subprocess.Popen) -> int:
    proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def test_monitor_and_api_on_postgresql_with_a_restart(tmp_path: Path) -> None:
    machine_file = tmp_path / "stream-rig.toml"
    machine_file.write_text(machine_to_toml(MACHINE))
    logs = tmp_path / "logs"
    ep = f"tcp/127.0.0.1:{free_port()}"  # the test's node (frames, records, trend queries)
    api_ep = f"tcp/127.0.0.1:{free_port()}"  # the API's: a monitor connects to both
    api_port = free_port()
    base = f"http://127.0.0.1:{api_port}"
    seen: dict[tuple[str, str], dict[int, IndicatorRecord]] = {}
    with postgres_server() as pg, open_node(TransportOptions(listen=(ep,))) as hub:
        url = pg.create_database("e2e")

        def keep(_key: str, payload: bytes) -> None:
            r = IndicatorRecord.model_validate_json(payload)
            seen.setdefault((r.bearing, r.sensor), {})[r.window_start_ns] = r

        hub.subscribe(keys.indicators("stream-rig", "*"), keep)
        pub = hub.publisher(keys.frames("stream-rig", "acc1"))

        def monitor(log: Path) -> subprocess.Popen:
            return clearmon(
                "monitor", "--machine", str(machine_file), "--log-dir", str(logs),
                "--historian", url, "--monitor-id", "pg1", "--status-interval", "0.5",
                "--connect", ep, "--connect", api_ep, output=log,
            )  # fmt: skip

        api = clearmon(
            "api", "--port", str(api_port), "--listen", api_ep, "--historian", url,
            output=tmp_path / "api.log",
        )  # fmt: skip
        assert wait_for(lambda: "dashboard at" in (tmp_path / "api.log").read_text(), 30.0)
        mon = monitor(tmp_path / "monitor1.log")
        procs = [mon, api]  # the monitor first: stopped before the API
        try:
            assert wait_for(lambda: pub.matching, 30.0), (tmp_path / "monitor1.log").read_text()
            for raw in frames(10.0):
                pub.put(raw)
            trend = f"{base}/api/machines/stream-rig/bearings/B1/trend?indicator=rms"

            def served(n: int) -> bool:
                try:
                    return len(_get(trend)["points"]) == n
                except OSError:
                    return False

            assert wait_for(lambda: served(19), 60.0), (tmp_path / "api.log").read_text()
            t = _get(trend)
            assert t["resolution_s"] == 0 and t["next"] is None
            b1 = sorted(seen[("B1", "acc1")].values(), key=lambda r: r.window_start_ns)
            assert len(b1) == 19
            assert [p["value"] for p in t["points"]] == [r.indicators.rms for r in b1]
            # over the point budget: the 60 s rollup, numpy's min/mean/max/count
            r = _get(trend + "&max_points=5")
            v = np.array([x.indicators.rms for x in b1])
            assert r["resolution_s"] == 60 and len(r["points"]) == 1
            (p,) = r["points"]
            assert (p["count"], p["min"], p["max"]) == (19, v.min(), v.max())
            assert p["value"] == pytest.approx(v.mean(), rel=1e-12)
            ch = _get(f"{base}/api/machines/stream-rig/bearings/B1/state-changes")
            assert ch["source"] == "historian"
            assert [c["to_state"] for c in ch["changes"]][:1] == ["learning"]
            ready = urllib.request.urlopen(f"{base}/readyz", timeout=5)
            assert ready.status == 200
            assert _stop(mon) == 0
            # the restart: the history from the historian, then more windows written
            mon = procs[0] = monitor(tmp_path / "monitor2.log")
            assert wait_for(lambda: pub.matching, 30.0)
            log2 = (tmp_path / "monitor2.log").read_text
            assert wait_for(lambda: "trend history rebuilt from the historian" in log2(), 30.0)
            assert "trend history rebuilt from the historian: 38 records (38 new)" in log2()
            (reply,) = hub.get(keys.trend("stream-rig", "B1"), {"indicator": "rms"})
            mt = json.loads(reply.payload)
            assert [p["value"] for p in mt["points"]] == [r.indicators.rms for r in b1]
            for raw in frames(5.0, t0=T0 + 10 * 10**9, seq0=1000):
                pub.put(raw)
            assert wait_for(lambda: len(seen[("B1", "acc1")]) == 19 + 9, 30.0)
            assert wait_for(lambda: served(19 + 9), 30.0)
            both = sorted(seen[("B1", "acc1")].values(), key=lambda r: r.window_start_ns)
            assert [x["value"] for x in _get(trend)["points"]] == [x.indicators.rms for x in both]
            assert _stop(mon) == 0
        finally:
            for p in procs:
                if p.poll() is None:
                    _stop(p)
        with open_historian(url) as h:
            assert len(h.table_rows("records")) == 2 * (19 + 9)
            assert h.trend("stream-rig", "B3", "rms", max_points=None).points[-1].t_ns == max(
                seen[("B3", "acc1")]
            )
