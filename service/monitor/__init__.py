"""The monitor: frames from Zenoh in, indicator records, trends, status and MCAP logs out.

Rooms, in the order a frame meets them:

- :mod:`~service.monitor.settings`: :class:`MonitorSettings` (ids, intervals, queue, storage)
  and :func:`default_monitor_id`.
- :mod:`~service.monitor.run`: :func:`run_monitor`, what ``clearmon monitor`` runs: a
  :class:`Monitor` until a signal or a stop event.
- :mod:`~service.monitor.node`: :class:`Monitor`, the Zenoh node (subscriber, publishers,
  queryables, liveliness; it starts the worker).
- :mod:`~service.monitor.queue`: :class:`FrameQueue`, the bounded queue between the Zenoh
  callback and the worker.
- :mod:`~service.monitor.worker`: :class:`~service.monitor.worker.Worker`, the thread from
  the queue into the core, and the timers between frames.
- :mod:`~service.monitor.core`: :class:`MonitorCore` (no transport, no threads): validation,
  the sensors' streams, windows to records with health (:mod:`service.pipeline`).
- :mod:`~service.monitor.outputs`: :class:`~service.monitor.outputs.MonitorOutputs`, where
  accepted frames and released records go (MCAP log, trend history, evidence, Zenoh,
  historian, retention).
- :mod:`~service.monitor.trend`: :func:`~service.monitor.trend.trend_handler`, the trend
  queryable of a bearing.
- :mod:`~service.monitor.counters`: :class:`Counters`, thread-safe, one method per thing
  counted.
- :mod:`~service.monitor.persistence`: the :class:`Storage` protocol, :class:`NullStorage`,
  :func:`open_storage`, and what a monitor reads back at start (:func:`resume_health`,
  :func:`load_logged_history`).

Malformed frames are counted per reason and dropped (a warning per reason per status
interval); nothing a peer sends can stop the worker. A storage failure is reported in the
status (``storage_ok``/``storage_error``) and the monitor keeps serving from memory.
"""

from service.monitor.core import MAX_ANALYZERS_PER_SENSOR, MonitorCore
from service.monitor.counters import Counters
from service.monitor.node import Monitor
from service.monitor.persistence import (
    NullStorage,
    Storage,
    load_logged_history,
    open_storage,
    resume_health,
)
from service.monitor.queue import FrameQueue
from service.monitor.run import run_monitor
from service.monitor.settings import DEFAULT_HISTORY_POINTS, MonitorSettings, default_monitor_id

__all__ = [
    "DEFAULT_HISTORY_POINTS",
    "MAX_ANALYZERS_PER_SENSOR",
    "Counters",
    "FrameQueue",
    "Monitor",
    "MonitorCore",
    "MonitorSettings",
    "NullStorage",
    "Storage",
    "default_monitor_id",
    "load_logged_history",
    "open_storage",
    "resume_health",
    "run_monitor",
]
