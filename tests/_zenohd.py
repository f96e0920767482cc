"""The real Zenoh router, ``zenohd``, as a process of a test.

``zenohd`` is not on PyPI: ``.ci/run`` builds it from crates.io (``cargo install zenohd
--version <wheel version> --locked``). It must speak the protocol of the ``eclipse-zenoh``
wheel, so only a ``zenohd`` of the wheel's major.minor version is used. Tests ask for it with
:func:`zenohd_or_skip`: a skip with the reason on a developer's machine without it, a
failure under ``CI=true`` (``tests/_ci.py``).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from importlib.metadata import version
from pathlib import Path

from _ci import require

from clearmon.processes import stop_process

__all__ = ["find_zenohd", "run_zenohd", "wheel_version", "zenohd_or_skip"]


def wheel_version() -> str:
    """Version of the installed ``eclipse-zenoh`` wheel (``1.10.2``)."""
    return version("eclipse-zenoh")


def _version_of(path: str) -> str | None:
    try:
        out = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return None
    m = re.search(r"^zenohd v(\d+\.\d+\.\d+)", out.stdout, re.M)
    return m.group(1) if m else None


def find_zenohd() -> tuple[str | None, str]:
    """``(path, why)``: a ``zenohd`` of the wheel's minor version, or None and the reason."""
    want = ".".join(wheel_version().split(".")[:2])
    seen = []
    cargo = Path(os.environ.get("CARGO_HOME", Path.home() / ".cargo")) / "bin" / "zenohd"
    for cand in (shutil.which("zenohd"), str(cargo) if cargo.is_file() else None):
        if cand is None or cand in seen:
            continue
        seen.append(cand)
        v = _version_of(cand)
        if v is not None and ".".join(v.split(".")[:2]) == want:
            return cand, ""
        seen[-1] = f"{cand} (version {v})"
    found = ", ".join(seen) if seen else "none on PATH or in ~/.cargo/bin"
    return None, (
        f"zenohd {want}.x is not installed (found: {found}); "
        f"`cargo install zenohd --version {wheel_version()} --locked`"
    )


def zenohd_or_skip() -> str:
    """Path of a matching ``zenohd``; skips the test without one (fails under ``CI=true``)."""
    path, why = find_zenohd()
    require(path, why)
    assert path is not None
    return path


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


@contextmanager
def run_zenohd(
    config: Path, port: int, log: Path, *, timeout_s: float = 20.0
) -> Iterator[subprocess.Popen]:
    """Run ``zenohd -c config`` until the block ends; wait for its listener on ``port``.

    Parameters
    ----------
    config : Path
        The router's JSON5 config (listening on ``127.0.0.1:port``).
    port : int
        TCP port of its listener (TLS or TCP), polled until it accepts.
    log : Path
        Where its output goes (read it when a test fails).
    timeout_s : float
        How long to wait for the listener.
    """
    path = zenohd_or_skip()
    fh = log.open("w")
    env = {**os.environ, "RUST_LOG": os.environ.get("RUST_LOG", "warn")}
    p = subprocess.Popen([path, "-c", str(config)], stdout=fh, stderr=subprocess.STDOUT, env=env)
    try:
        t_end = time.monotonic() + timeout_s
        while not _listening(port):
            if p.poll() is not None:
                raise RuntimeError(f"zenohd exited with {p.returncode}:\n{log.read_text()}")
            if time.monotonic() > t_end:
                raise RuntimeError(f"zenohd did not listen on {port}:\n{log.read_text()}")
            time.sleep(0.05)
        yield p
    finally:
        stop_process(p, signal.SIGINT, 10.0, name="zenohd")
        fh.close()
