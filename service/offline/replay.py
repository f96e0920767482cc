"""Republish a log's raw frames on Zenoh, so a monitor downstream recomputes everything.

Every frame is put back byte for byte as it was received (same machine, sensor, sequence
number and start time) on ``clearmon/<machine>/<sensor>/frames``, reliably and with congestion
control BLOCK, in logged order. Pacing follows the frames' own start times: ``rate=1`` is real
time, ``rate=F`` F times faster, ``rate=None`` as fast as subscribers take them (a replayed
838-hour run keeps its timestamps, compressed in wall time). With ``linger_s`` the replay ends
as soon as the monitors have received every frame sent (their info queryables), or after
``linger_s`` without progress. The pacing, statistics and the drain are those of the
simulator's publisher (:mod:`service.offline.publishing`).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field

from schemas import keys
from service.offline.publishing import (
    Pacer,
    PublishStats,
    drain,
    frames_received,
    wait_matching,
)
from service.storage.frame_codec import LoggedFrame
from service.storage.reader import iter_frames
from service.storage.scan import ScanResult
from service.zenoh_io import FramePublisher, Node

logger = logging.getLogger(__name__)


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
class ReplayStats(PublishStats):
    """What a replay published (:class:`~service.offline.publishing.PublishStats`, and more).

    Attributes
    ----------
    first_start_ns, last_start_ns : int or None
        First and latest start time of the frames replayed (ns since the epoch).
    files : list of ScanResult
        One per file read (integrity report).
    unmatched_keys : list of str
        Keys published without a subscriber after ``wait_subscribers_s``.
    stopped : bool
        The stop event ended the replay early.
    """

    first_start_ns: int | None = None
    last_start_ns: int | None = None
    files: list[ScanResult] = field(default_factory=list)
    unmatched_keys: list[str] = field(default_factory=list)
    stopped: bool = False

    @property
    def signal_span_s(self) -> float:
        """Span of the replayed frame start times (s)."""
        if self.first_start_ns is None or self.last_start_ns is None:
            return 0.0
        return (self.last_start_ns - self.first_start_ns) / 1e9

    @property
    def elapsed_s(self) -> float:
        """Wall-clock time of the publishing (s), the drain excluded (``wall_s``)."""
        return self.wall_s


def replay_frames(
    frames: Iterable[LoggedFrame],
    node: Node,
    rate: float | None = None,
    *,
    wait_subscribers_s: float = 0.0,
    sensors: set[str] | None = None,
    stop: threading.Event | None = None,
    stats: ReplayStats | None = None,
    linger_s: float = 0.0,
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
        On the first frame of each key, wait up to this long for a matching subscriber (s).
    sensors : set of str, optional
        Only these sensors.
    stop : threading.Event, optional
        Set to stop early.
    stats : ReplayStats, optional
        Filled in place (else a new one is returned).
    linger_s : float
        After the last frame, wait until the monitors of each machine replayed have received
        every frame sent (:func:`~service.offline.publishing.drain`), at most this
        long without progress (s; with no monitor answering, this long); 0: return at once.

    Returns
    -------
    ReplayStats
        ``received``: what the monitors counted (None without ``linger_s`` or when none
        answered).
    """
    st = stats if stats is not None else ReplayStats()
    pubs: dict[str, FramePublisher] = {}
    #: per machine: the monitors' received counts before its first frame, and frames sent
    before: dict[str, dict[str, int]] = {}
    sent: dict[str, int] = {}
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
            if wait_subscribers_s > 0 and not wait_matching([pub], wait_subscribers_s, stop):
                logger.warning(
                    "no subscriber on %s after %.1f s: publishing anyway", key, wait_subscribers_s
                )
                st.unmatched_keys.append(key)
        if linger_s > 0 and lf.machine not in before:
            before[lf.machine] = frames_received(node, lf.machine)
        pacer.wait(lf.start_ns, stop)
        pub.put(lf.raw)
        st.count(lf.sensor, len(lf.raw))
        sent[lf.machine] = sent.get(lf.machine, 0) + 1
        if st.first_start_ns is None:
            st.first_start_ns = lf.start_ns
        st.last_start_ns = (
            lf.start_ns if st.last_start_ns is None else max(st.last_start_ns, lf.start_ns)
        )
    if stop is not None and stop.is_set():
        st.stopped = True
    st.wall_s = time.monotonic() - t0
    st.data_s = st.signal_span_s
    if linger_s > 0 and not st.stopped and sent:
        got = [drain(node, m, before.get(m, {}), n, linger_s, stop) for m, n in sent.items()]
        st.received = None if any(g is None for g in got) else sum(g or 0 for g in got)
    return st


def replay_log(
    path_or_dir: str | os.PathLike[str],
    node: Node,
    rate: float | None = None,
    *,
    wait_subscribers_s: float = 0.0,
    sensors: set[str] | None = None,
    stop: threading.Event | None = None,
    linger_s: float = 0.0,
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
    linger_s : float
        After the last frame, wait until the monitors have every frame sent, at most this
        long without progress (s): see :func:`replay_frames`.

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
        linger_s=linger_s,
    )
    logger.info(
        "replayed %d frames (%.1f MB, %.1f s of signal) in %.2f s",
        st.frames,
        st.bytes / 1e6,
        st.signal_span_s,
        st.elapsed_s,
    )
    return st
