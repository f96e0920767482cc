"""A monitor's restart after 30 days of logs: from the historian against from the MCAP logs.

The logs are what a monitor of the demo's machine (``huddersfield-2stage``: six bearings
watched by one 12.8 kHz sensor, 20 s windows) leaves after ``--days`` (30) at the default
retention policy, ending now: one record file per hour (a logger session per hour, a chunk
per window as the 5 s flush makes them), holding synthetic records (every indicator
lognormal, a health per window: learning for the first 100 windows, then ok, with a watch
period of 10 windows every 3.5 days: two state changes each), and the frames files the
policy keeps: one per hour (the snapshot) and one per minute of the last 24 h. The frames
files hold one 0.1 s frame each instead of 60 s of signal (nothing at start reads frames:
their size does not enter the restart). The historian (SQLite) holds the same records,
written through its own write path in batches of 5000.

Each restart is a real :class:`~service.monitor.Monitor` ``start()`` on loopback Zenoh
(the trend history rebuilt, the health resumed, the retention's state changes read, the
logger and the node opened) and ``stop()``, timed from the monitor's own log lines and as a
whole; the ways (:data:`KINDS`: from the historian, from the logs, from the historian
keeping 7 days in memory) alternate, ``--repeat`` (3) times each, in one run.

``python -m bench.bench_restart [--days 30] [--repeat 3] [--keep DIR] [--only KINDS]`` or
``clearmon bench --only restart``.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from schemas.frames import decode_frame, encode_frame
from schemas.machine import MachineConfig, load_machine
from schemas.records import INDICATOR_NAMES, BearingHealth, BearingIndicators, IndicatorRecord
from service.historian.url import open_historian
from service.monitor import Monitor, MonitorCore, MonitorSettings
from service.monitor.settings import DEFAULT_HISTORY_RELOAD_S
from service.storage.logger import McapLogger
from service.storage.reader import log_files
from service.storage.retention import read_spans
from service.zenoh_io import loopback_options

HOUR_NS = 3600 * 10**9
GOAL_S = 10.0


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def hour_records(
    machine: MachineConfig, hour: int, t0: int, rng: np.random.Generator
) -> list[list[IndicatorRecord]]:
    """The windows of one hour (a list of the bearings' records per window)."""
    hop_ns = round(machine.indicator.hop_s * 1e9)
    per_hour = HOUR_NS // hop_ns
    bearings = machine.sensor_bearings("acc1")
    no_velocity = {"velocity_rms": None}  # a sensor in m/s^2 without velocity
    out = []
    for j in range(per_hour):
        k = hour * per_hour + j  # window index since the start
        watch = k >= 100 and (k % (per_hour * 84)) < 10  # 10 windows every 3.5 days
        state = "learning" if k < 100 else "watch" if watch else "ok"
        vals = rng.lognormal(0.0, 0.3, size=(len(bearings), len(INDICATOR_NAMES)))
        window = []
        for b, v in zip(bearings, vals, strict=True):
            hi = None if state == "learning" else float(v[0])
            health = BearingHealth.model_construct(
                state=state,
                health_index=hi,
                deviations={} if hi is None else {"rms": hi},
                indicator_states={},
                onset_s=None,
                age_s=k * machine.indicator.hop_s,
                rul_s=None if hi is None else 1e8,
                rul_low_s=None if hi is None else 5e7,
                rul_high_s=None if hi is None else 2e8,
                rul_source=None if hi is None else "prior",
                sensor_faults={},
                missing_sensors=[],
                baseline_windows=min(k + 1, 100),
            )
            window.append(
                IndicatorRecord.model_construct(
                    version=1,
                    machine=machine.machine,
                    sensor="acc1",
                    bearing=b,
                    window_start_ns=t0 + k * hop_ns,
                    window_s=machine.indicator.window_s,
                    rpm=1000.0,
                    first_seq=k * 200,
                    last_seq=k * 200 + 199,
                    monitor="bench",
                    indicators=BearingIndicators.model_construct(
                        **{**dict(zip(INDICATOR_NAMES, v.tolist(), strict=True)), **no_velocity}
                    ),
                    health=health,
                )
            )
        out.append(window)
    return out


def build(d: Path, days: int, url: str) -> dict[str, Any]:
    """Write the logs and the historian; return their sizes and build times."""
    machine = load_machine("huddersfield-2stage")
    core = MonitorCore(machine, "bench")
    params = core.params()
    rng = np.random.default_rng(30)
    now = time.time_ns()
    t0 = (now - days * 86400 * 10**9) // HOUR_NS * HOUR_NS
    hours = days * 24
    fs = machine.sensors[0].sample_rate_hz
    x = rng.standard_normal(round(0.1 * fs)).astype(np.float32)
    t_log = t_hist = 0.0
    n_rec = 0
    seq = 0
    with open_historian(url) as h:
        for hour in range(hours):
            windows = hour_records(machine, hour, t0, rng)
            start = time.perf_counter()
            with McapLogger(
                d, machine, params, monitor_id="bench", fsync=False, recover=False,
                split_frames=True, frames_rotate_s=1e-9,
            ) as lg:  # fmt: skip
                minutes = 60 if hour >= hours - 24 else 1  # the last day: every minute
                for m in range(minutes):
                    t = t0 + hour * HOUR_NS + m * 60 * 10**9
                    raw = encode_frame(
                        machine.machine, "acc1", seq=seq, start_ns=t, sample_rate_hz=fs,
                        samples=x, unit="m/s^2",
                    )  # fmt: skip
                    seq += 1
                    lg.write_frame(raw, decode_frame(raw))
                for w in windows:
                    for r in w:
                        lg.write_record(r)
                    lg.flush()
            t_log += time.perf_counter() - start
            start = time.perf_counter()
            batch = [r for w in windows for r in w]
            n_rec += len(batch)
            h.write(batch)
            t_hist += time.perf_counter() - start
    mdir = d / machine.machine
    for p in log_files(d, "records"):  # the frames files' sessions left empty record files
        if "records" not in read_spans(p)[0]:
            p.unlink()
    frames = log_files(d, "frames")
    records = log_files(d, "records")
    return {
        "days": days,
        "records": n_rec,
        "record_files": len(records),
        "frames_files": len(frames),
        "record_bytes": sum(p.stat().st_size for p in records),
        "frames_bytes": sum(p.stat().st_size for p in frames),
        "historian_bytes": sum(p.stat().st_size for p in mdir.parent.parent.glob("h.db*")),
        "log_write_s": round(t_log, 1),
        "historian_write_s": round(t_hist, 1),
    }


_LINE = re.compile(r"trend history rebuilt from (\S+?):? .*?(\d+) records .* in ([0-9.]+) s")
_RET = re.compile(
    r"retention: state changes read from (?:the historian and )?(\d+) record file\(s\) "
    r"\((\d+) skipped.* in ([0-9.]+) s"
)


class _Lines(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


def restart(
    d: Path,
    url: str | None,
    max_points: int | None = 1_000_000,
    reload_s: float | None = DEFAULT_HISTORY_RELOAD_S,
) -> dict[str, Any]:
    """One timed start and stop of a monitor over the logs (and the historian at ``url``),
    keeping ``max_points`` trend points per bearing in memory (the default: 1 000 000) and,
    from a historian, reading the last ``reload_s`` s (the default: 7 days; None: all)."""
    machine = load_machine("huddersfield-2stage")
    grab = _Lines()
    logging.getLogger("service.monitor.node").addHandler(grab)
    logging.getLogger("service.monitor.node").setLevel(logging.INFO)
    s = MonitorSettings(
        monitor_id="bench",
        log_dir=d,
        historian_url=url,
        status_interval_s=60,
        history_max_points=max_points,
        history_reload_s=reload_s,
    )
    mon = Monitor(machine, loopback_options(_free_port(), serve=True), s)
    t = time.perf_counter()
    mon.start()
    start_s = time.perf_counter() - t
    points = sum(mon.history.count(b.id) for b in machine.bearings)
    mon.stop()
    logging.getLogger("service.monitor.node").removeHandler(grab)
    out: dict[str, Any] = {"start_s": round(start_s, 3), "history_points": points}
    for line in grab.lines:
        if m := _LINE.search(line):
            out["history_s"] = float(m.group(3))
        if m := _RET.search(line):
            out["retention_files_read"] = int(m.group(1))
            out["retention_files_skipped"] = int(m.group(2))
            out["retention_s"] = float(m.group(3))
    return out


#: The ways a monitor restarts: from the historian reading every day it holds
#: (``--history-reload-d 0``), from the logs, and from the historian reading the default 7
#: days (the API reads longer ranges from the historian).
KINDS = ("historian", "logs", "historian_7d")


def run(
    days: int = 30,
    repeat: int = 3,
    keep: Path | None = None,
    quick: bool = False,
    kinds: tuple[str, ...] = KINDS,
) -> dict[str, Any]:
    """Build (or reuse, ``keep``) the logs and the historian, then time the restarts of
    ``kinds``; ``quick``: 2 days, one restart each (``clearmon bench --quick``)."""
    if quick:
        days, repeat = 2, 1
    with tempfile.TemporaryDirectory(dir="/var/tmp") as tmp:
        root = Path(tmp) if keep is None else keep
        logs = root / "logs"
        url = f"sqlite:///{root / 'h.db'}"
        done = root / "built.json"
        if keep is not None and done.is_file():  # built by an earlier run
            built = json.loads(done.read_text())
        else:
            root.mkdir(parents=True, exist_ok=True)
            built = build(logs, days, url)
            done.write_text(json.dumps(built))
        how = {
            "historian": lambda: restart(logs, url, reload_s=None),
            "logs": lambda: restart(logs, None),
            "historian_7d": lambda: restart(logs, url),
        }
        runs: dict[str, list[dict[str, Any]]] = {k: [] for k in kinds}
        for _ in range(repeat):
            for k in kinds:
                runs[k].append(how[k]())
        out: dict[str, Any] = {"built": built}
        for name, rs in runs.items():
            med = {
                k: statistics.median(r[k] for r in rs)
                for k in rs[0]
                if isinstance(rs[0][k], int | float)
            }
            out[name] = {"median": med, "runs": rs}
        out["goal_s"] = GOAL_S
        out["met"] = {k: out[k]["median"]["start_s"] < GOAL_S for k in kinds}
        return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--days", type=int, default=30, help="days of logs (30)")
    p.add_argument("--repeat", type=int, default=3, help="restarts of each kind (3)")
    p.add_argument(
        "--keep", type=Path, default=None, metavar="DIR",
        help="build into DIR and keep it; an earlier build there is reused",
    )  # fmt: skip
    p.add_argument(
        "--only", default=",".join(KINDS), help=f"comma-separated kinds ({','.join(KINDS)})"
    )
    a = p.parse_args()
    kinds = tuple(k for k in a.only.split(",") if k)
    bad = sorted(set(kinds) - set(KINDS))
    if bad:
        p.error(f"--only: unknown kind(s) {', '.join(bad)}; known: {', '.join(KINDS)}")
    print(json.dumps(run(days=a.days, repeat=a.repeat, keep=a.keep, kinds=kinds), indent=1))


if __name__ == "__main__":
    main()
