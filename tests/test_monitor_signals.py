"""Processes still waiting for their router stop on SIGTERM (``docker stop``)."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time

from service.mcap_read import iter_records


def test_sigterm_while_waiting_for_the_router(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # nothing listens there
    cfg = tmp_path / "client.json5"
    cfg.write_text(
        f'{{ mode: "client", connect: {{ endpoints: ["tcp/127.0.0.1:{port}"], timeout_ms: -1 }},'
        " scouting: { multicast: { enabled: false }, gossip: { enabled: false } } }"
    )
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "clearmon.cli",
            "monitor",
            "--machine",
            "paper-spur",
            "--log-dir",
            str(tmp_path / "logs"),
            "--zenoh-config",
            str(cfg),
            "--mode",
            "client",
            "--connect",
            f"tcp/127.0.0.1:{port}",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        time.sleep(3.0)
        assert p.poll() is None  # still waiting for the router
        p.send_signal(signal.SIGTERM)
        out, _ = p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, out
    assert "stopped while joining" in out
    files = list((tmp_path / "logs").rglob("*.mcap"))
    assert files and list(iter_records(tmp_path / "logs")) == []


def test_simulator_sigterm_while_waiting_for_the_router(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cfg = tmp_path / "client.json5"
    cfg.write_text(
        f'{{ mode: "client", connect: {{ endpoints: ["tcp/127.0.0.1:{port}"], timeout_ms: -1 }},'
        " scouting: { multicast: { enabled: false }, gossip: { enabled: false } } }"
    )
    p = subprocess.Popen(
        [sys.executable, "-m", "clearmon.cli", "simulate", "--machine", "paper-spur",
         "--source", "physics", "--zenoh-config", str(cfg), "--mode", "client",
         "--connect", f"tcp/127.0.0.1:{port}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        time.sleep(3.0)
        assert p.poll() is None  # still waiting for the router
        p.send_signal(signal.SIGTERM)
        out, _ = p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode in (0, 130), out
    assert "Traceback" not in out
