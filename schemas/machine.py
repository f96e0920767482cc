"""Machine configuration: the gear train, bearings, sensors and indicator settings.

A machine is written in TOML (see the README's "Machine configuration" section), validated by
pydantic, and then trusted everywhere else. Lengths are given in mm and speeds in rpm in the
file, as maintenance engineers write them; :class:`MachineConfig` exposes SI values (m, Hz)
through its methods. Errors are :class:`schemas.errors.ConfigError` naming the file, the field
and the rule.
"""

from __future__ import annotations

import math
import tomllib
from collections import deque
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from schemas.errors import ConfigError
from schemas.ids import MACHINE_ID_PATTERN, MAX_ID_LENGTH, PART_ID_PATTERN
from schemas.kinematics import BearingFrequencies, BearingOrders, bearing_orders, mesh_frequency

Ident = Annotated[str, Field(pattern=MACHINE_ID_PATTERN, min_length=1, max_length=MAX_ID_LENGTH)]
PartId = Annotated[str, Field(pattern=PART_ID_PATTERN, min_length=1, max_length=MAX_ID_LENGTH)]

#: Names of the presets shipped in ``schemas/presets``.
PRESETS: tuple[str, ...] = (
    "paper-spur",
    "huddersfield-2stage",
    "cwru-de",
    "femto",
    "ims",
    "ims-test1",
)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class StageConfig(_Strict):
    """One gear mesh: the driver shaft turns the driven shaft."""

    id: PartId
    driver_shaft: PartId
    driven_shaft: PartId
    driver_teeth: int = Field(gt=0)
    driven_teeth: int = Field(gt=0)
    # Tooth geometry, read by the physics model only (the TVMS of the stage and its gear
    # bodies); defaults: the spur pair of the paper's simulation (Table 3), which a stage whose
    # gearing is not documented inherits as an assumption. Transverse values for a helical
    # pair (the model is transverse-plane).
    #: Module (mm). Default 3 mm (Table 3). Range 0.5-50 mm (ISO 54's series, fine pitch aside).
    module_mm: float = Field(default=3.0, ge=0.5, le=50.0)
    #: Pressure angle (deg). Default 20 deg (Table 3; the ISO 53 basic rack). Range 10-30 deg.
    pressure_angle_deg: float = Field(default=20.0, ge=10.0, le=30.0)
    #: Face width in contact (mm): the narrower of the two gears. Default 50 mm (Table 3:
    #: pinion 60 mm, gear 50 mm). At most 1000 mm.
    face_width_mm: float = Field(default=50.0, gt=0.0, le=1000.0)
    #: Helix angle (deg), 0 = spur; the hand is not modelled. Default 0 (Table 3's spur pair).
    #: Below 45 deg (single-helical gearing stays under about 35 deg).
    helix_angle_deg: float = Field(default=0.0, ge=0.0, lt=45.0)
    #: Tooth form: addendum and dedendum over the module. Defaults 1.0 and 1.25 (full-depth
    #: teeth, the ISO 53 basic rack and Table 3's); ranges 0.5-1.5 and 0.8-1.8, the dedendum
    #: above the addendum (the root clearance).
    addendum_coef: float = Field(default=1.0, ge=0.5, le=1.5)
    dedendum_coef: float = Field(default=1.25, ge=0.8, le=1.8)
    #: Gear bodies (kg, kg m^2), if known (a drawing, a CAD model). Default: solid discs
    #: scaled from Table 3's pinion, mass ~ (module x teeth)^2 x face width and polar inertia
    #: ~ (module x teeth)^4 x face width (an assumption). At most 1e5 kg and 1e5 kg m^2.
    driver_mass_kg: float | None = Field(default=None, gt=0.0, le=1.0e5)
    driven_mass_kg: float | None = Field(default=None, gt=0.0, le=1.0e5)
    driver_inertia_kg_m2: float | None = Field(default=None, gt=0.0, le=1.0e5)
    driven_inertia_kg_m2: float | None = Field(default=None, gt=0.0, le=1.0e5)
    #: Hub bore diameters (mm) of the fillet-foundation term, if known. Default: Table 3's
    #: 25 mm (pinion) and 40 mm (gear), at most 0.7 of each gear's root radius. Below the
    #: root diameter.
    driver_bore_mm: float | None = Field(default=None, gt=0.0)
    driven_bore_mm: float | None = Field(default=None, gt=0.0)
    #: Gear material: Young's modulus (GPa) and Poisson's ratio. Defaults 206 GPa and 0.3
    #: (steel, the paper's). Ranges 50-450 GPa (cast iron to carbide), 0.1-0.45.
    youngs_modulus_gpa: float = Field(default=206.0, ge=50.0, le=450.0)
    poisson: float = Field(default=0.3, ge=0.1, le=0.45)
    #: Layout in the physics model: the stage's line of action reflected in the vertical, as
    #: for a stage whose driver turns the other way with the shafts on one horizontal line.
    #: Default: every other stage of the chain from the reference shaft (in-line shafts, the
    #: loads of consecutive stages adding vertically on the shaft they share).
    mirror: bool | None = None

    @model_validator(mode="after")
    def _distinct_shafts(self) -> StageConfig:
        if self.driver_shaft == self.driven_shaft:
            raise ValueError("driver_shaft and driven_shaft must differ")
        if not self.dedendum_coef > self.addendum_coef:
            raise ValueError(
                f"dedendum_coef ({self.dedendum_coef}) must be above addendum_coef "
                f"({self.addendum_coef}): no root clearance"
            )
        for which, teeth, bore in (
            ("driver", self.driver_teeth, self.driver_bore_mm),
            ("driven", self.driven_teeth, self.driven_bore_mm),
        ):
            root_mm = self.module_mm * (teeth - 2.0 * self.dedendum_coef)
            if bore is not None and not bore < root_mm:
                raise ValueError(
                    f"{which}_bore_mm ({bore}) must be below the {which} gear's root diameter "
                    f"({root_mm:.1f} mm)"
                )
        return self

    @property
    def module_m(self) -> float:
        """Module (m)."""
        return self.module_mm / 1000.0

    @property
    def pressure_angle_rad(self) -> float:
        """Pressure angle (rad)."""
        return math.radians(self.pressure_angle_deg)

    @property
    def face_width_m(self) -> float:
        """Face width in contact (m)."""
        return self.face_width_mm / 1000.0

    @property
    def helix_angle_rad(self) -> float:
        """Helix angle (rad); 0 for a spur pair."""
        return math.radians(self.helix_angle_deg)


class BearingConfig(_Strict):
    """One rolling-element bearing, by geometry or by fault orders."""

    id: PartId
    shaft: PartId
    designation: str = ""
    n_balls: int | None = Field(default=None, gt=0)
    ball_diameter_mm: float | None = Field(default=None, gt=0)
    pitch_diameter_mm: float | None = Field(default=None, gt=0)
    contact_angle_deg: float = Field(default=0.0, ge=0, lt=90)
    bpfo_order: float | None = Field(default=None, gt=0)
    bpfi_order: float | None = Field(default=None, gt=0)
    bsf_order: float | None = Field(default=None, gt=0)
    ftf_order: float | None = Field(default=None, gt=0)
    carrier_stages: list[PartId] | None = None
    carrier_band_hz: tuple[float, float] | None = None
    segment_s: float | None = Field(default=None, gt=0)
    envelope_band_hz: tuple[float, float] | None = None
    #: Initial radial clearance (um), for simulation and documentation only.
    clearance_um: float | None = Field(default=None, ge=0)

    @model_validator(mode="after")
    def _geometry_or_orders(self) -> BearingConfig:
        geom = (self.n_balls, self.ball_diameter_mm, self.pitch_diameter_mm)
        has_geom = all(v is not None for v in geom)
        if any(v is not None for v in geom) and not has_geom:
            raise ValueError(
                "geometry needs all of n_balls, ball_diameter_mm and pitch_diameter_mm"
            )
        if has_geom and self.pitch_diameter_mm <= self.ball_diameter_mm:  # type: ignore[operator]
            raise ValueError(
                f"pitch_diameter_mm ({self.pitch_diameter_mm}) must exceed "
                f"ball_diameter_mm ({self.ball_diameter_mm})"
            )
        if not has_geom and self.bpfo_order is None:
            raise ValueError(
                "give the geometry (n_balls, ball_diameter_mm, pitch_diameter_mm) "
                "or at least bpfo_order"
            )
        for name in ("carrier_band_hz", "envelope_band_hz"):
            band = getattr(self, name)
            if band is not None and not (0 <= band[0] < band[1]):
                raise ValueError(f"{name} must be [low, high] with 0 <= low < high")
        if self.carrier_band_hz is not None and self.carrier_stages:
            raise ValueError("give carrier_stages or carrier_band_hz, not both")
        return self

    def orders(self) -> BearingOrders:
        """Fault orders (multiples of the shaft frequency); explicit orders win over geometry."""
        if self.n_balls is not None:
            geo = bearing_orders(
                self.n_balls,
                self.ball_diameter_mm * 1e-3,  # type: ignore[operator]
                self.pitch_diameter_mm * 1e-3,  # type: ignore[operator]
                math.radians(self.contact_angle_deg),
            )
        else:
            geo = BearingOrders(bpfo=math.nan, bpfi=math.nan, bsf=math.nan, ftf=math.nan)
        return BearingOrders(
            bpfo=self.bpfo_order if self.bpfo_order is not None else geo.bpfo,
            bpfi=self.bpfi_order if self.bpfi_order is not None else geo.bpfi,
            bsf=self.bsf_order if self.bsf_order is not None else geo.bsf,
            ftf=self.ftf_order if self.ftf_order is not None else geo.ftf,
        )


class SensorConfig(_Strict):
    """One accelerometer."""

    id: PartId
    sample_rate_hz: float = Field(gt=0, le=1.0e6)
    bearings: list[PartId] | None = None
    #: Column of this sensor in multi-channel recordings (0-based).
    channel: int = Field(default=0, ge=0)
    unit: str = "g"


class IndicatorConfig(_Strict):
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


class HealthConfig(_Strict):
    """The ``[health]`` section: baseline, health index, states and RUL priors (all optional).

    Defaults of the baseline, index and states were chosen on the six FEMTO/PRONOSTIA learning
    runs (README "Bearing health"); the life and degradation defaults are generic assumptions
    for a machine without runs to failure (stated beside each), to be replaced by learned or
    rated values.
    """

    #: Indicators fused into the health index.
    indicators: list[str] = Field(default_factory=lambda: ["rms", "peak"], min_length=1)
    #: Windows (without sensor fault) that make the baseline.
    baseline_windows: int = Field(default=100, ge=5, le=1_000_000)
    #: If given, the baseline also lasts at least this long (h of run time).
    baseline_h: float | None = Field(default=None, gt=0)
    #: Floor of a log indicator's robust scale (natural-log units).
    min_scale: float = Field(default=0.05, gt=0, le=5)
    #: Health-index levels of watch and alarm (robust-scale units).
    watch: float = Field(default=2.0, gt=0)
    alarm: float = Field(default=4.0, gt=0)
    #: Consecutive windows above a level before the state rises to it.
    confirm: int = Field(default=5, ge=1, le=10_000)
    #: Consecutive windows below hysteresis x the level before the state falls.
    clear: int = Field(default=30, ge=1, le=100_000)
    hysteresis: float = Field(default=0.7, gt=0, lt=1)
    #: Windows in the running median of the health index (1: none).
    smooth: int = Field(default=1, ge=1, le=1000)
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
    #: Failure criterion: the health index at end of life. Default 20: the median end-of-life
    #: level of the FEMTO learning runs (an assumption elsewhere; learn or configure it).
    failure_health_index: float = Field(default=20.0, gt=0)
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

    @field_validator("indicators")
    @classmethod
    def _known_indicators(cls, v: list[str]) -> list[str]:
        from schemas.records import INDICATOR_NAMES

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

    @model_validator(mode="after")
    def _levels(self) -> HealthConfig:
        if not self.watch < self.alarm:
            raise ValueError(f"watch ({self.watch}) must be below alarm ({self.alarm})")
        if not self.alarm < self.failure_health_index:
            raise ValueError(
                f"failure_health_index ({self.failure_health_index}) must be above alarm "
                f"({self.alarm})"
            )
        return self


class RetentionConfig(_Strict):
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


class SupportConfig(_Strict):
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


class PhysicsConfig(_Strict):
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


@dataclass(frozen=True)
class MachineFrequencies:
    """Every predicted line of a machine at one reference speed (Hz)."""

    reference_speed_rpm: float
    shafts_hz: dict[str, float]
    meshes_hz: dict[str, float]
    bearings: dict[str, BearingFrequencies]


class MachineConfig(_Strict):
    """A validated machine: gear train, bearings, sensors and indicator settings."""

    machine: Ident
    description: str = ""
    reference_speed_rpm: float = Field(gt=0, le=1.0e5)
    reference_shaft: PartId
    #: Number of columns in this machine's recordings, when every recording has the same
    #: layout (checked by ``clearmon analyze``); None: recordings vary.
    channels: int | None = Field(default=None, gt=0)
    stages: list[StageConfig] = Field(default_factory=list)
    bearings: list[BearingConfig] = Field(min_length=1)
    sensors: list[SensorConfig] = Field(min_length=1)
    indicator: IndicatorConfig = Field(default_factory=IndicatorConfig)
    health: HealthConfig = Field(default_factory=HealthConfig)
    retention: RetentionConfig = Field(default_factory=RetentionConfig)
    physics: PhysicsConfig = Field(default_factory=PhysicsConfig)

    @field_validator("stages", "bearings", "sensors")
    @classmethod
    def _unique_ids(cls, items: list[Any]) -> list[Any]:
        seen: set[str] = set()
        for item in items:
            if item.id in seen:
                raise ValueError(f"duplicate id {item.id!r}")
            seen.add(item.id)
        return items

    @model_validator(mode="after")
    def _check_references_and_limits(self) -> MachineConfig:
        ratios = _speed_ratios(self.reference_shaft, self.stages)
        stage_ids = {s.id for s in self.stages}
        bearing_ids = {b.id for b in self.bearings}
        for b in self.bearings:
            if b.shaft not in ratios:
                raise ValueError(
                    f"bearing {b.id}: unknown shaft {b.shaft!r} (known: {sorted(ratios)})"
                )
            for st in b.carrier_stages or []:
                if st not in stage_ids:
                    raise ValueError(f"bearing {b.id}: unknown carrier stage {st!r}")
            if not self.carrier_frequencies_hz(b.id) and b.carrier_band_hz is None:
                raise ValueError(
                    f"bearing {b.id}: no carrier: give carrier_stages (or a stage on its "
                    "shaft) or carrier_band_hz"
                )
        for bid in self.physics.supports:
            if bid not in bearing_ids:
                raise ValueError(
                    f"physics.supports: unknown bearing {bid!r} (known: {sorted(bearing_ids)})"
                )
        for s in self.sensors:
            for bid in s.bearings or []:
                if bid not in bearing_ids:
                    raise ValueError(f"sensor {s.id}: unknown bearing {bid!r}")
            if self.channels is not None and s.channel >= self.channels:
                raise ValueError(
                    f"sensor {s.id}: channel {s.channel} must be less than channels "
                    f"({self.channels}, the number of columns in the recordings)"
                )
        ind = self.indicator
        if ind.hop_s > ind.window_s:
            raise ValueError(
                f"indicator.hop_s ({ind.hop_s}) must not exceed window_s ({ind.window_s}): "
                "samples would be skipped"
            )
        if ind.min_segment_s > ind.max_segment_s:
            raise ValueError("indicator.min_segment_s must not exceed max_segment_s")
        for seg, where in [(ind.segment_s, "indicator.segment_s")] + [
            (b.segment_s, f"bearing {b.id}: segment_s") for b in self.bearings
        ]:
            if seg is not None and seg > ind.window_s:
                raise ValueError(
                    f"{where} ({seg}) must not exceed indicator.window_s ({ind.window_s}): "
                    "windows shorter than segments"
                )
        freqs = self.frequencies()
        for s in self.sensors:
            nyq = s.sample_rate_hz / 2.0
            for bid in self.sensor_bearings(s.id):
                b = self.bearing(bid)
                top = self._highest_line_hz(b, freqs)
                if top >= nyq:
                    raise ValueError(
                        f"sensor {s.id}: bearing {bid}: predicted frequency {top:.1f} Hz "
                        f"is above the Nyquist frequency {nyq:.1f} Hz"
                    )
        return self

    # ---- derived quantities -------------------------------------------------------------
    def bearing(self, bearing_id: str) -> BearingConfig:
        """The bearing with id ``bearing_id`` (KeyError if unknown)."""
        for b in self.bearings:
            if b.id == bearing_id:
                return b
        raise KeyError(bearing_id)

    def sensor(self, sensor_id: str) -> SensorConfig:
        """The sensor with id ``sensor_id`` (KeyError if unknown)."""
        for s in self.sensors:
            if s.id == sensor_id:
                return s
        raise KeyError(sensor_id)

    def sensor_bearings(self, sensor_id: str) -> list[str]:
        """Ids of the bearings a sensor watches (default: all)."""
        s = self.sensor(sensor_id)
        return list(s.bearings) if s.bearings is not None else [b.id for b in self.bearings]

    def shaft_ratios(self) -> dict[str, float]:
        """Speed of every shaft relative to the reference shaft (dimensionless)."""
        return _speed_ratios(self.reference_shaft, self.stages)

    def carrier_stage_ids(self, bearing_id: str) -> list[str]:
        """Stages whose mesh harmonics carry the bearing's sidebands.

        Default: the stages with the bearing's shaft as driver or driven shaft.
        """
        b = self.bearing(bearing_id)
        if b.carrier_band_hz is not None:
            return []
        if b.carrier_stages is not None:
            return list(b.carrier_stages)
        return [s.id for s in self.stages if b.shaft in (s.driver_shaft, s.driven_shaft)]

    def carrier_frequencies_hz(
        self, bearing_id: str, speed_rpm: float | None = None
    ) -> list[float]:
        """Fundamental mesh frequencies of the bearing's carrier stages (Hz), deduplicated."""
        meshes = self.frequencies(speed_rpm).meshes_hz
        out: list[float] = []
        for sid in self.carrier_stage_ids(bearing_id):
            f = meshes[sid]
            if all(abs(f - g) > 1e-6 * f for g in out):
                out.append(f)
        return out

    def frequencies(self, speed_rpm: float | None = None) -> MachineFrequencies:
        """Every shaft, mesh and bearing frequency at reference speed ``speed_rpm`` (rpm).

        Parameters
        ----------
        speed_rpm : float, optional
            Speed of the reference shaft (default: ``reference_speed_rpm``).
        """
        rpm = self.reference_speed_rpm if speed_rpm is None else float(speed_rpm)
        f_ref = rpm / 60.0
        shafts = {name: f_ref * r for name, r in self.shaft_ratios().items()}
        meshes = {s.id: mesh_frequency(shafts[s.driver_shaft], s.driver_teeth) for s in self.stages}
        bearings = {b.id: b.orders().at(shafts[b.shaft]) for b in self.bearings}
        return MachineFrequencies(rpm, shafts, meshes, bearings)

    def _highest_line_hz(self, b: BearingConfig, freqs: MachineFrequencies) -> float:
        ind = self.indicator
        fx = ind.fault_harmonics * freqs.bearings[b.id].bpfo_hz
        if b.carrier_band_hz is not None:
            return b.carrier_band_hz[1] + fx
        carriers = self.carrier_frequencies_hz(b.id)
        return ind.carrier_harmonics * max(carriers) + fx


def _speed_ratios(reference: str, stages: list[StageConfig]) -> dict[str, float]:
    """Walk the gear train from the reference shaft; reject cycles and conflicting paths."""
    adj: dict[str, list[tuple[str, float, str]]] = {reference: []}
    for s in stages:
        r = s.driver_teeth / s.driven_teeth
        adj.setdefault(s.driver_shaft, []).append((s.driven_shaft, r, s.id))
        adj.setdefault(s.driven_shaft, []).append((s.driver_shaft, 1.0 / r, s.id))
    ratios = {reference: 1.0}
    via: dict[str, str | None] = {reference: None}
    queue = deque([reference])
    used: set[str] = set()
    while queue:
        shaft = queue.popleft()
        for other, r, sid in adj[shaft]:
            if sid in used:
                continue
            used.add(sid)
            value = ratios[shaft] * r
            if other in ratios:
                if abs(ratios[other] - value) > 1e-9 * value:
                    raise ValueError(
                        f"stage {sid}: conflicting speed paths to shaft {other!r} "
                        f"({ratios[other]:.6g} vs {value:.6g} x reference)"
                    )
                raise ValueError(f"stage {sid}: the gear train has a cycle through {other!r}")
            ratios[other] = value
            via[other] = sid
            queue.append(other)
    unreachable = sorted(set(adj) - set(ratios))
    if unreachable:
        raise ValueError(f"shafts {unreachable} are not connected to reference_shaft {reference!r}")
    return ratios


# ---- loading --------------------------------------------------------------------------------
def _format_loc(loc: tuple[Any, ...], data: dict[str, Any]) -> str:
    parts: list[str] = []
    node: Any = data
    for item in loc:
        if isinstance(item, int) and isinstance(node, list) and item < len(node):
            node = node[item]
            ident = node.get("id") if isinstance(node, dict) else None
            parts[-1] = f"{parts[-1]}[{item}]" + (f"({ident})" if ident else "")
        else:
            parts.append(str(item))
            node = node.get(item) if isinstance(node, dict) else None
    return ".".join(parts) or "(top level)"


def machine_from_dict(data: dict[str, Any], source: str = "<dict>") -> MachineConfig:
    """Validate a machine description already parsed from TOML.

    Raises
    ------
    ConfigError
        Naming ``source``, each offending field and the rule it breaks.
    """
    try:
        return MachineConfig.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            loc = _format_loc(tuple(err["loc"]), data)
            msg = err["msg"].removeprefix("Value error, ")
            problems.append((loc, msg))
        raise ConfigError(source, problems) from None


def load_machine(name_or_path: str | Path) -> MachineConfig:
    """Load a machine by preset name (``paper-spur``...) or from a TOML file.

    Raises
    ------
    ConfigError
        If the file is missing, is not TOML, or breaks a rule.
    """
    text: str
    source = str(name_or_path)
    if str(name_or_path) in PRESETS:
        text = resources.files("schemas.presets").joinpath(f"{name_or_path}.toml").read_text()
        source = f"preset {name_or_path}"
    else:
        path = Path(name_or_path)
        if not path.is_file():
            raise ConfigError(
                source,
                [("(file)", f"no such file, and not a preset (presets: {', '.join(PRESETS)})")],
            )
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(source, [("(file)", f"cannot read: {exc}")]) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, [("(file)", f"not valid TOML: {exc}")]) from None
    return machine_from_dict(data, source)


def machine_to_toml(cfg: MachineConfig) -> str:
    """Serialise a machine back to TOML (for MCAP metadata and audit)."""
    data = cfg.model_dump(mode="json", exclude_none=True)
    lines: list[str] = []

    def scalar(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int | float):
            return repr(v)
        if isinstance(v, list | tuple):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        if isinstance(v, dict):  # an inline table, keys quoted (part ids may hold dots)
            return "{" + ", ".join(f"{scalar(str(k))} = {scalar(x)}" for k, x in v.items()) + "}"
        return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'

    sections = ("indicator", "health", "retention", "physics")
    tables = {k: v for k, v in data.items() if isinstance(v, dict | list) and k not in sections}
    for k, v in data.items():
        if k not in tables and k not in sections:
            lines.append(f"{k} = {scalar(v)}")
    for key in ("stages", "bearings", "sensors"):
        for item in data.get(key, []):
            lines.append(f"\n[[{key}]]")
            lines.extend(f"{k} = {scalar(v)}" for k, v in item.items())
    for sec in sections:
        lines.append(f"\n[{sec}]")
        lines.extend(f"{k} = {scalar(v)}" for k, v in data[sec].items())
    return "\n".join(lines) + "\n"
