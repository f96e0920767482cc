"""Helpers shared by the tests: a free loopback port, polling, and ``clearmon`` as a process."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from service.zenoh_io import free_local_port as free_port

__all__ = ["clearmon", "free_port", "wait_for"]

T = TypeVar("T")


def wait_for(pred: Callable[[], T], timeout: float = 20.0, step: float = 0.05) -> T:
    """Poll ``pred`` every ``step`` seconds until its answer is true or ``timeout`` seconds pass.

    Returns the last answer: true when the wait succeeded, false at the timeout, so every caller
    writes ``assert wait_for(...), <what to show when it failed>`` (a test checks that none
    drops the answer).
    """
    t = time.monotonic()
    while True:
        value = pred()
        if value or time.monotonic() - t >= timeout:
            return value
        time.sleep(step)


def clearmon(
    *args: str,
    output: int | Path = subprocess.PIPE,
    log_level: str | None = None,
    **popen: Any,
) -> subprocess.Popen:
    """Start ``clearmon ARGS`` as a process of this interpreter, its output unbuffered.

    Parameters
    ----------
    *args
        The subcommand and its arguments.
    output
        Where stdout and stderr (merged) go: ``subprocess.PIPE`` (text, the default),
        ``subprocess.DEVNULL``, or a path: a log file (read it on failure), stdin closed.
    log_level
        ``--log-level`` before the subcommand; the CLI's default when None.
    **popen
        More arguments of :class:`subprocess.Popen` (``env`` is added to this environment).
    """
    cmd = [sys.executable, "-m", "clearmon.cli"]
    if log_level is not None:
        cmd += ["--log-level", log_level]
    env = {**os.environ, "PYTHONUNBUFFERED": "1", **popen.pop("env", {})}
    if isinstance(output, Path):
        with output.open("w") as fh:
            return subprocess.Popen(
                [*cmd, *args],
                stdout=fh,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=env,
                **popen,
            )
    return subprocess.Popen(
        [*cmd, *args], stdout=output, stderr=subprocess.STDOUT, text=True, env=env, **popen
    )
