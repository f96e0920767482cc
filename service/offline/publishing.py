"""Paced frame publishing, shared by ``clearmon replay`` and the simulator's publisher.

================================ ==============================================================
:class:`Pacer`                   holds frames back until their signal time is due at ``rate``
                                 times real time
:class:`PublishStats`            what a publisher sent (frames, bytes, per sensor, signal time)
:func:`wait_matching`            wait until a subscriber matches one of the publishers
:func:`frames_received`          the frames each monitor of a machine has received so far
:func:`drain`                    keep the session open until the monitors have every frame
================================ ==============================================================

Zenoh gives a publisher no acknowledgement, and closing a session drops what its queues still
hold: at ``--rate max`` a busy monitor has been seen to miss the last 2 % of a run. So both
publishers end by waiting on the monitors' received counts (their info queryables), not for a
fixed time: they close as soon as every frame sent has arrived.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from schemas import keys
from service.zenoh_io import FramePublisher, Node

logger = logging.getLogger(__name__)

#: Longest sleep between two checks of the stop event while pacing or waiting (s).
MAX_SLEEP_S = 0.2
#: A frame due in less than this (s) is due now (no sleep of a rounding error).
DUE_EPS_S = 1e-9
#: How often the monitors' received counts are asked for while draining (s).
DRAIN_POLL_S = 0.1
#: How long a monitor that answered before may leave the drain's polls unanswered (s): at
#: ``--rate max`` its answer waits behind the frames in flight (a loaded demo: several s).
BUSY_S = 30.0


class Pacer:
    """Hold frames back so that signal time passes at ``rate`` times real time.

    Signal time is counted from :meth:`start` (or the first :meth:`wait_until`): the moment
    ``signal_s`` seconds of signal are due is ``start + signal_s / rate``. ``clearmon replay``
    paces by the frames' own start times (:meth:`wait`); the simulator's publisher by the end of
    each frame's samples, with the gaps between records left out.

    Parameters
    ----------
    rate : float or None
        Speed-up factor (1.0: real time); None: no pacing (as fast as the subscribers take it).
    clock : callable
        Monotonic clock (s).
    sleep : callable, optional
        ``sleep(s)``; default ``stop.wait(s)`` when a stop event is given (it wakes at once when
        the event is set), else :func:`time.sleep`. Sleeps last at most :data:`MAX_SLEEP_S`.

    Attributes
    ----------
    waits : int
        Calls that had to sleep.
    waited_s : float
        Seconds slept in all.
    scheduled_s : float
        Wall-clock time (s after the start) at which the last frame waited for was due.

    Raises
    ------
    ValueError
        If ``rate`` is not a positive finite number or None.
    """

    def __init__(
        self,
        rate: float | None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] | None = None,
    ):
        if rate is not None and not (rate > 0 and math.isfinite(rate)):
            raise ValueError(f"rate must be positive and finite (or None), got {rate}")
        self.rate = rate
        self._clock = clock
        self._sleep = sleep
        self._t0: float | None = None
        self._ns0 = 0
        self.waits = 0
        self.waited_s = 0.0
        self.scheduled_s = 0.0

    def start(self) -> None:
        """Anchor signal time 0 at now (once; later calls do nothing)."""
        if self._t0 is None:
            self._t0 = self._clock()

    def wait_until(self, signal_s: float, stop: threading.Event | None = None) -> float:
        """Return when ``signal_s`` seconds of signal (from the start) are due, or ``stop`` is set.

        Parameters
        ----------
        signal_s : float
            Signal time (s) from the start.
        stop : threading.Event, optional
            Ends the wait early.

        Returns
        -------
        float
            Seconds slept (0 when already due, or without pacing).
        """
        if self.rate is None:
            return 0.0
        self.start()
        assert self._t0 is not None
        self.scheduled_s = signal_s / self.rate
        due = self._t0 + self.scheduled_s
        slept = 0.0
        while not (stop is not None and stop.is_set()):
            left = due - self._clock()
            if left < DUE_EPS_S:
                break
            step = min(left, MAX_SLEEP_S)
            if self._sleep is not None:
                self._sleep(step)
            elif stop is not None:
                stop.wait(step)
            else:
                time.sleep(step)
            slept += step
        if slept:
            self.waits += 1
            self.waited_s += slept
        return slept

    def wait(self, start_ns: int, stop: threading.Event | None = None) -> float:
        """Return when the frame starting at ``start_ns`` (ns since the epoch) is due.

        The first frame waited for is due at once and anchors signal time 0; each later one
        ``(start_ns - first start_ns) / rate`` ns after it.
        """
        if self.rate is None:
            return 0.0
        if self._t0 is None:
            self.start()
            self._ns0 = start_ns
        return self.wait_until((start_ns - self._ns0) / 1e9, stop)


@dataclass
class PublishStats:
    """What a publisher sent.

    Attributes
    ----------
    frames, bytes : int
        Frames and payload bytes published.
    per_sensor : dict
        Frames per sensor.
    data_s : float
        Seconds of signal published (paced time).
    wall_s : float
        Wall-clock time of the publishing loop (s), the drain excluded.
    received : int or None
        Frames the monitors counted as received after the drain (their sum, since before the
        first frame); None when not drained or no monitor answered.
    """

    frames: int = 0
    bytes: int = 0
    per_sensor: dict[str, int] = field(default_factory=dict)
    data_s: float = 0.0
    wall_s: float = 0.0
    received: int | None = None

    def count(self, sensor: str, n_bytes: int) -> None:
        """Count one published frame of ``sensor`` of ``n_bytes`` bytes."""
        self.frames += 1
        self.bytes += n_bytes
        self.per_sensor[sensor] = self.per_sensor.get(sensor, 0) + 1

    def as_dict(self) -> dict[str, Any]:
        """The figures as a dict, with rates (frames/s, MB/s over ``wall_s``)."""
        w = max(self.wall_s, 1e-9)
        return {
            "frames": self.frames,
            "bytes": self.bytes,
            "wall_s": round(self.wall_s, 3),
            "data_s": round(self.data_s, 3),
            "frames_per_s": round(self.frames / w, 1),
            "mb_per_s": round(self.bytes / w / 1e6, 2),
            "received": self.received,
        }


def wait_matching(
    pubs: Iterable[FramePublisher], timeout_s: float, stop: threading.Event | None = None
) -> bool:
    """Wait up to ``timeout_s`` (s) until a subscriber matches one of ``pubs``.

    Returns
    -------
    bool
        True when one matched; False at the timeout or when ``stop`` was set.
    """
    pubs = list(pubs)
    deadline = time.monotonic() + timeout_s
    while True:
        if any(p.matching for p in pubs):
            return True
        if time.monotonic() >= deadline or (stop is not None and stop.is_set()):
            return False
        time.sleep(0.02)


def frames_received(node: Node, machine: str, timeout_s: float = 1.0) -> dict[str, int]:
    """Frames each monitor of ``machine`` has received so far, from their info queryables.

    Parameters
    ----------
    node : Node
        An open Zenoh node.
    machine : str
        Machine id.
    timeout_s : float
        Longest wait for the replies (s).

    Returns
    -------
    dict
        ``{monitor id: frames received}``; empty when no monitor answers.
    """
    out: dict[str, int] = {}
    for reply in node.get(keys.monitor_info(machine, "*"), timeout_s=timeout_s):
        if not reply.ok:
            continue
        try:
            data = json.loads(reply.payload)
            out[str(data["monitor"])] = int(data.get("frames_received", 0))
        except (ValueError, KeyError, TypeError):
            continue
    return out


def drain(
    node: Node,
    machine: str,
    before: dict[str, int],
    sent: int,
    quiet_s: float,
    stop: threading.Event | None = None,
    max_s: float = 120.0,
    busy_s: float = BUSY_S,
) -> int | None:
    """Keep the session open until the monitors of ``machine`` have received the ``sent``
    frames published since ``before``.

    Returns as soon as they have (polling every :data:`DRAIN_POLL_S`), or once their counts have
    not grown for ``quiet_s``, or after ``max_s`` in all, or when ``stop`` is set. A monitor
    that has answered once but not the latest polls is taken as busy, not gone, for up to
    ``busy_s``: its info query travels behind the frames still in flight, so while its queue is
    full (``--rate max``) the answer comes only once those frames are in (closing earlier drops
    them: seen as 724 of 48 000 frames lost by a loaded demo with a 1 s allowance). With no
    monitor answering at all it waits ``quiet_s`` (the frames get that long to leave) and
    returns None.

    Parameters
    ----------
    node : Node
        The publishing node.
    machine : str
        Machine id.
    before : dict
        :func:`frames_received` before the first frame.
    sent : int
        Frames published.
    quiet_s : float
        Longest wait without progress (s).
    stop : threading.Event, optional
        Ends the wait early.
    max_s : float
        Longest wait in all (s).
    busy_s : float
        Longest run of unanswered polls after a monitor has answered, before it counts as no
        progress (s); at least ``quiet_s`` counts.

    Returns
    -------
    int or None
        Frames received since ``before`` (sharded monitors: the sum of their counts); None when
        no monitor answered.
    """
    t0 = last_progress = last_answer = time.monotonic()
    best = -1
    answered = bool(before)  # a monitor answered before the first frame
    while True:
        counts = frames_received(node, machine)
        now = time.monotonic()
        if counts:
            answered, last_answer = True, now
            got = sum(n - before.get(m, 0) for m, n in counts.items())
            if got >= sent:
                logger.info("every frame received by the monitors of %s (%d)", machine, got)
                return got
            if got > best:
                best, last_progress = got, now
        # unanswered polls of a monitor that answered before: busy behind its frames
        busy = answered and not counts and now - last_answer <= max(busy_s, quiet_s)
        quiet = now - last_progress > quiet_s and not busy
        if quiet or now - t0 > max_s or (stop and stop.is_set()):
            if not answered:
                logger.warning(
                    "no monitor of %s answered: waited %.1f s for %d frames to leave",
                    machine,
                    now - t0,
                    sent,
                )
                return None
            logger.warning(
                "the monitors of %s received %d of %d frames before the close",
                machine,
                max(best, 0),
                sent,
            )
            return max(best, 0)
        time.sleep(DRAIN_POLL_S)
