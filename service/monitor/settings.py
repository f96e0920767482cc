"""A monitor's settings: everything about it except the machine and the transport."""

from __future__ import annotations

import re
import socket
from dataclasses import dataclass
from pathlib import Path

from schemas import keys
from schemas.frames import MAX_FRAME_BYTES
from schemas.ids import MAX_ID_LENGTH, PART_ID_CHARS
from service.windows import DEFAULT_HORIZON, DEFAULT_REORDER_TIMEOUT_S

#: Trend points kept in memory per bearing by default: 76 MB a bearing at most, 116 days of
#: one sensor at a 10 s hop.
DEFAULT_HISTORY_POINTS = 1_000_000
#: How far back a restart with a historian reads the trend history into memory (s): 7 days, a
#: week of context for a monitor's own trend answers; the API reads older ranges from the
#: historian, where they stay.
DEFAULT_HISTORY_RELOAD_S = 7 * 86_400.0

_NOT_ID_RE = re.compile(f"[^{PART_ID_CHARS}]+")


def default_monitor_id() -> str:
    """A monitor id from the host name (``[A-Za-z0-9_.-]``, at most 64 characters)."""
    host = _NOT_ID_RE.sub("-", socket.gethostname()).strip("-.") or "monitor"
    return host[:MAX_ID_LENGTH]


@dataclass(frozen=True)
class MonitorSettings:
    """Everything about a monitor except the machine and the transport.

    Attributes
    ----------
    monitor_id : str
        Id in keys and records (``[A-Za-z0-9_.-]+``).
    log_dir : Path, optional
        MCAP log directory; None disables logging and history recovery.
    sensors : str, optional
        Sensor pattern (``acc*``) or full key expression of the frames to subscribe to;
        default every sensor of the machine.
    status_interval_s : float
        Period of status messages and counter logs (s).
    queue_size : int
        Frames held between the Zenoh callback and the worker.
    queue_block_s : float
        How long the callback waits for room before dropping (``queue_full``) (s). Blocking
        there holds up the Zenoh receive path, so with congestion control BLOCK the publisher
        is throttled instead of frames being lost.
    horizon, reorder_timeout_s, max_frame_bytes
        See :class:`~service.monitor.core.MonitorCore`.
    flush_s, rotate_bytes, rotate_s
        MCAP writer settings (None: the writer's defaults).
    history_max_points : int, optional
        Most trend points kept per bearing in memory (default ``DEFAULT_HISTORY_POINTS``,
        76 bytes each; None: no limit). The MCAP logs keep every record.
    load_history : bool
        Rebuild the trend history from ``log_dir`` at start.
    history_reload_s : float, optional
        With a historian, how far back (s before each bearing's latest window) a restart reads
        the trend history into memory (default ``DEFAULT_HISTORY_RELOAD_S``, 7 days; None: as
        far as ``history_max_points`` allows). The API with ``--historian`` serves older ranges
        from the historian itself; 30 days of a six-bearing machine load in 2.4-3.3 s this way
        against 10-12 s for all of them (docs/historian.md). Without a historian the logs are
        read in full.
    compute_indicators : bool
        False: cut windows but do not analyse them (benchmarks of the ingest path).
    allow_reset : bool
        Apply the health resets asked on its health-reset key (``clearmon monitor
        --allow-reset``). Off by default: the queryable then answers every reset with an error
        reply that begins with :data:`schemas.records.RESET_REFUSED`, which the API turns into
        403. Zenoh tells a queryable nothing authenticated about the querier, so in a plain
        plant anyone on Zenoh could reset a bearing of a monitor that allows it; in a secured
        plant the access control lets only the API send resets.
    historian_url : str, optional
        Historian (``sqlite:///PATH`` or ``postgresql://...``, ``docs/historian.md``) that
        receives every record through a :class:`~service.historian.buffered.BufferedHistorianWriter`
        and from which the trend history is rebuilt at start; None (default): no historian.
    raw_max_age_h, raw_max_bytes : optional
        Raw-frame limits overriding the machine's ``[retention]`` (``clearmon monitor
        --raw-max-age-h/--raw-max-bytes``); with any raw limit the logs are split and the
        retention policy applied (docs/storage.md, "Retention"). The machine's default
        keeps raw frames 24 h; ``raw_max_age_h=0`` removes the age limit.
    keep_raw : bool
        Keep every raw frame whatever the machine's ``[retention]`` says (``clearmon monitor
        --keep-raw``): the single-file layout, nothing deleted.
    historian_close_s : float
        Longest wait at shutdown for the historian's queue to be written (s).
    historian_prune_every_s : float
        How often the historian writer deletes this machine's windows older than the
        machine's ``[retention] records_max_age_d`` (s; only when that is set).
    historian_max_records : int
        Most records waiting for the historian; beyond it the oldest are dropped and counted
        (``MonitorStatus.historian_lost``).
    """

    monitor_id: str = "monitor"
    log_dir: Path | None = None
    sensors: str | None = None
    status_interval_s: float = 5.0
    queue_size: int = 4096
    queue_block_s: float = 1.0
    horizon: int = DEFAULT_HORIZON
    reorder_timeout_s: float = DEFAULT_REORDER_TIMEOUT_S
    max_frame_bytes: int = MAX_FRAME_BYTES
    flush_s: float = 5.0
    rotate_bytes: int | None = None
    rotate_s: float | None = None
    history_max_points: int | None = DEFAULT_HISTORY_POINTS
    load_history: bool = True
    history_reload_s: float | None = DEFAULT_HISTORY_RELOAD_S
    compute_indicators: bool = True
    allow_reset: bool = False
    historian_url: str | None = None
    historian_close_s: float = 10.0
    raw_max_age_h: float | None = None
    raw_max_bytes: int | None = None
    keep_raw: bool = False
    historian_max_records: int = 100_000
    historian_prune_every_s: float = 3600.0

    def frames_key(self, machine: str) -> str:
        """Key expression of the subscription."""
        if not self.sensors:
            return keys.frames(machine, "*")
        if "/" in self.sensors:
            return self.sensors
        return keys.frames(machine, self.sensors)
