"""What the routes ask of the monitors, validated: machines, bearings, trends and series.

Functions here take a :class:`~dashboard_api.zenoh_client.MonitorClient` and raise the
:mod:`dashboard_api.errors` exceptions the app turns into 4xx/503 answers.
"""

from __future__ import annotations

import functools
import logging
import math
import re
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from dashboard_api.errors import NotFound, Unavailable
from dashboard_api.models import MonitorOut, ns_to_datetime
from dashboard_api.settings import Settings
from dashboard_api.zenoh_client import MonitorClient, MonitorInfo
from schemas.errors import ConfigError
from schemas.machine import MachineConfig, machine_from_dict
from schemas.records import HEALTH_SERIES, INDICATOR_NAMES, TrendPoint, TrendReply

log = logging.getLogger(__name__)

_NAME_RE = re.compile(r"^[a-z0-9_]{1,64}$")


@functools.lru_cache(maxsize=64)
def parse_machine_toml(text: str) -> MachineConfig | None:
    """A monitor's ``machine_toml`` as a validated config, or None if it does not validate."""
    try:
        return machine_from_dict(tomllib.loads(text), "monitor info")
    except (tomllib.TOMLDecodeError, ConfigError, TypeError, ValueError):
        return None


@dataclass(frozen=True)
class MachineView:
    """A machine as its monitors describe it."""

    machine: str
    config: MachineConfig
    infos: tuple[MonitorInfo, ...]

    @property
    def indicators(self) -> list[str]:
        """Indicator names served: the standard ones plus any a monitor lists as extra."""
        names = list(INDICATOR_NAMES)
        for info in self.infos:
            extra = info.data.get("indicators")
            if isinstance(extra, list):
                names += [n for n in extra if isinstance(n, str) and _NAME_RE.match(n)]
        return list(dict.fromkeys(names))

    def check_bearing(self, bearing: str) -> str:
        """``bearing`` if the machine has it, else :class:`NotFound` naming the known ones."""
        known = [b.id for b in self.config.bearings]
        if bearing not in known:
            raise NotFound(
                f"unknown bearing {bearing!r} of machine {self.machine!r} "
                f"(known: {', '.join(known)})"
            )
        return bearing

    @property
    def series(self) -> list[str]:
        """Trend series served: the indicators, then the health series (one per bearing)."""
        return [*self.indicators, *HEALTH_SERIES]

    def check_indicator(self, indicator: str) -> str:
        """``indicator`` (or a health series) if served, else :class:`NotFound` naming them."""
        if indicator not in self.series:
            raise NotFound(
                f"unknown indicator {indicator[:80]!r} (known: {', '.join(self.series)})"
            )
        return indicator

    def sensors_of(self, bearing: str) -> list[str]:
        """The sensors that watch ``bearing``, in the machine's order."""
        cfg = self.config
        return [s.id for s in cfg.sensors if bearing in cfg.sensor_bearings(s.id)]

    def check_sensor(self, bearing: str, sensor: str) -> str:
        """``sensor`` if it watches ``bearing``, else :class:`NotFound` naming those that do."""
        known = self.sensors_of(bearing)
        if sensor not in known:
            raise NotFound(
                f"unknown sensor {sensor[:80]!r} of bearing {bearing!r} (known: {', '.join(known)})"
            )
        return sensor


def machine_view(client: MonitorClient, machine: str) -> MachineView:
    """Ask ``machine``'s monitors for their info.

    Raises
    ------
    NotFound
        If no monitor of ``machine`` answers.
    Unavailable
        If monitors answer but none sends a valid machine configuration.
    """
    infos = [i for i in client.monitor_infos(machine) if i.machine == machine]
    if not infos:
        raise NotFound(f"unknown machine {machine!r}: no monitor of it answers")
    for info in infos:
        text = info.data.get("machine_toml")
        cfg = parse_machine_toml(text) if isinstance(text, str) else None
        if cfg is not None:
            return MachineView(machine, cfg, tuple(infos))
    raise Unavailable(f"machine {machine!r}: no monitor sent a valid machine configuration")


def monitors_of(
    client: MonitorClient, settings: Settings, machine: str, extra: set[str]
) -> list[MonitorOut]:
    """Every monitor of ``machine`` seen in status messages, liveliness or ``extra`` ids."""
    statuses = {mon: c for (m, mon), c in client.statuses().items() if m == machine}
    alive = {mon for (m, mon) in client.alive() if m == machine}
    now = time.monotonic()
    out = []
    for mon in sorted(set(statuses) | alive | extra):
        cached = statuses.get(mon)
        st = cached.status if cached else None
        out.append(
            MonitorOut(
                monitor=mon,
                alive=mon in alive,
                stale=cached is None or now - cached.received > settings.status_stale_s,
                last_update=ns_to_datetime(st.updated_ns) if st else None,
                status=st,
            )
        )
    return out


def trend_page(
    client: MonitorClient,
    machine: str,
    bearing: str,
    indicator: str,
    start_ns: int | None,
    end_ns: int | None,
    limit: int,
    offset: int,
    sensor: str | None = None,
) -> TrendReply:
    """One page from the monitor serving the bearing.

    Raises
    ------
    Unavailable
        If no monitor serves the bearing's trend.
    """
    rep = client.trend(machine, bearing, indicator, start_ns, end_ns, limit, offset, sensor)
    if rep is None:
        raise Unavailable(f"no monitor serves the trend of {machine}/{bearing}")
    return rep


def trend_pages(
    client: MonitorClient, machine: str, bearing: str, queries: list[dict[str, Any]]
) -> list[TrendReply]:
    """Several pages of a bearing's trends asked at once (keyword arguments of
    :meth:`MonitorClient.trend` per page); errors are raised in the order of ``queries``.

    Raises
    ------
    Unavailable
        If no monitor serves the bearing's trend.
    MonitorReplyError
        If every answer to one of the queries was an error.
    """
    out = []
    for rep in client.trends(machine, bearing, queries):
        if isinstance(rep, Exception):
            raise rep
        if rep is None:
            raise Unavailable(f"no monitor serves the trend of {machine}/{bearing}")
        out.append(rep)
    return out


def fetch_series(
    client: MonitorClient,
    settings: Settings,
    machine: str,
    bearing: str,
    indicator: str,
    start_ns: int | None = None,
    end_ns: int | None = None,
) -> tuple[list[TrendPoint], int]:
    """The latest ``settings.max_series`` points of a trend (oldest first) and the total."""
    chunk = min(settings.monitor_page, settings.max_series)
    first = trend_page(client, machine, bearing, indicator, start_ns, end_ns, chunk, 0)
    return _rest_of_series(client, settings, machine, bearing, indicator, start_ns, end_ns, first)


def fetch_many_series(
    client: MonitorClient,
    settings: Settings,
    machine: str,
    bearing: str,
    indicators: list[str],
) -> list[tuple[list[TrendPoint], int]]:
    """:func:`fetch_series` of several indicators of a bearing, their first pages asked at once."""
    chunk = min(settings.monitor_page, settings.max_series)
    firsts = trend_pages(
        client, machine, bearing, [{"indicator": i, "limit": chunk} for i in indicators]
    )
    return [
        _rest_of_series(client, settings, machine, bearing, ind, None, None, first)
        for ind, first in zip(indicators, firsts, strict=True)
    ]


def _rest_of_series(
    client: MonitorClient,
    settings: Settings,
    machine: str,
    bearing: str,
    indicator: str,
    start_ns: int | None,
    end_ns: int | None,
    first: TrendReply,
) -> tuple[list[TrendPoint], int]:
    """The series whose first page (offset 0) is ``first``: later pages are read as needed."""
    chunk = min(settings.monitor_page, settings.max_series)
    total = first.total
    offset = max(total - settings.max_series, 0)
    points = list(first.points) if offset == 0 else []
    pos = len(points) if offset == 0 else offset
    while pos < total and len(points) < settings.max_series:
        page = trend_page(client, machine, bearing, indicator, start_ns, end_ns, chunk, pos)
        if not page.points:
            break
        points.extend(page.points)
        pos += len(page.points)
    return points[-settings.max_series :], total


def first_values(
    client: MonitorClient, machine: str, bearing: str, indicator: str, n: int
) -> list[float]:
    """The first ``n`` values of a trend (the baseline windows)."""
    page = trend_page(client, machine, bearing, indicator, None, None, n, 0)
    return [p.value for p in page.points[:n]]


def monotonicity_function() -> Callable[..., float]:
    """``service.dsp.trend.monotonicity``, or :class:`Unavailable` if it is not installed."""
    try:
        from service.dsp.trend import monotonicity
    except ImportError:
        raise Unavailable("monotonicity is unavailable: service.dsp.trend is missing") from None
    return monotonicity


def monotonicity_of(
    values: list[float], method: str, smooth: int, instants: int | None = None
) -> float | None:
    """Monotonicity of ``values`` (non-finite values dropped); None below 2 points.

    ``instants``: read at that many block means first (the paper's Table 11: 15).
    """
    x = [v for v in values if math.isfinite(v)]
    if len(x) < 2:
        return None
    value = float(monotonicity_function()(x, method=method, smooth=smooth, instants=instants))
    return value if math.isfinite(value) else None
