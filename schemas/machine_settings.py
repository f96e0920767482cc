"""The settings sections of a machine configuration: ``[indicator]``, ``[health]``,
``[retention]`` (read by the service) and ``[physics]`` (read by the simulator only).

Every key is optional, with the defaults and limits stated beside it.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, field_validator, model_validator

from schemas.health import HealthParams
from schemas.machine_parts import StrictModel

__all__ = [
    "HealthConfig",
    "IndicatorConfig",
    "PhysicsConfig",
    "RetentionConfig",
    "SupportConfig",
]


class IndicatorConfig(StrictModel):
    """Windowing and indicator settings (all optional)."""

    window_s: float = Field(default=10.0, gt=0)
    hop_s: float = Field(default=10.0, gt=0)
    segment_s: float | None = Field(default=None, gt=0)
    overlap: float = Field(default=0.5, ge=0, lt=1)
    fault_harmonics: int = Field(default=3, ge=1, le=10)
    carrier_harmonics: int = Field(default=3, ge=1, le=10)
    #: Relative half-width of the band searched around each predicted line (speed and slip
    #: errors); at least one frequency bin is always searched.
    tolerance: float = Field(default=0.005, ge=0, le=0.05)
    #: Shortest and longest automatic segment (s); see ``service.dsp.segments``.
    min_segment_s: float = Field(default=0.25, gt=0)
    max_segment_s: float = Field(default=4.0, gt=0)
    #: Lower edge of the high band whose mean square is ``hf_energy`` (Hz; up to Nyquist);
    #: None: a quarter of the sensor's sample rate (6.4 kHz at FEMTO's 25.6 kHz).
    hf_cutoff_hz: float | None = Field(default=None, gt=0)


class HealthConfig(HealthParams):
    """The ``[health]`` section: baseline, health index, states and RUL priors (all optional).

    Defaults of the baseline, index and states were chosen on the six FEMTO/PRONOSTIA learning
    runs (README "Bearing health"); the life and degradation defaults are generic assumptions
    for a machine without runs to failure (stated beside each), to be replaced by learned or
    rated values.

    The levels, baseline, index and state fields (``watch`` ... ``smooth``, with the failure
    level ``failure_health_index``) are those of :class:`schemas.health.HealthParams`, defined
    there once; this section adds the priors.
    """

    #: Age of the bearings when monitoring starts (h since installation).
    age_at_start_h: float = Field(default=0.0, ge=0)
    #: Life prior: a rated L10 life (h) with a Weibull shape (ISO 281 uses 1.5), or a Weibull
    #: scale (h) learned from runs to failure (then rated_l10_h is ignored). Default 20 000 h:
    #: a common design life of industrial gearbox bearings.
    rated_l10_h: float = Field(default=20_000.0, gt=0)
    life_scale_h: float | None = Field(default=None, gt=0)
    weibull_shape: float = Field(default=1.5, gt=0, le=20)
    #: Operating points ``[rpm, radial load N]`` of the bearings; with them the life prior is
    #: that at the first point and a bearing's age counts in equivalent time there (ISO 281:
    #: an hour at speed n and load P uses (n / n0) (P / P0)^p hours of that life; the load at
    #: other speeds interpolated in speed). Empty: age in plain time at any speed.
    operating_points: list[tuple[float, float]] = Field(default_factory=list)
    #: ISO 281 load-life exponent p: 3 for ball bearings, 10/3 for roller bearings.
    load_life_exponent: float = Field(default=3.0, gt=0, le=10)
    #: Degradation prior: ln HI = a + b tau after onset. Defaults: a at the watch level with
    #: a standard deviation of 0.5; b such that watch -> failure takes about 30 days, with a
    #: standard deviation as large as the mean (a slow industrial wear-out, an assumption).
    onset_log_hi: float | None = None
    onset_log_hi_sd: float = Field(default=0.5, gt=0)
    degradation_rate_per_h: float | None = Field(default=None, gt=0)
    degradation_rate_sd_per_h: float | None = Field(default=None, gt=0)
    degradation_rate_ab_corr: float = Field(default=0.0, gt=-1, lt=1)
    #: Episode priors (optional, learned): Weibull scale (h) and shape of the time from onset
    #: (watch or worse) to end of life, and from the first alarm of the episode to end of life.
    #: After onset the RUL is the earliest of the life prior, these and the model.
    onset_life_scale_h: float | None = Field(default=None, gt=0)
    onset_life_shape: float = Field(default=1.5, gt=0, le=20)
    alarm_life_scale_h: float | None = Field(default=None, gt=0)
    alarm_life_shape: float = Field(default=1.5, gt=0, le=20)
    #: The RUL while its index has no onset: "life", the life prior given survival to the
    #: present age; "onset_then_episode", the time to onset given none by the present age
    #: (the Weibull of the onset ages below) plus the time from onset to end of life (the
    #: episode prior above), their sum's quantiles by numerical convolution. Learned priors
    #: (``clearmon evaluate --fit-priors``, leave one out) include the onset ages' Weibull
    #: only with "onset_then_episode"; without it, or without an episode prior, "life".
    rul_while_ok: Literal["life", "onset_then_episode"] = "life"
    #: Weibull scale (h, equivalent time at the first operating point) and shape of the age at
    #: the onset of the degradation that ends the life (learned; read with
    #: ``rul_while_ok = "onset_then_episode"``).
    onset_age_scale_h: float | None = Field(default=None, gt=0)
    onset_age_shape: float = Field(default=1.5, gt=0, le=20)
    #: Factor on the RUL band's distances from its median (learned: ``clearmon evaluate
    #: --fit-priors``, so that the actual RUL falls inside the 10-90 % band of 80 % of the
    #: leave-one-out estimates; 1: the band as the answers give it).
    rul_band_scale: float = Field(default=1.0, gt=0, le=100)
    #: Scatter of ln HI about the model (natural-log units).
    model_noise_sd: float = Field(default=0.3, gt=0)
    #: Failure criterion on an indicator, configured (both keys, or an ISO zone): the level
    #: of ``failure_indicator`` (its unit: g, mm/s...) on any of the bearing's sensors that
    #: ends its life. With it, after onset, a second exponential model of that indicator
    #: (vague prior: its windows since onset decide) extrapolates to the level, and the RUL is
    #: the earlier of both answers.
    failure_indicator: str | None = None
    failure_level: float | None = Field(default=None, gt=0)
    #: Or: the start of an ISO 10816-3 zone of ``velocity_rms`` (``C`` restricted operation,
    #: ``D`` damage likely) for the machine's group (1: 300 kW - 50 MW, 2: 15 - 300 kW) and
    #: foundation.
    failure_iso_zone: Literal["C", "D"] | None = None
    iso_group: Literal[1, 2] = 2
    iso_foundation: Literal["rigid", "flexible"] = "rigid"
    #: Scatter of the log indicator about that model (natural-log units): default 0.3, the
    #: same as the index model's default.
    failure_noise_sd: float = Field(default=0.3, gt=0)
    #: Where the priors come from (free text, stored with them).
    priors_source: str = "configured defaults"

    @field_validator("indicators", "rul_indicators")
    @classmethod
    def _known_indicators(cls, v: tuple[str, ...] | None) -> tuple[str, ...] | None:
        from schemas.records import INDICATOR_NAMES

        if v is None:
            return v

        unknown = [k for k in v if k not in INDICATOR_NAMES]
        if unknown:
            raise ValueError(f"unknown indicator(s) {unknown} (known: {list(INDICATOR_NAMES)})")
        if len(set(v)) != len(v):
            raise ValueError("indicators must not repeat")
        return v

    @field_validator("operating_points")
    @classmethod
    def _operating_points(cls, v: list[tuple[float, float]]) -> list[tuple[float, float]]:
        for rpm, load in v:
            if not (0 < rpm <= 1.0e5 and math.isfinite(rpm)):
                raise ValueError(f"speed {rpm} rpm must be in (0, 1e5]")
            if not (load > 0 and math.isfinite(load)):
                raise ValueError(f"load {load} N must be positive and finite")
        if len({rpm for rpm, _ in v}) != len(v):
            raise ValueError("operating points must have distinct speeds")
        return v

    @model_validator(mode="after")
    def _failure_criterion(self) -> HealthConfig:
        from schemas.records import INDICATOR_NAMES

        if self.failure_iso_zone is not None:
            if self.failure_level is not None or self.failure_indicator not in (
                None,
                "velocity_rms",
            ):
                raise ValueError(
                    "failure_iso_zone sets the failure level of velocity_rms: give it alone, "
                    "not with failure_level or another failure_indicator"
                )
        elif (self.failure_indicator is None) != (self.failure_level is None):
            raise ValueError("failure_indicator and failure_level go together")
        if self.failure_indicator is not None and self.failure_indicator not in INDICATOR_NAMES:
            raise ValueError(
                f"failure_indicator {self.failure_indicator!r} is not an indicator "
                f"(known: {list(INDICATOR_NAMES)})"
            )
        return self

    def failure_criterion(self) -> tuple[str, float] | None:
        """The configured indicator failure criterion ``(indicator, level)``, if any."""
        if self.failure_iso_zone is not None:
            from schemas.iso10816 import zone_start_mm_s

            level = zone_start_mm_s(self.failure_iso_zone, self.iso_group, self.iso_foundation)
            return "velocity_rms", level
        if self.failure_indicator is not None and self.failure_level is not None:
            return self.failure_indicator, self.failure_level
        return None


class RetentionConfig(StrictModel):
    """The ``[retention]`` section: how long raw frames and records are kept (all optional).

    The default keeps raw frames 24 h (``raw_max_age_h``), the frames around every state
    change (``keep_around_changes_s``) and one frames file per hour (``snapshot_every_h``) as
    long as the records, and the records forever. Frames are then logged apart from records
    (``docs/storage.md``, "Retention") and a closed frames file is deleted once it is older than
    ``raw_max_age_h`` or the frames files exceed ``raw_max_bytes``, unless it overlaps a
    bearing state change (its window +- ``keep_around_changes_s``) or holds the first window of
    a ``snapshot_every_h`` interval. ``raw_max_age_h = 0`` with no ``raw_max_bytes`` keeps
    every frame (the earlier single-file layout, nothing deleted; ``clearmon monitor
    --keep-raw``).
    """

    #: Frames files whose last frame is older than this are removed (hours; 0: no age limit).
    raw_max_age_h: float = Field(default=24.0, ge=0)
    #: Frames files beyond this many bytes in total are removed, oldest first.
    raw_max_bytes: int | None = Field(default=None, gt=0)
    #: Frames files overlapping a state change's window +- this margin are kept (s).
    keep_around_changes_s: float = Field(default=600.0, ge=0)
    #: The frames file holding the first frame of every interval of this length is kept as
    #: long as the records (hours; 0: no snapshots).
    snapshot_every_h: float = Field(default=1.0, ge=0)
    #: Longest a frames file stays open when a raw limit is set (s): files are removed or
    #: kept whole, so a snapshot keeps about this much signal.
    frames_file_s: float = Field(default=60.0, gt=0)
    #: Records older than this are removed from the record files and the historian (days);
    #: None: forever.
    records_max_age_d: float | None = Field(default=None, gt=0)

    @property
    def limits_raw(self) -> bool:
        """Whether a raw limit is configured (the monitor then splits frames from records)."""
        return self.raw_max_age_h > 0 or self.raw_max_bytes is not None


class SupportConfig(StrictModel):
    """Shaft and housing masses, stiffnesses and dampings at a bearing, for the physics model.

    Every key is optional; an absent key keeps the paper's Table 2 value (shaft mass 1.30 kg,
    housing mass 0.50 kg, shaft stiffness 3.0e8 N/m, housing stiffness 5.0e8 N/m). An absent
    damping is Table 2's where the mass and stiffness it belongs to are Table 2's, else 10 % of
    critical, ``2 x 0.10 x sqrt(m K)`` (the ratio Table 2's dampings were made with).
    """

    #: Shaft mass at the bearing (kg), (0, 1e4].
    shaft_mass_kg: float | None = Field(default=None, gt=0, le=1.0e4)
    #: Housing mass at the bearing (kg), (0, 1e5].
    housing_mass_kg: float | None = Field(default=None, gt=0, le=1.0e5)
    #: Stiffness tying the bearing's shaft node to its gear body (N/m), (0, 1e12].
    shaft_stiffness_n_m: float | None = Field(default=None, gt=0, le=1.0e12)
    #: Housing-to-ground stiffness (N/m), (0, 1e12].
    housing_stiffness_n_m: float | None = Field(default=None, gt=0, le=1.0e12)
    #: Shaft damping (N s/m), (0, 1e8].
    shaft_damping_n_s_m: float | None = Field(default=None, gt=0, le=1.0e8)
    #: Housing damping (N s/m), (0, 1e8].
    housing_damping_n_s_m: float | None = Field(default=None, gt=0, le=1.0e8)


class PhysicsConfig(StrictModel):
    """The ``[physics]`` section: operating inputs of the physics model (all optional).

    Read only by the simulator (``clearmon physics``, the clearance signatures); the
    monitoring ignores it.
    """

    #: Output torque (N m) on the last driven shaft of the gear train, balanced back through
    #: the chain. Default 60 N m: the gear torque of the paper's simulation (Table 3). Range
    #: (0, 1e5] N m, the physics model's own limit.
    load_torque_nm: float = Field(default=60.0, gt=0.0, le=1.0e5)
    #: Supports of every bearing (``[physics.support]``); absent keys: Table 2.
    support: SupportConfig = Field(default_factory=SupportConfig)
    #: Per-bearing supports (``[physics.supports.<bearing id>]``), over ``support``.
    supports: dict[str, SupportConfig] = Field(default_factory=dict)
