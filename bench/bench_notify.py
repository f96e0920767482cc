"""The notifier: latency of a change to its webhook, deliveries across kills, cost per record.

Set-up, all on loopback: this process is the monitor double (a Zenoh peer listening on
``tcp/127.0.0.1:<free port>`` publishing :class:`~schemas.records.IndicatorRecord` JSON with
health) and the webhook receiver (stdlib ``http.server``, signature checked); ``clearmon
notify`` runs as a separate process connected to it, with its SQLite outbox in a temporary
directory (WAL, ``synchronous=FULL``).

- ``latency``: 200 changes (one bearing's state flips per record, 50 bearings, a record every
  20 ms); per change the time from the ``put`` of the record to the webhook's arrival. Goal:
  p99 < 1 s.
- ``kills``: 20 cycles of a notifier killed with SIGKILL at a random instant (0.3-1.5 s after
  it is up) while 10 bearings flip state every 30 ms, restarted at once; then it runs until
  its outbox is empty. Every change it committed must be received; a repeat must carry the
  same id (counted). Flips published while no notifier runs are not seen by design (a state
  that changes and changes back during the outage leaves no change to deliver).
- ``cost``: 1 000 bearings, every bearing's record each 0.2 s window (5 000 records/s), 1 %
  of them state changes; CPU time of the notifier process per record (from ``/proc``) and its
  resident memory.

Run: ``python -m bench.bench_notify [--quick]`` or ``clearmon bench --only notify``.
"""

from __future__ import annotations

import json
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

from schemas import keys
from schemas.alarms import change_id
from schemas.records import BearingHealth, BearingIndicators, IndicatorRecord
from service.notify.channels import signature
from service.zenoh_io import Node, free_local_port, loopback_options

SECRET = "bench-secret-0123456789"
T0_NS = 1_700_000_000 * 10**9
HOP_NS = 10**9
_IND = BearingIndicators(
    msb_se=1e-3, msb_coherence=0.5, bpfo_envelope=0.1, rms=1.0, kurtosis=3.0, crest_factor=3.0,
    peak=3.0,
)  # fmt: skip


def _record(bearing: str, k: int, state: str) -> bytes:
    h = BearingHealth(state=state, health_index=1.0, age_s=10.0 * k, rul_s=3.6e4)  # type: ignore[arg-type]
    rec = IndicatorRecord(
        machine="bench", sensor="acc1", bearing=bearing, window_start_ns=T0_NS + k * HOP_NS,
        window_s=1.0, first_seq=k, last_seq=k, monitor="mon-b", indicators=_IND, health=h,
    )  # fmt: skip
    return rec.model_dump_json().encode()


class Receiver:
    """A webhook receiver: arrival time (monotonic) per event id, signatures checked."""

    def __init__(self, delay_s: float = 0.0):
        self.port = free_local_port()
        self.arrivals: dict[str, list[float]] = {}
        self.bad = 0
        self.delay_s = delay_s
        rx = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: Any) -> None:
                pass

            def do_POST(self) -> None:
                raw = self.rfile.read(int(self.headers.get("Content-Length", "0")))
                ts = self.headers.get("X-Clearmon-Timestamp", "")
                ok = self.headers.get("X-Clearmon-Signature") == signature(SECRET.encode(), ts, raw)
                if not ok:
                    rx.bad += 1
                    self.send_response(401)
                    self.end_headers()
                    return
                eid = self.headers.get("X-Clearmon-Event-Id", "")
                rx.arrivals.setdefault(eid, []).append(time.monotonic())
                if rx.delay_s:
                    time.sleep(rx.delay_s)
                self.send_response(204)
                self.end_headers()

        self.server = ThreadingHTTPServer(("127.0.0.1", self.port), Handler)
        self.server.daemon_threads = True
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


def _config(tmp: Path, port: int) -> Path:
    p = tmp / "notify.toml"
    p.write_text(
        f"""notifier = "bench"
database = "notify.sqlite"
renotify_s = 0
[webhooks.hook]
url = "http://127.0.0.1:{port}/hook"
secret = "{SECRET}"
backoff_s = 0.05
backoff_max_s = 0.5
max_attempts = 1000
[[rules]]
min_severity = "info"
channels = ["hook"]
"""
    )
    return p


def _start(cfg: Path, ep: str, node: Node, log: Path) -> subprocess.Popen:
    with log.open("a") as fh:
        proc = subprocess.Popen(
            [sys.executable, "-m", "clearmon.cli", "--log-level", "WARNING", "notify",
             "--config", str(cfg), "--connect", ep],
            stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
        )  # fmt: skip
    t = time.monotonic()
    while not node.alive(keys.notify_alive("bench"), timeout_s=0.5):
        if time.monotonic() - t > 30 or proc.poll() is not None:
            raise RuntimeError(f"notifier did not start: {log.read_text()[-2000:]}")
        time.sleep(0.05)
    time.sleep(0.2)  # its subscriptions
    return proc


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(int(q * len(s)), len(s) - 1)]


def bench_latency(tmp: Path, n_changes: int = 200) -> dict[str, Any]:
    rx = Receiver()
    ep = f"tcp/127.0.0.1:{free_local_port()}"
    with Node(loopback_options(int(ep.rsplit(":", 1)[1]), serve=True)) as node:
        proc = _start(_config(tmp, rx.port), ep, node, tmp / "latency.log")
        try:
            sent: dict[str, float] = {}
            state: dict[str, str] = {}
            for i in range(n_changes):
                b = f"B{i % 50}"
                k = i + 1
                new = "watch" if state.get(b, "ok") == "ok" else "ok"
                state[b] = new
                payload = _record(b, k, new)
                sent[change_id("bench", b, "health", T0_NS + k * HOP_NS, new)] = time.monotonic()
                node.put(keys.indicators("bench", b), payload)
                time.sleep(0.02)
            t = time.monotonic()
            while len(set(sent) & set(rx.arrivals)) < len(sent) and time.monotonic() - t < 20:
                time.sleep(0.05)
        finally:
            proc.terminate()
            proc.wait(20)
    rx.close()
    lat = [(rx.arrivals[i][0] - t0) * 1e3 for i, t0 in sent.items() if i in rx.arrivals]
    return {
        "changes": n_changes,
        "received": len(lat),
        "p50_ms": round(statistics.median(lat), 2),
        "p99_ms": round(_pct(lat, 0.99), 2),
        "max_ms": round(max(lat), 2),
        "bad_signatures": rx.bad,
    }


def bench_kills(tmp: Path, kills: int = 20, seed: int = 21) -> dict[str, Any]:
    import sqlite3

    rng = random.Random(seed)
    rx = Receiver(delay_s=0.005)
    ep = f"tcp/127.0.0.1:{free_local_port()}"
    cfg = _config(tmp, rx.port)
    stop = threading.Event()
    published = [0]
    with Node(loopback_options(int(ep.rsplit(":", 1)[1]), serve=True)) as node:

        def feed() -> None:
            k = 0
            while not stop.is_set():
                k += 1
                for j in range(10):
                    b = f"B{j}"
                    node.put(keys.indicators("bench", b), _record(b, k, "watch" if k % 2 else "ok"))
                    published[0] += 1
                time.sleep(0.03)

        proc = _start(cfg, ep, node, tmp / "kills.log")
        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        try:
            for _ in range(kills):
                time.sleep(rng.uniform(0.3, 1.5))
                proc.send_signal(signal.SIGKILL)
                proc.wait(10)
                proc = _start(cfg, ep, node, tmp / "kills.log")
            stop.set()
            feeder.join()
            db = tmp / "notify.sqlite"
            t = time.monotonic()
            while time.monotonic() - t < 60:
                with sqlite3.connect(db) as con:
                    pending = con.execute(
                        "SELECT COUNT(*) FROM outbox WHERE status = 'pending'"
                    ).fetchone()[0]
                if pending == 0:
                    break
                time.sleep(0.2)
        finally:
            proc.terminate()
            proc.wait(20)
    rx.close()
    with sqlite3.connect(tmp / "notify.sqlite") as con:
        committed = {r[0] for r in con.execute("SELECT id FROM changes")}
        statuses = dict(con.execute("SELECT status, COUNT(*) FROM outbox GROUP BY status"))
    received = set(rx.arrivals)
    repeats = sum(len(v) - 1 for v in rx.arrivals.values())
    return {
        "kills": kills,
        "records_published": published[0],
        "changes_committed": len(committed),
        "changes_received": len(committed & received),
        "lost": len(committed - received),
        "received_not_committed": len(received - committed),
        "repeats_same_id": repeats,
        "outbox": statuses,
        "bad_signatures": rx.bad,
    }


def bench_cost(tmp: Path, bearings: int = 1000, windows: int = 20) -> dict[str, Any]:
    rx = Receiver()
    ep = f"tcp/127.0.0.1:{free_local_port()}"
    with Node(loopback_options(int(ep.rsplit(":", 1)[1]), serve=True)) as node:
        proc = _start(_config(tmp, rx.port), ep, node, tmp / "cost.log")
        try:
            time.sleep(0.5)
            rss0, cpu0 = _rss_mb(proc.pid), _cpu_s(proc.pid)
            payloads: dict[str, bytes] = {}
            rng = random.Random(3)
            n = 0
            t_start = time.monotonic()
            for k in range(1, windows + 1):
                t_win = time.monotonic()
                for j in range(bearings):
                    b = f"B{j:04d}"
                    state = "watch" if rng.random() < 0.01 else "ok"
                    payloads[b] = _record(b, k, state)
                    node.put(keys.indicators("bench", b), payloads[b], block=True)
                    n += 1
                time.sleep(max(0.2 - (time.monotonic() - t_win), 0.0))
            wall = time.monotonic() - t_start
            time.sleep(2.0)  # let it finish
            cpu1, rss1 = _cpu_s(proc.pid), _rss_mb(proc.pid)
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=20)
    rx.close()
    log = (tmp / "cost.log").read_text()
    return {
        "bearings": bearings,
        "records": n,
        "records_per_s": round(n / wall),
        "cpu_us_per_record": round((cpu1 - cpu0) / n * 1e6, 1),
        "cpu_fraction_of_a_core": round((cpu1 - cpu0) / wall, 3),
        "rss_mb_idle": round(rss0, 1),
        "rss_mb_after": round(rss1, 1),
        "changes_received": len(rx.arrivals),
        "queue_full_drops": log.count("queue full"),
        "log_tail": log[-300:] if "Traceback" in log else "",
    }


def run(quick: bool = False) -> dict[str, Any]:
    """All three measurements (``quick``: 5 kills, 10 windows of 1 000 bearings)."""
    with tempfile.TemporaryDirectory(prefix="bench-notify-") as d:
        tmp = Path(d)
        for sub in ("latency", "kills", "cost"):
            (tmp / sub).mkdir()
        return {
            "latency": bench_latency(tmp / "latency"),
            "kills": bench_kills(tmp / "kills", kills=5 if quick else 20),
            "cost": bench_cost(tmp / "cost", windows=10 if quick else 20),
        }


if __name__ == "__main__":  # pragma: no cover
    print(json.dumps(run(quick="--quick" in sys.argv), indent=1))
