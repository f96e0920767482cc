"""Processes still waiting for their router stop on SIGTERM (``docker stop``)."""

from __future__ import annotations

import signal
import time

from _util import clearmon, free_port

from service.storage.reader import iter_records


def catches_sigterm(pid: int) -> bool:
    """Whether process ``pid`` has a handler for SIGTERM (Linux: the SigCgt mask of
    /proc/PID/status, one bit per signal)."""
    with open(f"/proc/{pid}/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    return False


def sigterm_while_waiting(tmp_path, *args: str) -> tuple[int, str]:
    """Start ``clearmon ARGS`` as a client of a router that never comes (nothing listens on
    the port, connect timeout -1), wait until it has installed its SIGTERM handler (a loaded
    machine takes seconds to import the CLI: a fixed wait sent the signal before it, exit
    -15), check it is still waiting 3 s later, send SIGTERM and return its exit code and
    output."""
    port = free_port()
    cfg = tmp_path / "client.json5"
    cfg.write_text(
        f'{{ mode: "client", connect: {{ endpoints: ["tcp/127.0.0.1:{port}"], timeout_ms: -1 }},'
        " scouting: { multicast: { enabled: false }, gossip: { enabled: false } } }"
    )
    p = clearmon(
        *args, "--zenoh-config", str(cfg), "--mode", "client", "--connect", f"tcp/127.0.0.1:{port}"
    )
    try:
        deadline = time.monotonic() + 60.0
        while not catches_sigterm(p.pid):
            assert p.poll() is None and time.monotonic() < deadline, "no SIGTERM handler"
            time.sleep(0.05)
        time.sleep(3.0)
        assert p.poll() is None  # still waiting for the router
        p.send_signal(signal.SIGTERM)
        out, _ = p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
    return p.returncode, out


def test_monitor_sigterm_while_waiting_for_the_router(tmp_path):
    logs = tmp_path / "logs"
    rc, out = sigterm_while_waiting(
        tmp_path, "monitor", "--machine", "paper-spur", "--log-dir", str(logs)
    )
    assert rc == 0, out
    assert "stopped while joining" in out
    files = list(logs.rglob("*.mcap"))
    assert files and list(iter_records(logs)) == []


def test_simulator_sigterm_while_waiting_for_the_router(tmp_path):
    rc, out = sigterm_while_waiting(
        tmp_path, "simulate", "--machine", "paper-spur", "--source", "physics"
    )
    assert rc in (0, 130), out
    assert "Traceback" not in out


def test_api_sigterm_while_waiting_for_the_router(tmp_path):
    rc, out = sigterm_while_waiting(tmp_path, "api", "--port", str(free_port()))
    assert rc == 0, out
    assert "stopped while joining" in out
    assert "Traceback" not in out
