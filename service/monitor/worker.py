"""The monitor's worker thread: frames from the queue into the core, timers between them.

:class:`Worker` takes ``(receipt time, key, bytes)`` from the
:class:`~service.monitor.queue.FrameQueue` and hands the bytes to
:meth:`~service.monitor.core.MonitorCore.handle`, whose records go straight on to the
monitor's outputs (:class:`~service.monitor.outputs.MonitorOutputs`). Between frames it
releases frames that waited too long for a missing one (every 0.2 s), logs evidence and
flushes the log, and every status interval runs the monitor's periodic work. At stop it
finishes the queued frames until a deadline, then releases every held frame.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from service.monitor.core import MonitorCore
from service.monitor.outputs import MonitorOutputs
from service.monitor.queue import FrameQueue

log = logging.getLogger(__name__)

__all__ = ["STALE_CHECK_S", "Worker"]

#: How often held frames are checked against the reorder timeout (s).
STALE_CHECK_S = 0.2


class Worker:
    """One thread from the frame queue through the core to the outputs.

    Parameters
    ----------
    queue : FrameQueue
        Filled by the Zenoh callback.
    core : MonitorCore
        Frames in, records out (to its ``on_records``).
    outputs : MonitorOutputs
        Evidence logging and log flushing between frames.
    status_interval_s : float
        Period of ``periodic`` (s).
    periodic : callable
        The monitor's work of every status interval (status, counters, retention).
    publish_status : callable
        Publishes the monitor's status; called once as the loop starts.
    stop : threading.Event
        Set to stop: the queued frames are finished until :attr:`drain_deadline`.
    """

    def __init__(
        self,
        queue: FrameQueue,
        core: MonitorCore,
        outputs: MonitorOutputs,
        status_interval_s: float,
        periodic: Callable[[], None],
        publish_status: Callable[[], None],
        stop: threading.Event,
    ):
        self.queue = queue
        self.core = core
        self.outputs = outputs
        self.status_interval_s = status_interval_s
        self.periodic = periodic
        self.publish_status = publish_status
        self.stop = stop
        #: Monotonic time after which a stopping worker leaves frames unprocessed.
        self.drain_deadline = 0.0
        #: Time from receipt to the end of processing of the last frame (s).
        self.lag_s = 0.0
        #: Whether a frame is being processed.
        self.busy = False
        #: Monotonic time the worker last finished a frame.
        self.last_done_at: float | None = None
        self._thread = threading.Thread(target=self.run, name="monitor-worker", daemon=True)

    def start(self) -> None:
        """Start the thread."""
        self._thread.start()

    def join(self, timeout: float | None = None) -> None:
        """Wait for the thread to end (after :attr:`stop` is set)."""
        self._thread.join(timeout)

    def is_alive(self) -> bool:
        """Whether the thread runs."""
        return self._thread.is_alive()

    def run(self) -> None:
        """The loop (the thread's target)."""
        core, out = self.core, self.outputs
        next_status = time.monotonic() + self.status_interval_s
        next_stale = time.monotonic() + STALE_CHECK_S
        self.publish_status()
        while True:
            stopping = self.stop.is_set()
            if stopping and (self.queue.empty() or time.monotonic() > self.drain_deadline):
                break
            item = self.queue.get(0.1)
            if item is not None:
                t_recv, key, raw = item
                self.busy = True
                try:
                    core.handle(raw, key)
                except Exception:  # never let one frame stop the monitor
                    log.exception("processing a frame failed")
                    core.counters.drop("internal_error")
                now = self.last_done_at = time.monotonic()
                self.lag_s = now - t_recv
                self.busy = False
            else:
                now = time.monotonic()
            if now >= next_stale:
                next_stale = now + STALE_CHECK_S
                core.flush_stale(now)
                out.write_evidence()
                out.storage_call(out.storage.maybe_flush)
            if now >= next_status:
                next_status = now + self.status_interval_s
                self.periodic()
        core.close()
