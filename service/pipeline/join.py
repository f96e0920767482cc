"""The multi-sensor join: the windows of the sensors that watch one bearing, grouped.

:class:`WindowJoin` groups, in a stream, the windows of the several sensors that watch one
bearing, so that each window's health fuses all of them: a group is complete when every
sensor has given its window or has moved past it. The monitor feeds it frame by frame;
:mod:`service.offline.batch` feeds it a record's windows and flushes it at the record's end.
:func:`logged_groups` is its inverse on a log: the monitor writes each released group's
records together, so consecutive records of one bearing and window are one group.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Generic, TypeVar

from schemas.records import IndicatorRecord

T = TypeVar("T")


@dataclass
class _Group(Generic[T]):
    start_ns: int
    items: dict[str, T] = field(default_factory=dict)


class WindowJoin(Generic[T]):
    """Groups the windows of the sensors that watch one bearing, in a stream.

    Parameters
    ----------
    sensors : tuple of str
        The sensors that watch the bearing.
    tolerance_ns : int
        Windows whose starts differ by less than this belong together (ns).
    max_pending : int
        Most incomplete groups held; beyond it the oldest is released as it is (a sensor
        that stopped sending must not hold the others back).
    """

    def __init__(self, sensors: tuple[str, ...], tolerance_ns: int, max_pending: int = 4):
        self.sensors = sensors
        self.tolerance_ns = tolerance_ns
        self.max_pending = max_pending
        self._pending: list[_Group[T]] = []
        self._last: dict[str, int] = {}
        self._released_ns: int | None = None
        #: Groups released after a later one (a sensor lagging beyond ``max_pending``).
        self.late_releases = 0

    def add(self, sensor: str, start_ns: int, item: T) -> list[tuple[int, dict[str, T]]]:
        """Add one sensor's window; return the groups now complete, oldest first."""
        if len(self.sensors) <= 1:
            return [(start_ns, {sensor: item})]
        self._last[sensor] = start_ns
        for g in self._pending:
            if abs(g.start_ns - start_ns) < self.tolerance_ns and sensor not in g.items:
                g.items[sensor] = item
                break
        else:
            self._pending.append(_Group(start_ns, {sensor: item}))
            self._pending.sort(key=lambda g: g.start_ns)
        ready: list[_Group[T]] = []
        keep: list[_Group[T]] = []
        for g in self._pending:
            done = all(
                s in g.items or self._last.get(s, -(2**62)) > g.start_ns + self.tolerance_ns
                for s in self.sensors
            )
            (ready if done else keep).append(g)
        while len(keep) > self.max_pending:
            ready.append(keep.pop(0))
        self._pending = keep
        ready.sort(key=lambda g: g.start_ns)
        for g in ready:
            if self._released_ns is not None and g.start_ns <= self._released_ns:
                # a window of a sensor that lagged beyond max_pending: released all the same
                # (never lost); the consumer sees it is older than one already released
                self.late_releases += 1
            else:
                self._released_ns = g.start_ns
        return [(g.start_ns, g.items) for g in ready]

    def flush(self) -> list[tuple[int, dict[str, T]]]:
        """Release every held group (at shutdown)."""
        out = [(g.start_ns, g.items) for g in self._pending]
        self._pending = []
        return out


def logged_groups(records: Iterable[IndicatorRecord]) -> Iterator[list[IndicatorRecord]]:
    """The groups of a :class:`WindowJoin` as the monitor logged them, in logged order.

    Consecutive records of the same bearing and window, each sensor at most once, are one
    group (the monitor writes a released group's records together).

    Parameters
    ----------
    records : iterable of IndicatorRecord
        Logged records, in logged order.

    Yields
    ------
    list of IndicatorRecord
        One group: the records of one bearing's window.
    """
    group: list[IndicatorRecord] = []
    for rec in records:
        if group and (
            rec.bearing != group[0].bearing
            or rec.window_start_ns != group[0].window_start_ns
            or any(r.sensor == rec.sensor for r in group)
        ):
            yield group
            group = []
        group.append(rec)
    if group:
        yield group
