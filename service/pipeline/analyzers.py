"""Analyzers per sensor and sample rate, cached with their shared bearing plans, and the
sensor streams that cut their windows.

:class:`AnalyzerCache` is the one place a :class:`~service.analysis.WindowAnalyzer` is built
for a stream of windows (the monitor, ``clearmon analyze``, ``clearmon audit``): the plans of a
bearing at a rate are shared by the analyzers of all sensors, a rate that cannot be analysed is
remembered with its reason, and the cache is bounded so a peer cycling through sample rates
cannot grow it without end. :func:`sensor_stream` builds a sensor's
:class:`~service.windows.SensorStream` on the grid of :func:`~service.pipeline.sizes.window_sizes`.
"""

from __future__ import annotations

from collections import OrderedDict
from functools import partial

from schemas.machine import MachineConfig
from service.analysis import AnalysisError, BearingPlan, WindowAnalyzer
from service.pipeline.sizes import window_sizes
from service.windows import DEFAULT_HORIZON, DEFAULT_REORDER_TIMEOUT_S, SensorStream

#: Plans kept per bearing before the shared plan cache is cleared (a peer cycling rates).
MAX_PLANS_PER_BEARING = 64


class AnalyzerCache:
    """The analyzers of a machine's sensors, one per ``(sensor, sample rate)``.

    Parameters
    ----------
    machine : MachineConfig
        The machine.
    max_analyzers : int, optional
        Most analyzers (and remembered bad rates) held; the least recently used is dropped
        and rebuilt when asked again. None: no bound (a record's few rates).
    """

    def __init__(self, machine: MachineConfig, max_analyzers: int | None = None):
        self.machine = machine
        self.max_analyzers = max_analyzers
        self._analyzers: OrderedDict[tuple[str, float], WindowAnalyzer] = OrderedDict()
        self._bad_rates: OrderedDict[tuple[str, float], str] = OrderedDict()
        # (bearing, fs) -> plan, shared by the analyzers of all sensors
        self._plans: dict[tuple[str, float], BearingPlan] = {}

    def __len__(self) -> int:
        return len(self._analyzers)

    def __contains__(self, key: object) -> bool:
        return key in self._analyzers

    def get(self, sensor: str, fs_hz: float) -> WindowAnalyzer:
        """The (cached) analyzer of a sensor at a sample rate.

        Raises
        ------
        AnalysisError
            If the machine cannot be analysed at that rate, or the sensor is unknown.
        """
        key = (sensor, fs_hz)
        an = self._analyzers.get(key)
        if an is not None:
            self._analyzers.move_to_end(key)
            return an
        if key in self._bad_rates:
            raise AnalysisError(self._bad_rates[key])
        try:
            if len(self._plans) > MAX_PLANS_PER_BEARING * max(1, len(self.machine.bearings)):
                self._plans.clear()
            an = WindowAnalyzer(self.machine, sensor, fs_hz, self._plans)
        except AnalysisError as exc:
            self._remember_bad(key, str(exc))
            raise
        except KeyError:
            reason = f"unknown sensor {sensor!r}"
            self._remember_bad(key, reason)
            raise AnalysisError(reason) from None
        self._analyzers[key] = an
        if self.max_analyzers is not None and len(self._analyzers) > self.max_analyzers:
            self._analyzers.popitem(last=False)  # least recently used
        return an

    def _remember_bad(self, key: tuple[str, float], reason: str) -> None:
        self._bad_rates[key] = reason
        if self.max_analyzers is not None and len(self._bad_rates) > self.max_analyzers:
            self._bad_rates.popitem(last=False)


def sensor_stream(
    machine: MachineConfig,
    sensor: str,
    horizon: int = DEFAULT_HORIZON,
    reorder_timeout_s: float = DEFAULT_REORDER_TIMEOUT_S,
) -> SensorStream:
    """A sensor's stream (reorder, gaps, windows) on the machine's window grid.

    Parameters
    ----------
    machine : MachineConfig
        The machine (its ``[indicator]`` window and hop).
    sensor : str
        The sensor.
    horizon : int
        Reorder horizon (frames).
    reorder_timeout_s : float
        Longest wait for a missing frame (s).
    """
    return SensorStream(
        sensor, partial(window_sizes, machine.indicator), horizon, reorder_timeout_s
    )
