"""``clearmon demo``'s processes and its status watch: each part a ``clearmon`` child process
(its output in a log file, killed with the demo), the JSON the API answers, and the one-line
status printed while the run plays until it is done or stalls."""

from __future__ import annotations

import ctypes
import json
import os
import signal
import ssl
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import TYPE_CHECKING, Any

from clearmon.processes import stop_process

if TYPE_CHECKING:
    from clearmon.demo import DemoOptions


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    """Linux: the child gets SIGTERM if the demo process dies (no orphans after a crash)."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass
    os.setsid()


class DemoProcess:
    """One part of the demo: ``python -m clearmon.cli ARGS`` with its output in ``log_path``."""

    def __init__(self, name: str, args: list[str], log_path: Path, env: dict[str, str]):
        self.name = name
        self.log_path = log_path
        self.fh = log_path.open("w", encoding="utf-8")
        self.p = subprocess.Popen(
            [sys.executable, "-m", "clearmon.cli", *args],
            stdout=self.fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env={**os.environ, **env},
            preexec_fn=_die_with_parent if os.name == "posix" else None,
        )

    def alive(self) -> bool:
        """Whether the process still runs."""
        return self.p.poll() is None

    def stop(self, timeout: float = 15.0) -> int | None:
        """SIGTERM, then a kill after ``timeout`` (s); returns the exit code."""
        code = stop_process(self.p, signal.SIGTERM, timeout, name=self.name)
        self.fh.close()
        return code


def get_json(url: str, timeout: float = 3.0, ctx: ssl.SSLContext | None = None) -> Any:
    with urllib.request.urlopen(url, timeout=timeout, context=ctx) as r:
        return json.loads(r.read())


def wait_http(
    url: str, procs: list[DemoProcess], timeout: float, ctx: ssl.SSLContext | None = None
) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        for p in procs:
            if not p.alive():
                raise RuntimeError(f"{p.name} exited early (see {p.log_path})")
        try:
            get_json(url, timeout=1.0, ctx=ctx)
            return
        except (urllib.error.URLError, OSError, ValueError):
            time.sleep(0.2)
    raise RuntimeError(f"{url} did not answer within {timeout:.0f} s")


def monitor_counts(base: str, machine: str, ctx: ssl.SSLContext | None = None) -> dict[str, Any]:
    try:
        for m in get_json(f"{base}/api/machines", ctx=ctx):
            if m["machine"] == machine:
                for mon in m["monitors"]:
                    if mon.get("status"):
                        return mon["status"]
    except (urllib.error.URLError, OSError, ValueError, KeyError):
        pass
    return {}


def answering_notifiers(base: str, ctx: ssl.SSLContext | None = None) -> list[str]:
    """The notifiers that answer the API (empty while none does)."""
    try:
        return list(get_json(f"{base}/api/alarms?limit=1", ctx=ctx)["notifiers"])
    except (urllib.error.URLError, OSError, ValueError, KeyError):
        return []


def health_states(base: str, machine: str, ctx: ssl.SSLContext | None = None) -> str:
    """``B1 ok, B2 watch, ...`` from the API (empty when it does not answer)."""
    try:
        out = []
        for b in get_json(f"{base}/api/machines/{machine}", ctx=ctx)["bearings"]:
            h = get_json(f"{base}/api/machines/{machine}/bearings/{b['id']}/health", ctx=ctx)
            out.append(f"{b['id']} {h.get('state')}")
        return ", ".join(out)
    except (urllib.error.URLError, OSError, ValueError, KeyError):
        return ""


def watch(
    opts: DemoOptions,
    base: str,
    procs: list[DemoProcess],
    sim: DemoProcess,
    mon: DemoProcess,
    ctx: ssl.SSLContext | None = None,
    machine_id: str | None = None,
) -> int:
    tty = sys.stdout.isatty()
    t0 = time.monotonic()
    last_print = 0.0
    last_key: tuple[Any, ...] = ()
    done_at: float | None = None
    last_windows = -1
    stall_since = time.monotonic()
    # a synthesized run has one window per record; a recording's count shows once it settled
    expected = opts.records if opts.dataset is None else None
    of = "" if expected is None else f"/{expected}"
    announced = False  # the end of the run, said once (the dashboard stays up until Ctrl-C)
    while True:
        time.sleep(0.5)
        for p in procs:
            if p is not sim and not p.alive():
                print(f"\nclearmon demo: {p.name} stopped unexpectedly (see {p.log_path})")
                return 1
        st = monitor_counts(base, machine_id or opts.machine, ctx)
        windows = int(st.get("windows_computed", 0))
        dropped = sum(st.get("frames_dropped", {}).values()) if st else 0
        published = "done" if not sim.alive() else "running"
        frames = st.get("frames_received", 0)
        queue = st.get("queue_depth", 0)
        # a line only when the run moved (not for the clock or the lag alone)
        key = (published, windows, frames, dropped, queue)
        line = (
            f"[{time.monotonic() - t0:6.1f} s] simulator {published}  windows {windows}{of}  "
            f"frames {frames}  dropped {dropped}  queue {queue}  lag {st.get('lag_s', 0.0):.1f} s"
        )
        now = time.monotonic()
        if key != last_key and (tty or now - last_print >= opts.status_every_s):
            print(("\r" + line) if tty else line, end="" if tty else "\n", flush=True)
            last_print, last_key = now, key
        if windows != last_windows:
            last_windows, stall_since = windows, now
        if not sim.alive():
            if sim.p.returncode != 0:
                print(f"\nclearmon demo: the simulator failed (see {sim.log_path})")
                return 1
            done_at = done_at or now
            settled = (
                windows > 0
                and int(st.get("queue_depth", 0)) == 0
                and now - max(stall_since, done_at) >= opts.settle_s
            )
            done = windows >= expected if expected is not None else settled
            if done and not announced:
                if tty:
                    print()
                print(
                    f"clearmon demo: all {windows} windows computed in {now - t0:.1f} s "
                    f"(frames {st.get('frames_received', 0)}, dropped {dropped})",
                    flush=True,
                )
                states = health_states(base, machine_id or opts.machine, ctx)
                if states:
                    print(f"clearmon demo: health now {states}", flush=True)
                if not opts.until_done:
                    print("clearmon demo: the dashboard stays up; Ctrl-C to stop", flush=True)
                announced = True
            if done and opts.until_done:
                return 0
            if not done and now - stall_since > 60:
                print(f"\nclearmon demo: stalled at {windows}{of} windows")
                return 1
