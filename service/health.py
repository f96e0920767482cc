"""Bearing health of a machine, window by window: the one code path of analyze, monitor,
audit and evaluate (reached from a window through
:class:`service.pipeline.records.RecordPipeline`).

:class:`MachineHealth` holds one :class:`~service.prognostics.tracker.BearingTracker` per
bearing, built from the machine's ``[health]`` section (:func:`health_params`: the section's
own rule fields; :func:`health_priors`: its priors in seconds). :meth:`MachineHealth.update`
takes one window's indicators from the sensors that watch a bearing and returns the tracker's
answer, the :class:`~schemas.health.BearingHealth` that the bearing's records carry; the
whole state is JSON (:meth:`MachineHealth.header`, written as the ``clearmon.health``
metadata of :mod:`service.storage.layout`) so that monitors write it at the start of every log
file and resume from it; :meth:`MachineHealth.replay` recomputes it over logged records.

The windows of the several sensors that watch one bearing are grouped by
:class:`service.pipeline.join.WindowJoin` (stream joining, not health: it lives there).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator, Mapping
from typing import Any

from schemas.health import HOUR_S
from schemas.machine import HealthConfig, MachineConfig
from schemas.records import BearingHealth, BearingIndicators, IndicatorRecord
from service.pipeline.join import logged_groups
from service.prognostics.life import weibull_from_l10
from service.prognostics.params import (
    DegradationPrior,
    HealthParams,
    IndicatorFailure,
    LifeParams,
    Priors,
)
from service.prognostics.tracker import BearingTracker
from service.storage.layout import META_HEALTH, META_HEALTH_RESET

#: Version of the health computation written with its state (bump when results change).
HEALTH_VERSION = "5"
#: Time from watch to failure that the default degradation-rate prior assumes (h).
DEFAULT_WATCH_TO_FAILURE_H = 720.0


def health_params(cfg: HealthConfig) -> HealthParams:
    """The baseline, index and state rule of a ``[health]`` section: its own fields, as the
    rule's model (:class:`schemas.health.HealthParams`, which the section derives from)."""
    return HealthParams.of(cfg)


def health_priors(cfg: HealthConfig) -> Priors:
    """Life and degradation priors of a ``[health]`` section.

    The life prior is the Weibull of ``life_scale_h`` (learned) or of ``rated_l10_h``
    (rated) with ``weibull_shape``. The degradation prior of ``(a, b)`` in
    ``ln HI = a + b tau`` has mean ``(onset_log_hi, rate)``: by default ``ln watch`` and the
    rate that takes the index from watch to the failure level in
    ``DEFAULT_WATCH_TO_FAILURE_H``.
    """
    if cfg.life_scale_h is not None:
        scale = cfg.life_scale_h * HOUR_S
        life_src = f"Weibull scale {cfg.life_scale_h:g} h, shape {cfg.weibull_shape:g}"
    else:
        scale = weibull_from_l10(cfg.rated_l10_h * HOUR_S, cfg.weibull_shape)
        life_src = f"rated L10 {cfg.rated_l10_h:g} h, Weibull shape {cfg.weibull_shape:g}"
    a = math.log(cfg.watch) if cfg.onset_log_hi is None else cfg.onset_log_hi
    d = math.log(cfg.failure_health_index)
    if cfg.degradation_rate_per_h is not None:
        b = cfg.degradation_rate_per_h / HOUR_S
    else:
        b = (d - math.log(cfg.watch)) / (DEFAULT_WATCH_TO_FAILURE_H * HOUR_S)
    sd_b = b if cfg.degradation_rate_sd_per_h is None else cfg.degradation_rate_sd_per_h / HOUR_S
    sd_a = cfg.onset_log_hi_sd
    c = cfg.degradation_rate_ab_corr * sd_a * sd_b
    return Priors(
        life=LifeParams(
            scale_s=scale,
            shape=cfg.weibull_shape,
            age_at_start_s=cfg.age_at_start_h * HOUR_S,
            source=life_src,
            operating_points=tuple((float(n), float(p)) for n, p in cfg.operating_points),
            load_exponent=cfg.load_life_exponent,
        ),
        degradation=DegradationPrior(
            mean=(a, b),
            cov=((sd_a**2, c), (c, sd_b**2)),
            noise_var=cfg.model_noise_sd**2,
            failure_log_hi=d,
            source=cfg.priors_source,
        ),
        version=HEALTH_VERSION,
        after_onset=_episode(cfg.onset_life_scale_h, cfg.onset_life_shape, cfg.priors_source),
        after_alarm=_episode(cfg.alarm_life_scale_h, cfg.alarm_life_shape, cfg.priors_source),
        before_onset=_episode(cfg.onset_age_scale_h, cfg.onset_age_shape, cfg.priors_source)
        if cfg.rul_while_ok == "onset_then_episode"
        else None,
        rul_band_scale=cfg.rul_band_scale,
        indicator_failure=_indicator_failure(cfg),
    )


#: Vague prior of the indicator failure model ``d = a + b tau`` (``d`` = ln(x / level)): sd 5
#: of ``a`` (a factor e^5 ~ 150 on the level at onset), sd 0.01/s of ``b`` (an e-fold in
#: 100 s), both centred on 0: the windows since onset decide, not an assumed wear rate.
INDICATOR_FAILURE_PRIOR_SD = (5.0, 0.01)


def _indicator_failure(cfg: HealthConfig) -> IndicatorFailure | None:
    crit = cfg.failure_criterion()
    if crit is None:
        return None
    sd_a, sd_b = INDICATOR_FAILURE_PRIOR_SD
    src = f"configured: {crit[0]} at {crit[1]:g}" + (
        f" (ISO 10816-3 zone {cfg.failure_iso_zone}, group {cfg.iso_group}, {cfg.iso_foundation})"
        if cfg.failure_iso_zone
        else ""
    )
    return IndicatorFailure(
        crit[0],
        crit[1],
        DegradationPrior(
            mean=(0.0, 0.0),
            cov=((sd_a**2, 0.0), (0.0, sd_b**2)),
            noise_var=cfg.failure_noise_sd**2,
            failure_log_hi=0.0,
            source=src,
        ),
    )


def _episode(scale_h: float | None, shape: float, source: str) -> LifeParams | None:
    if scale_h is None:
        return None
    return LifeParams(scale_s=scale_h * HOUR_S, shape=shape, source=source)


class MachineHealth:
    """Health trackers of every bearing of a machine.

    Parameters
    ----------
    machine : MachineConfig
        The machine; its ``[health]`` section gives the parameters and priors.
    priors : Priors, optional
        Priors to use instead of the section's (evaluation with learned priors).
    """

    def __init__(self, machine: MachineConfig, priors: Priors | None = None):
        self.machine = machine
        self.params = health_params(machine.health)
        self.priors = priors if priors is not None else health_priors(machine.health)
        self.sensors_of: dict[str, tuple[str, ...]] = {
            b.id: tuple(s.id for s in machine.sensors if b.id in machine.sensor_bearings(s.id))
            for b in machine.bearings
        }
        self.trackers = {
            b: BearingTracker(sensors, self.params, self.priors)
            for b, sensors in self.sensors_of.items()
            if sensors
        }
        #: Time of the last window each bearing took (s), so a replay skips what it has seen.
        self.last_t: dict[str, float] = {}

    def update(
        self,
        bearing: str,
        t_s: float,
        indicators: Mapping[str, BearingIndicators],
        faults: Mapping[str, str | None] | None = None,
        rpm: float | None = None,
    ) -> BearingHealth:
        """One window of one bearing.

        Parameters
        ----------
        bearing : str
            The bearing.
        t_s : float
            Time of the window (s; any origin fixed for the run, e.g. ns since the epoch / 1e9).
        indicators : mapping of sensor id to BearingIndicators
            The bearing's indicators from each sensor that gave this window.
        faults : mapping of sensor id to fault name or None, optional
            Sensor faults of the window (:func:`service.prognostics.signal_check.signal_fault`).
        rpm : float, optional
            Reference-shaft speed of the window (rpm: the records' ``rpm``), for the life
            prior's equivalent age where ``[health] operating_points`` are given.
        """
        values = {s: ind.model_dump() for s, ind in indicators.items()}
        self.last_t[bearing] = float(t_s)
        return self.trackers[bearing].update(t_s, values, faults, rpm)

    def reset(self, bearing: str, age_at_start_s: float = 0.0) -> None:
        """Restart a bearing's baseline, state and age (after a repair or replacement)."""
        self.trackers[bearing].reset(age_at_start_s)

    def header(self) -> dict[str, Any]:
        """What a log file starts with: version, parameters, priors and every tracker's state."""
        return {
            "version": HEALTH_VERSION,
            "config": self.machine.health.model_dump(mode="json"),
            "priors": self.priors.to_dict(),
            "state": {b: t.state_dict() for b, t in self.trackers.items()},
            "last_t": dict(self.last_t),
        }

    def header_metadata(self) -> dict[str, str]:
        """:meth:`header` as an MCAP metadata map (one JSON string)."""
        return {"header": json.dumps(self.header(), sort_keys=True)}

    def load_header(self, d: Mapping[str, Any]) -> None:
        """Resume from :meth:`header` (priors and states; the config must match).

        Raises
        ------
        ValueError
            If the header was written by another health version or another ``[health]``.
        """
        if d.get("version") != HEALTH_VERSION:
            raise ValueError(f"health state of version {d.get('version')!r}, not {HEALTH_VERSION}")
        if d.get("config") != self.machine.health.model_dump(mode="json"):
            raise ValueError("health state was written with another [health] configuration")
        self.priors = Priors.from_dict(dict(d["priors"]))
        for b, t in self.trackers.items():
            t.priors = self.priors
            if b in d["state"]:
                t.load_state(d["state"][b])
        self.last_t = {b: float(v) for b, v in d.get("last_t", {}).items()}

    def replay(
        self, records: Iterable[IndicatorRecord]
    ) -> Iterator[tuple[list[IndicatorRecord], BearingHealth]]:
        """Recompute health over logged records (in their logged order).

        Consecutive records of the same bearing and window are one window of that bearing
        (the monitor writes them together); windows at or before the bearing's ``last_t``
        (already in the state) are skipped. Each sensor's fault is read back from the logged
        health.

        Yields
        ------
        (records, health)
            The window's logged records and the health recomputed for it.
        """
        for group in logged_groups(records):
            r0 = group[0]
            t = r0.window_start_ns / 1e9
            if r0.bearing not in self.trackers or t <= self.last_t.get(r0.bearing, -math.inf):
                continue
            faults = {
                r.sensor: (r.health.sensor_faults.get(r.sensor) if r.health else None)
                for r in group
            }
            h = self.update(r0.bearing, t, {r.sensor: r.indicators for r in group}, faults, r0.rpm)
            yield group, h


def health_from_metadata(
    machine: MachineConfig, metadata: Mapping[str, Mapping[str, str]]
) -> MachineHealth | None:
    """The health state a log file starts with, or None if the file has none.

    Raises
    ------
    ValueError
        If the state is unreadable or was written with another ``[health]`` or version.
    """
    meta = metadata.get(META_HEALTH)
    if meta is None or "header" not in meta:
        return None
    try:
        d = json.loads(meta["header"])
    except json.JSONDecodeError as exc:
        raise ValueError(f"{META_HEALTH} metadata is not JSON: {exc}") from None
    mh = MachineHealth(machine)
    mh.load_header(d)
    return mh


__all__ = [
    "DEFAULT_WATCH_TO_FAILURE_H",
    "HEALTH_VERSION",
    "HOUR_S",
    "INDICATOR_FAILURE_PRIOR_SD",
    "META_HEALTH",
    "META_HEALTH_RESET",
    "MachineHealth",
    "health_from_metadata",
    "health_params",
    "health_priors",
]
