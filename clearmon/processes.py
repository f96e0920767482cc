"""Child processes: stop one with a signal and kill it if it does not exit in time.

The demo stops its processes this way, and so do the tests and benchmarks that start
``clearmon`` or ``zenohd`` as processes.
"""

from __future__ import annotations

import logging
import signal
import subprocess
from typing import Any

__all__ = ["stop_process"]

log = logging.getLogger(__name__)


def stop_process(
    proc: subprocess.Popen[Any],
    sig: int = signal.SIGTERM,
    timeout_s: float = 15.0,
    name: str | None = None,
) -> int:
    """Send ``sig`` to ``proc`` if it still runs and wait for it; kill it after ``timeout_s``.

    Parameters
    ----------
    proc : subprocess.Popen
        The process (already exited: only its exit code is read).
    sig : int
        The signal that asks it to stop (``SIGTERM``; ``SIGINT`` for a Ctrl-C).
    timeout_s : float
        How long it may take to exit (s) before it is killed (``SIGKILL``).
    name : str, optional
        What to call it in the warning logged when it is killed (default: its pid).

    Returns
    -------
    int
        Its exit code; negative: the signal that ended it (``-9`` when it had to be killed).
    """
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            what = name or f"process {proc.pid}"
            log.warning("%s did not stop in %.0f s: killing it", what, timeout_s)
            proc.kill()
            proc.wait()
    return proc.returncode
