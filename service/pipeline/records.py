"""The one step from a sensor's complete window to the finished records with health.

:class:`RecordPipeline` takes a window of samples (a :class:`~service.windows.WindowReady` of
the monitor or the audit, or a window of a record read by ``clearmon analyze``) and runs, in
this order: the window's indicators (the analyzer of
:class:`~service.pipeline.analyzers.AnalyzerCache`), the health resets asked for since the
last window, the sensor-fault check (:func:`service.prognostics.signal_check.signal_fault`), one
:class:`~schemas.records.IndicatorRecord` per bearing, the multi-sensor join
(:class:`~service.pipeline.join.WindowJoin`) and the health update
(:meth:`service.health.MachineHealth.update`); the records of every group the join releases
leave with their bearing's health. The monitor's core, ``clearmon analyze``
(:mod:`service.offline.batch`), the audit (:mod:`service.offline.audit_session`) and the
evaluation (through ``analyze``) use it instead of gluing these parts themselves.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from schemas.machine import MachineConfig
from schemas.records import BearingHealth, BearingIndicators, HealthReset, IndicatorRecord
from service.analysis import AnalysisError
from service.health import MachineHealth
from service.pipeline.analyzers import AnalyzerCache
from service.pipeline.join import WindowJoin
from service.prognostics.params import Priors
from service.prognostics.signal_check import signal_fault
from service.windows import WindowReady

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Member:
    """One sensor's window of one bearing, as the join holds it until its group is complete.

    Attributes
    ----------
    item : object
        What the caller gets back with the group's health (the monitor: the bearing's
        :class:`~schemas.records.IndicatorRecord`; ``analyze``: its window's offset).
    indicators : BearingIndicators
        The bearing's indicators from this sensor's window.
    fault : str or None
        The window's sensor fault (:func:`~service.prognostics.signal_check.signal_fault`).
    rpm : float or None
        Reference-shaft speed of the window (rpm).
    t_s : float
        Time of the window for the health tracker (s; the group takes its first member's).
    """

    item: Any
    indicators: BearingIndicators
    fault: str | None
    rpm: float | None
    t_s: float


#: A released group: the members' items and the bearing's health (None: not computed).
Released = tuple[list[Any], BearingHealth | None]


class RecordPipeline:
    """A sensor's complete window in, the finished records with their bearing's health out.

    Parameters
    ----------
    machine : MachineConfig
        The machine.
    monitor_id : str
        Copied into every record.
    max_analyzers : int, optional
        Bound of the analyzer cache (None: no bound, a record's few rates).
    with_health : bool
        False: no join and no health (the audit recomputes indicators only).
    priors : Priors, optional
        Health priors instead of the machine's ``[health]`` ones (evaluation).
    max_pending : int
        Incomplete groups a bearing's join holds before releasing the oldest.
    in_order : bool
        True (the monitor): a group older than the bearing's last health update is released
        without health (``health_out_of_order``), or restarts the bearing's health when it
        precedes a resumed state; False (``analyze``): every group takes its health.
    """

    def __init__(
        self,
        machine: MachineConfig,
        monitor_id: str = "monitor",
        *,
        max_analyzers: int | None = None,
        with_health: bool = True,
        priors: Priors | None = None,
        max_pending: int = 4,
        in_order: bool = True,
    ):
        self.machine = machine
        self.monitor_id = monitor_id
        self.analyzers = AnalyzerCache(machine, max_analyzers)
        #: Bearing health (baseline, state, RUL), fused over the sensors of each window.
        self.health: MachineHealth | None = MachineHealth(machine, priors) if with_health else None
        self.in_order = in_order
        self.max_pending = max_pending
        self.tolerance_ns = max(1, round(machine.indicator.hop_s * 1e9) // 2)
        self._joins: dict[str, WindowJoin[Member]] = {}
        if self.health is not None:
            self.set_joins(self.health.sensors_of, max_pending)
        self._resets: list[HealthReset] = []
        self._resets_lock = threading.Lock()
        self._resumed: set[str] = set()
        #: Called with a skip reason (``health_out_of_order``) and a count.
        self.on_skip: Callable[[str, int], None] = lambda reason, n: None
        #: Called with each reset applied (the monitor logs it).
        self.on_reset: Callable[[HealthReset], None] = lambda req: None

    # -- the steps
    def indicators(
        self, sensor: str, fs_hz: float, x: np.ndarray, rpm: float | None
    ) -> dict[str, BearingIndicators]:
        """The indicators of every bearing a sensor watches, from one window of samples.

        Raises
        ------
        AnalysisError
            If the window cannot be analysed (its message says why).
        """
        try:
            return self.analyzers.get(sensor, fs_hz).analyze(x, rpm)
        except AnalysisError:
            raise
        except (ValueError, FloatingPointError) as exc:
            raise AnalysisError(str(exc)) from exc

    def window(self, w: WindowReady) -> list[IndicatorRecord]:
        """One sensor's complete window: the records of the groups it completes, with health.

        Raises
        ------
        AnalysisError
            If the window cannot be analysed (nothing else happens then).
        """
        result = self.indicators(w.sensor, w.fs_hz, w.x, w.rpm)
        rpm = w.rpm if w.rpm is not None else self.machine.reference_speed_rpm
        self.apply_resets()
        fault = signal_fault(w.x)
        out: list[IndicatorRecord] = []
        for bearing, ind in result.items():
            rec = IndicatorRecord(
                machine=self.machine.machine,
                sensor=w.sensor,
                bearing=bearing,
                window_start_ns=w.start_ns,
                window_s=w.x.shape[0] / w.fs_hz,
                rpm=rpm,
                first_seq=w.first_seq,
                last_seq=w.last_seq,
                monitor=self.monitor_id,
                indicators=ind,
            )
            member = Member(rec, ind, fault, rpm, w.start_ns / 1e9)
            out.extend(_records(self.join(bearing, w.sensor, w.start_ns, member)))
        return out

    def join(self, bearing: str, sensor: str, start_ns: int, member: Member) -> list[Released]:
        """Add one sensor's window of a bearing; the groups now complete, with their health.

        Without health (``with_health=False``) every member is released alone, without it.
        """
        if self.health is None:
            return [([member.item], None)]
        groups = self._joins[bearing].add(sensor, start_ns, member)
        return [self._health(bearing, g) for _, g in groups]

    def flush(self) -> list[Released]:
        """Release every group the joins hold (at shutdown, or at the end of a record)."""
        return [self._health(b, g) for b, join in self._joins.items() for _, g in join.flush()]

    def flush_records(self) -> list[IndicatorRecord]:
        """:meth:`flush` as records (the monitor's)."""
        return _records(self.flush())

    def set_joins(self, sensors_of: Mapping[str, tuple[str, ...]], max_pending: int) -> None:
        """Join the windows of these sensors per bearing from now on (``analyze``: the sensors
        a record holds, so a record's end releases its groups)."""
        self._joins = {
            b: WindowJoin(tuple(sensors), tolerance_ns=self.tolerance_ns, max_pending=max_pending)
            for b, sensors in sensors_of.items()
            if sensors
        }

    # -- health
    def queue_reset(self, req: HealthReset) -> None:
        """Queue a health reset; it applies before the next window's health (any thread)."""
        with self._resets_lock:
            self._resets.append(req)

    @property
    def pending_resets(self) -> list[HealthReset]:
        """The resets queued and not yet applied (a copy)."""
        with self._resets_lock:
            return list(self._resets)

    def apply_resets(self) -> None:
        """Apply the queued resets (each logged and given to ``on_reset``)."""
        if not self._resets or self.health is None:
            return
        with self._resets_lock:
            todo, self._resets = self._resets, []
        for req in todo:
            self.health.reset(req.bearing, req.age_at_start_h * 3600.0)
            log.warning(
                "health of bearing %s reset (by %s, as claimed): %s",
                req.bearing,
                req.by,
                req.reason,
            )
            self.on_reset(req)

    def resume(self, health: MachineHealth) -> None:
        """Continue from a health state read back from the logs."""
        self.health = health
        self._resumed = set(health.last_t)

    def _health(self, bearing: str, group: dict[str, Member]) -> Released:
        health = self.health
        assert health is not None
        first = next(iter(group.values()))
        items = [m.item for m in group.values()]
        t = first.t_s
        if self.in_order and t <= health.last_t.get(bearing, -math.inf):
            if bearing in self._resumed:
                # data older than the resumed state: another run replayed, not a continuation
                log.warning(
                    "bearing %s: window at %.3f s precedes the resumed health state (%.3f s): "
                    "health restarts from a new baseline",
                    bearing,
                    t,
                    health.last_t[bearing],
                )
                health.reset(bearing)
                health.last_t.pop(bearing, None)
            else:
                # a window released after a later one (a lagging sensor): logged without
                # health rather than feeding the tracker time backwards
                self.on_skip("health_out_of_order", 1)
                self._resumed.discard(bearing)
                return items, None
        self._resumed.discard(bearing)
        h = health.update(
            bearing,
            t,
            {s: m.indicators for s, m in group.items()},
            {s: m.fault for s, m in group.items()},
            first.rpm,
        )
        return items, h


def _records(released: list[Released]) -> list[IndicatorRecord]:
    """The records of released groups, each taking its group's health."""
    out: list[IndicatorRecord] = []
    for items, h in released:
        if h is None:
            out.extend(items)
        else:
            out.extend(rec.model_copy(update={"health": h}) for rec in items)
    return out
