"""A bearing's health: the rule that computes it, the answer after a window, what states mean.

One definition of each, shared by every process:

- :class:`HealthParams`: the baseline, health index and state rule, whose levels are
  :class:`HealthLevels`; the machine's ``[health]`` section is one
  (:class:`schemas.machine.HealthConfig` derives from it, adding the priors), the tracker
  (:class:`service.prognostics.tracker.BearingTracker`) reads it and the API shows its levels.
- :class:`BearingHealth`: a bearing's health after one window. The tracker returns it,
  indicator records carry it (:class:`schemas.records.IndicatorRecord`) and the API's answer
  (``dashboard_api.health_models.HealthOut``) derives from it. Its remaining useful life is a
  :class:`RulDistribution` (:attr:`BearingHealth.rul`): the answer (the median, or the
  quantile ``[health] rul_quantile`` names), 10-90 % band and source; on
  the wire and in MCAP logs these are the four flat fields ``rul_s``, ``rul_low_s``,
  ``rul_high_s`` and ``rul_source``.
- :data:`STATE_MEANINGS`: what each state says, in plain words: ``watch`` is the early
  warning, not yet confirmed; ``alarm`` is confirmed (:data:`CONFIRMED`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, model_validator

#: Seconds per hour: the ``[health]`` section writes times in hours.
HOUR_S = 3600.0

HealthState = Literal["learning", "ok", "watch", "alarm"]
RulSource = Literal["prior", "model"]

#: Health states, from least to most severe (``learning``: baseline incomplete).
HEALTH_STATES: tuple[str, ...] = ("learning", "ok", "watch", "alarm")

#: Sources of a RUL answer (``BearingHealth.rul_source``), in code order.
RUL_SOURCES: tuple[str, ...] = ("prior", "model")

#: Whether a state is a confirmed one: ``watch`` is the early heads-up (False), ``alarm`` the
#: confirmed state (True); ``learning`` and ``ok`` are neither (absent).
CONFIRMED: dict[str, bool] = {"watch": False, "alarm": True}

#: Each state in plain words, as the API's health answer and the notifications say it.
STATE_MEANINGS: dict[str, str] = {
    "learning": "learning the baseline: no health answer yet",
    "ok": "no departure from the baseline",
    "watch": "early warning, not yet confirmed (the health index has stayed above the watch level)",
    "alarm": "confirmed (the health index has stayed above the alarm level)",
}

#: The short form of :data:`STATE_MEANINGS` for watch and alarm (a notification's title).
STATE_LABELS: dict[str, str] = {"watch": "early warning", "alarm": "confirmed"}


class HealthLevels(BaseModel):
    """The levels of a bearing's health rule: what the API shows beside the health answer.

    The health index's watch and alarm levels and its level at end of life (robust-scale
    units), the windows that confirm and clear a state, and the baseline's windows.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    watch: float = Field(
        default=2.0, gt=0, description="health index (robust-scale units) that raises 'watch'"
    )
    alarm: float = Field(
        default=4.0, gt=0, description="health index (robust-scale units) that raises 'alarm'"
    )
    failure_health_index: float = Field(
        default=20.0,
        gt=0,
        description="health index at end of life (the RUL's target). Default 20: the median "
        "end-of-life level of the FEMTO learning runs (an assumption elsewhere; learn or "
        "configure it)",
    )
    confirm: int = Field(
        default=5, ge=1, le=10_000, description="windows above a level before the state rises"
    )
    clear: int = Field(
        default=30,
        ge=1,
        le=100_000,
        description="windows below hysteresis x the level before it falls",
    )
    hysteresis: float = Field(
        default=0.7,
        gt=0,
        lt=1,
        description="fraction (0..1) of a level below which a state may clear",
    )
    baseline_windows: int = Field(
        default=100, ge=5, le=1_000_000, description="windows that make the baseline"
    )

    @classmethod
    def of(cls, source: HealthLevels) -> Self:
        """This model's fields taken from ``source`` (a ``[health]`` section, or any model
        derived from this one that holds them)."""
        return cls.model_validate({k: getattr(source, k) for k in cls.model_fields})

    @model_validator(mode="after")
    def _levels(self) -> Self:
        if not self.watch < self.alarm:
            raise ValueError(f"watch ({self.watch}) must be below alarm ({self.alarm})")
        if not self.alarm < self.failure_health_index:
            raise ValueError(
                f"failure_health_index ({self.failure_health_index}) must be above alarm "
                f"({self.alarm})"
            )
        return self


class HealthParams(HealthLevels):
    """The baseline, health index and state rule of a bearing's health: its levels and how
    deviations are learned and fused.

    The machine's ``[health]`` section holds these fields (with its life and RUL priors
    beside them); the tracker reads them. Times are in hours, as the section writes them;
    :attr:`baseline_s` gives seconds.
    """

    indicators: tuple[str, ...] = Field(
        default=("rms", "peak"), min_length=1, description="indicators fused into the index"
    )
    rul_indicators: tuple[str, ...] | None = Field(
        default=None,
        min_length=1,
        description="indicators fused into the index the RUL follows (its degradation model, "
        "failure level and episode onset); default: the same as indicators. The state "
        "(watch, alarm) follows indicators either way",
    )
    baseline_h: float | None = Field(
        default=None, gt=0, description="the baseline lasts at least this long (h), if given"
    )
    min_scale: float = Field(
        default=0.05,
        gt=0,
        le=5,
        description="floor of a log indicator's robust scale (natural-log units)",
    )
    smooth: int = Field(
        default=1, ge=1, le=1000, description="windows in the running median of the index"
    )
    rul_quantile: float = Field(
        default=0.5,
        ge=0.1,
        le=0.9,
        description="quantile of the remaining life given as the answer (rul_s): 0.5, the "
        "median; where a late answer costs k times an early one and the cost grows linearly "
        "with the error, 1 / (1 + k) minimises the expected cost (a failure in service "
        "against a planned repair). The 10-90 % band is the same either way",
    )

    @property
    def rul_index_indicators(self) -> tuple[str, ...]:
        """The indicators of the index the RUL follows: :attr:`rul_indicators`, or
        :attr:`indicators` when not given."""
        return self.indicators if self.rul_indicators is None else tuple(self.rul_indicators)

    @property
    def rul_decoupled(self) -> bool:
        """Whether the RUL follows an index of its own (other indicators than the state's)."""
        return self.rul_index_indicators != tuple(self.indicators)

    @property
    def baseline_s(self) -> float | None:
        """:attr:`baseline_h` in seconds (None when not given)."""
        return None if self.baseline_h is None else self.baseline_h * HOUR_S


@dataclass(frozen=True, slots=True)
class RulDistribution:
    """Remaining useful life as a distribution: the answer, the 10-90 % band (s) and source.

    Attributes
    ----------
    estimate_s : float
        The answer (s): the quantile :attr:`HealthParams.rul_quantile` of the remaining life,
        the median by default.
    low_s, high_s : float
        10 % and 90 % quantiles of the remaining life (s).
    source : str
        ``prior`` (the life distribution given the age) or ``model`` (degradation model).
    """

    estimate_s: float
    low_s: float
    high_s: float
    source: RulSource

    def fields(self) -> dict[str, Any]:
        """The four flat fields of :class:`BearingHealth` that hold it (its wire form)."""
        return {
            "rul_s": self.estimate_s,
            "rul_low_s": self.low_s,
            "rul_high_s": self.high_s,
            "rul_source": self.source,
        }


class BearingHealth(BaseModel):
    """A bearing's health after one window, as the monitor (and ``clearmon analyze``) computed it.

    Times are the bearing's age: seconds since monitoring (or the last reset) started, plus
    the configured age at start.
    """

    model_config = ConfigDict(frozen=True, allow_inf_nan=False)

    state: HealthState = Field(
        description="learning until the baseline is complete, then ok, watch (an early "
        "warning, not yet confirmed) or alarm (confirmed)"
    )
    health_index: float | None = Field(
        default=None, description="fused health index (units of the baseline's robust scale)"
    )
    deviations: dict[str, float] = Field(
        default_factory=dict, description="each fused indicator's deviation (robust-scale units)"
    )
    indicator_states: dict[str, str] = Field(
        default_factory=dict, description="each fused indicator's own state (information)"
    )
    onset_s: float | None = Field(default=None, description="age at onset of the departure (s)")
    age_s: float = Field(description="age of the bearing at this window (s)")
    rul_s: float | None = Field(
        default=None,
        ge=0,
        description="remaining life (s): the median, or the quantile [health] rul_quantile names",
    )
    rul_low_s: float | None = Field(default=None, ge=0, description="10 % quantile of RUL (s)")
    rul_high_s: float | None = Field(default=None, ge=0, description="90 % quantile of RUL (s)")
    rul_source: RulSource | None = Field(
        default=None,
        description="prior: the life distribution given the age; model: the degradation model",
    )
    sensor_faults: dict[str, str] = Field(
        default_factory=dict, description="sensor id to fault (flatline, clipping, ...)"
    )
    missing_sensors: list[str] = Field(
        default_factory=list, description="sensors expected but absent from this window"
    )
    baseline_windows: int = Field(default=0, ge=0, description="windows learned")

    @property
    def rul(self) -> RulDistribution | None:
        """The remaining useful life as a distribution (None while learning)."""
        if (
            self.rul_s is None
            or self.rul_low_s is None
            or self.rul_high_s is None
            or self.rul_source is None
        ):
            return None
        return RulDistribution(self.rul_s, self.rul_low_s, self.rul_high_s, self.rul_source)
