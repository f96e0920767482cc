"""The parts of a machine configuration: gear stages, bearings and sensors (TOML, pydantic).

Lengths in mm and speeds in rpm as the file gives them; the models expose SI values (m, rad)
through properties. :class:`schemas.machine.MachineConfig` assembles them and checks the rules
that span parts (shafts, references, speed paths).
"""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, model_validator

from schemas.ids import MACHINE_ID_PATTERN, MAX_ID_LENGTH, PART_ID_PATTERN
from schemas.kinematics import BearingOrders, bearing_orders

__all__ = ["BearingConfig", "Ident", "PartId", "SensorConfig", "StageConfig", "StrictModel"]

Ident = Annotated[str, Field(pattern=MACHINE_ID_PATTERN, min_length=1, max_length=MAX_ID_LENGTH)]
PartId = Annotated[str, Field(pattern=PART_ID_PATTERN, min_length=1, max_length=MAX_ID_LENGTH)]


class StrictModel(BaseModel):
    """A configuration section: unknown keys are errors, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class StageConfig(StrictModel):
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


class BearingConfig(StrictModel):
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
        n, d, dp = self.n_balls, self.ball_diameter_mm, self.pitch_diameter_mm
        has_geom = n is not None and d is not None and dp is not None
        if (n is not None or d is not None or dp is not None) and not has_geom:
            raise ValueError(
                "geometry needs all of n_balls, ball_diameter_mm and pitch_diameter_mm"
            )
        if d is not None and dp is not None and dp <= d:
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
        n, d, dp = self.n_balls, self.ball_diameter_mm, self.pitch_diameter_mm
        if n is not None and d is not None and dp is not None:
            geo = bearing_orders(n, d * 1e-3, dp * 1e-3, math.radians(self.contact_angle_deg))
        else:
            geo = BearingOrders(bpfo=math.nan, bpfi=math.nan, bsf=math.nan, ftf=math.nan)
        return BearingOrders(
            bpfo=self.bpfo_order if self.bpfo_order is not None else geo.bpfo,
            bpfi=self.bpfi_order if self.bpfi_order is not None else geo.bpfi,
            bsf=self.bsf_order if self.bsf_order is not None else geo.bsf,
            ftf=self.ftf_order if self.ftf_order is not None else geo.ftf,
        )


class SensorConfig(StrictModel):
    """One accelerometer."""

    id: PartId
    sample_rate_hz: float = Field(gt=0, le=1.0e6)
    bearings: list[PartId] | None = None
    #: Column of this sensor in multi-channel recordings (0-based).
    channel: int = Field(default=0, ge=0)
    unit: str = "g"
