"""Republish a log's raw frames on Zenoh, so a monitor downstream recomputes everything.

Every frame is put back byte for byte as it was received (same machine, sensor, sequence
number and start time) on ``clearmon/<machine>/<sensor>/frames``, reliably and with congestion
control BLOCK, in logged order. Pacing follows the frames' own start times: ``rate=1`` is real
time, ``rate=F`` F times faster, ``rate=None`` as fast as subscribers take them (a replayed
838-hour run keeps its timestamps, compressed in wall time).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from schemas import keys
from service.storage.frame_codec import LoggedFrame
from service.storage.reader import ScanResult, iter_frames
from service.zenoh_io import FramePublisher, Node

logger = logging.getLogger(__name__)

#: Longest sleep between two checks of the stop event while pacing (s).
_MAX_SLEEP_S = 0.2


def parse_rate(text: str) -> float | None:
    """Parse ``--rate``: ``realtime`` (1.0), ``max`` (None) or a positive factor.

    Parameters
    ----------
    text : str
        The flag value.

    Returns
    -------
    float or None
        The speed-up factor, or None for as fast as possible.

    Raises
    ------
    ValueError
        If the value is neither keyword nor a positive finite number.
    """
    t = text.strip().lower()
    if t == "realtime":
        return 1.0
    if t == "max":
        return None
    try:
        v = float(t)
    except ValueError:
        raise ValueError(f"rate must be realtime, max or a positive factor, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise ValueError(f"rate factor must be positive and finite, got {text!r}")
    return v


@dataclass
class ReplayStats:
    """What a replay published."""

    frames: int = 0
    bytes: int = 0
    per_sensor: dict[str, int] = field(default_factory=dict)
    first_start_ns: int | None = None
    last_start_ns: int | None = None
    elapsed_s: float = 0.0
    files: list[ScanResult] = field(default_factory=list)
    unmatched_keys: list[str] = field(default_factory=list)
    stopped: bool = False

    @property
    def signal_span_s(self) -> float:
        """Span of the replayed frame start times (s)."""
        if self.first_start_ns is None or self.last_start_ns is None:
            return 0.0
        return (self.last_start_ns - self.first_start_ns) / 1e9


class Pacer:
    """Hold frames back so that their start times are replayed at ``rate`` times real time.

    Parameters
    ----------
    rate : float or None
        Speed-up factor (None: no pacing).
    clock, sleep : callable
        Monotonic clock (s) and sleep function (for tests).
    """

    def __init__(
        self,
        rate: float | None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ):
        self.rate = rate
        self._clock = clock
        self._sleep = sleep
        self._t0: float | None = None
        self._ns0 = 0

    def wait(self, start_ns: int, stop: threading.Event | None = None) -> None:
        """Return when the frame starting at ``start_ns`` is due (or ``stop`` is set)."""
        if self.rate is None:
            return
        if self._t0 is None:
            self._t0, self._ns0 = self._clock(), start_ns
            return
        due = self._t0 + (start_ns - self._ns0) / 1e9 / self.rate
        while True:
            left = due - self._clock()
            if left <= 0 or (stop is not None and stop.is_set()):
                return
            self._sleep(min(left, _MAX_SLEEP_S))


def replay_frames(
    frames: Iterable[LoggedFrame],
    node: Node,
    rate: float | None = None,
    *,
    wait_subscribers_s: float = 0.0,
    sensors: set[str] | None = None,
    stop: threading.Event | None = None,
    stats: ReplayStats | None = None,
) -> ReplayStats:
    """Publish logged frames on their frame keys.

    Parameters
    ----------
    frames : iterable of LoggedFrame
        In the order to publish.
    node : Node
        An open Zenoh node.
    rate : float or None
        Speed-up factor over the frames' start times (None: as fast as possible).
    wait_subscribers_s : float
        On the first frame of each key, wait up to this long for a matching subscriber.
    sensors : set of str, optional
        Only these sensors.
    stop : threading.Event, optional
        Set to stop early.
    stats : ReplayStats, optional
        Filled in place (else a new one is returned).

    Returns
    -------
    ReplayStats
    """
    st = stats if stats is not None else ReplayStats()
    pubs: dict[str, FramePublisher] = {}
    pacer = Pacer(rate)
    t0 = time.monotonic()
    for lf in frames:
        if stop is not None and stop.is_set():
            st.stopped = True
            break
        if sensors is not None and lf.sensor not in sensors:
            continue
        key = keys.frames(lf.machine, lf.sensor)
        pub = pubs.get(key)
        if pub is None:
            pub = node.publisher(key, block=True)
            pubs[key] = pub
            if wait_subscribers_s > 0 and not _wait_matching(pub, wait_subscribers_s, stop):
                logger.warning(
                    "no subscriber on %s after %.1f s: publishing anyway", key, wait_subscribers_s
                )
                st.unmatched_keys.append(key)
        pacer.wait(lf.start_ns, stop)
        pub.put(lf.raw)
        st.frames += 1
        st.bytes += len(lf.raw)
        st.per_sensor[lf.sensor] = st.per_sensor.get(lf.sensor, 0) + 1
        if st.first_start_ns is None:
            st.first_start_ns = lf.start_ns
        st.last_start_ns = (
            lf.start_ns if st.last_start_ns is None else max(st.last_start_ns, lf.start_ns)
        )
    if stop is not None and stop.is_set():
        st.stopped = True
    st.elapsed_s = time.monotonic() - t0
    return st


def _wait_matching(pub: FramePublisher, timeout_s: float, stop: threading.Event | None) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pub.matching:
            return True
        if stop is not None and stop.is_set():
            return False
        time.sleep(0.02)
    return pub.matching


def replay_log(
    path_or_dir: str | os.PathLike[str],
    node: Node,
    rate: float | None = None,
    *,
    wait_subscribers_s: float = 0.0,
    sensors: set[str] | None = None,
    stop: threading.Event | None = None,
) -> ReplayStats:
    """Replay every frame of an MCAP file or directory (files in name order, i.e. time order).

    Parameters
    ----------
    path_or_dir : path-like
        An MCAP log file or directory (files cut short by a crash are read up to their cut).
    node : Node
        An open Zenoh node.
    rate : float or None
        Speed-up factor (1.0 real time; None as fast as possible).
    wait_subscribers_s : float
        Wait up to this long for a subscriber on each key before its first frame.
    sensors : set of str, optional
        Only these sensors.
    stop : threading.Event, optional
        Set to stop early: checked before every record read and every frame published.

    Returns
    -------
    ReplayStats
        ``files`` holds one :class:`ScanResult` per file: a file refused (``corrupt``) was
        replayed up to the record that broke a rule of the readers.

    Raises
    ------
    FileNotFoundError
        If the path does not exist.
    service.storage.errors.LogReadError
        If a file is not MCAP.
    """
    st = ReplayStats()
    logger.info("replaying %s", path_or_dir)
    frames = iter_frames(path_or_dir, st.files, stop)
    replay_frames(
        frames,
        node,
        rate,
        wait_subscribers_s=wait_subscribers_s,
        sensors=sensors,
        stop=stop,
        stats=st,
    )
    logger.info(
        "replayed %d frames (%.1f MB, %.1f s of signal) in %.2f s",
        st.frames,
        st.bytes / 1e6,
        st.signal_span_s,
        st.elapsed_s,
    )
    return st
