""":func:`run_monitor`, what ``clearmon monitor`` calls: a :class:`~service.monitor.node.Monitor`
run until SIGTERM/SIGINT or a stop event, always closing the MCAP files and the Zenoh session."""

from __future__ import annotations

import logging
import signal
import threading
from typing import Any

from schemas.machine import MachineConfig
from service.monitor.node import Monitor
from service.monitor.settings import MonitorSettings
from service.zenoh_io import TransportOptions

log = logging.getLogger(__name__)


def run_monitor(
    machine: MachineConfig,
    transport: TransportOptions,
    settings: MonitorSettings,
    stop_event: threading.Event | None = None,
) -> int:
    """Run a monitor until SIGTERM/SIGINT (or ``stop_event``); return the exit code.

    Parameters
    ----------
    machine : MachineConfig
    transport : TransportOptions
    settings : MonitorSettings
    stop_event : threading.Event, optional
        Set it to stop (in-process use); signals are handled only in the main thread.
    """
    stop = stop_event or threading.Event()
    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        started = threading.Event()

        def _handler(signum: int, _frame: Any) -> None:
            log.info("signal %d: stopping", signum)
            stop.set()
            if not started.is_set():  # still joining the network: abandon the start
                raise KeyboardInterrupt

        for sig in (signal.SIGTERM, signal.SIGINT):
            previous[sig] = signal.signal(sig, _handler)
    try:
        mon = Monitor(machine, transport, settings)
        try:
            mon.start()
        except KeyboardInterrupt:
            log.info("stopped while joining the Zenoh network")
            return 0
        if previous:
            started.set()
        try:
            while not stop.wait(0.5):
                pass
        finally:
            mon.stop()
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)
    return 0
