"""A machine's configuration as physics models: one stage seen from one bearing (the 14-DOF
model, :func:`stage_model`) or the coupled model of the whole gear train (:func:`train_model`,
:mod:`simulator.physics.geartrain`).

Tooth geometry comes from each stage's configuration, gear bodies are scaled from
paper-spur's pinion as solid discs (:data:`PINION_REF`), bearings carry their own geometry
(ball mass from :data:`STEEL_DENSITY_KG_M3`) and supports merge Table 2 with the machine's
``[physics.support]`` and ``[physics.supports.<id>]`` (:func:`support_params`).
:mod:`simulator.machine_signature` fits clearance signatures on these models;
``clearmon physics`` (:mod:`simulator.physics_run`) runs them.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from schemas.machine import MachineConfig
    from schemas.machine_parts import StageConfig
    from simulator.physics import BearingParams, GearboxParams, GearParams, SupportParams
    from simulator.physics.geartrain import TrainParams

#: Density of bearing steel (kg/m^3), for the ball mass of a bearing given by geometry.
STEEL_DENSITY_KG_M3 = 7850.0
#: Solid-disc scaling of the paper-spur gear bodies to a stage's teeth, module and face width
#: (an assumption: the paper gives no other gear's bodies): mass ~ (m Z)^2 b, polar inertia
#: ~ (m Z)^4 b, from the 25-tooth pinion (1.56 kg, 1.37e-3 kg m^2) of module 3 mm on the
#: 50 mm common face width: ``(Z, mass_kg, inertia_kg_m2, module_m, face_width_m)``.
PINION_REF = (25, 1.56, 1.37e-3, 3.0e-3, 50.0e-3)


def stage_model(
    machine: MachineConfig, bearing_id: str, stage_id: str
) -> tuple[GearboxParams, float, int]:
    """The 14-DOF model reduced to one stage of a machine, seen from one bearing.

    The stage's tooth geometry from its configuration (teeth, ``module_mm``,
    ``pressure_angle_deg``, ``face_width_mm``, ``helix_angle_deg``; paper-spur's tooth form),
    gear bodies scaled from paper-spur's pinion as solid discs (:data:`PINION_REF`), the
    bearing's own geometry on both shafts (ball mass from :data:`STEEL_DENSITY_KG_M3`; Hertz
    constant and contact damping derived), the stage's driver speed at the machine's reference
    speed and the bearing's supports (:func:`support_params`: Table 2 unless
    ``[physics.support]`` or ``[physics.supports.<id>]`` say otherwise). The load is the
    machine's ``[physics] load_torque_nm`` on the stage's driven gear (pass it as ``torque_nm`` to
    :func:`~simulator.physics.simulate`).

    Returns
    -------
    params : GearboxParams
    speed_rpm : float
        Driver (model shaft I) speed (rpm).
    column : int
        0 if the bearing sits on the stage's driver shaft (model shaft I), 1 if on the driven.
    """
    from simulator.physics import GearboxParams

    st = next(s for s in machine.stages if s.id == stage_id)
    b = machine.bearing(bearing_id)
    if b.shaft not in (st.driver_shaft, st.driven_shaft):
        raise ValueError(f"bearing {bearing_id} is not on a shaft of stage {stage_id}")
    base = GearboxParams()
    bearing = _bearing_params(machine, bearing_id, base.bearing)
    gears = _stage_gears(st, base.gears)
    rpm = machine.frequencies().shafts_hz[st.driver_shaft] * 60.0
    col = 0 if b.shaft == st.driver_shaft else 1
    return (
        replace(base, bearing=bearing, gears=gears, support=support_params(machine, bearing_id)),
        rpm,
        col,
    )


def _stage_gears(st: StageConfig, base_gears: GearParams) -> GearParams:
    """GearParams of a stage from its configuration (see :func:`stage_model`).

    Teeth, module, pressure angle, face width (both gears: the width in contact), helix
    angle, tooth form and material from the stage; bodies and hub bores as
    the stage gives them, else bodies scaled from :data:`PINION_REF` as solid discs and
    ``base_gears``' bores (at most 0.7 of the root radius).
    """
    z0, m0, j0, mod0, b0 = PINION_REF
    g = base_gears
    zp, zg = st.driver_teeth, st.driven_teeth
    mod, b = st.module_m, st.face_width_m
    # disc scaling beyond the tooth number; exactly 1.0 at paper-spur's module and width
    s_mass = (mod / mod0) ** 2 * (b / b0)
    s_inertia = (mod / mod0) ** 4 * (b / b0)

    def root(z: int) -> float:
        return 0.5 * mod * z - st.dedendum_coef * mod

    def given(v: float | None, default: float) -> float:
        return default if v is None else v

    def bore(v_mm: float | None, default_m: float, z: int) -> float:
        return min(default_m, 0.7 * root(z)) if v_mm is None else 0.5 * v_mm * 1e-3

    return replace(
        g,
        module_m=mod,
        pressure_angle_rad=st.pressure_angle_rad,
        width_pinion_m=b,
        width_gear_m=b,
        helix_angle_rad=st.helix_angle_rad,
        teeth_pinion=zp,
        teeth_gear=zg,
        youngs_modulus_pa=st.youngs_modulus_gpa * 1e9,
        poisson=st.poisson,
        addendum_coef=st.addendum_coef,
        dedendum_coef=st.dedendum_coef,
        mass_pinion_kg=given(st.driver_mass_kg, m0 * (zp / z0) ** 2 * s_mass),
        mass_gear_kg=given(st.driven_mass_kg, m0 * (zg / z0) ** 2 * s_mass),
        inertia_pinion_kg_m2=given(st.driver_inertia_kg_m2, j0 * (zp / z0) ** 4 * s_inertia),
        inertia_gear_kg_m2=given(st.driven_inertia_kg_m2, j0 * (zg / z0) ** 4 * s_inertia),
        bore_radius_pinion_m=bore(st.driver_bore_mm, g.bore_radius_pinion_m, zp),
        bore_radius_gear_m=bore(st.driven_bore_mm, g.bore_radius_gear_m, zg),
    )


#: Damping ratio of a support whose mass or stiffness is configured without its damping: the
#: 10 % of critical that Table 2's dampings are (3949.68 = 2 x 0.10 x sqrt(1.30 x 3.0e8)).
SUPPORT_DAMPING_RATIO = 0.10


def support_params(machine: MachineConfig, bearing_id: str) -> SupportParams:
    """The physics supports of a bearing: Table 2, then ``[physics.support]``, then
    ``[physics.supports.<bearing id>]``; an absent damping is Table 2's where its mass and
    stiffness are, else :data:`SUPPORT_DAMPING_RATIO` of critical."""
    from simulator.physics import SupportParams

    base = SupportParams()
    merged: dict[str, float] = {}
    for cfg in (machine.physics.support, machine.physics.supports.get(bearing_id)):
        if cfg is not None:
            merged.update({k: v for k, v in cfg.model_dump().items() if v is not None})
    vals = {k: merged.get(k, getattr(base, k)) for k in base.__dataclass_fields__}
    for part in ("shaft", "housing"):
        damping = f"{part}_damping_n_s_m"
        m, k = f"{part}_mass_kg", f"{part}_stiffness_n_m"
        if damping not in merged and (vals[m], vals[k]) != (getattr(base, m), getattr(base, k)):
            vals[damping] = 2.0 * SUPPORT_DAMPING_RATIO * math.sqrt(vals[m] * vals[k])
    return SupportParams(**vals)


def _bearing_params(machine: MachineConfig, bearing_id: str, base: BearingParams) -> BearingParams:
    b = machine.bearing(bearing_id)
    if b.n_balls is None or b.ball_diameter_mm is None or b.pitch_diameter_mm is None:
        raise ValueError(f"bearing {bearing_id} needs n_balls, ball and pitch diameter")
    d = b.ball_diameter_mm * 1e-3
    return replace(
        base,
        n_balls=b.n_balls,
        ball_diameter_m=d,
        pitch_diameter_m=b.pitch_diameter_mm * 1e-3,
        ball_mass_kg=STEEL_DENSITY_KG_M3 * math.pi * d**3 / 6.0,
    )


def train_model(machine: MachineConfig) -> tuple[TrainParams, float, list[str], list[str]]:
    """The coupled lumped model of a whole geared machine (:mod:`simulator.physics.geartrain`).

    The stages must form a chain from the reference shaft. Each stage as in
    :func:`stage_model` (its configured teeth, module, pressure angle, face width and helix
    angle; disc-scaled bodies; paper-spur's tooth form), the shafts on one horizontal line
    (every other stage mirrored, so the loads of the two stages on an intermediate shaft add
    vertically); each configured bearing with its own geometry on its shaft and its supports
    (:func:`support_params`); shafts without a configured bearing on a linear support. The
    load is the machine's ``[physics] load_torque_nm`` (pass it as ``torque_nm`` to
    :func:`~simulator.physics.geartrain.simulate_train`).

    Returns
    -------
    params : TrainParams
    speed_rpm : float
        Reference (input) shaft speed (rpm).
    shafts : list of str
        Shaft ids in model order (0 = the reference shaft).
    bearings : list of str
        Bearing ids in model order (the columns of the result).

    Raises
    ------
    ValueError
        If the stages are not a chain from the reference shaft, or a bearing lacks geometry.
    """
    from simulator.physics import GearboxParams
    from simulator.physics.geartrain import TrainBearing, TrainParams, TrainStage

    base = GearboxParams()
    shafts = [machine.reference_shaft]
    stages = []
    remaining = list(machine.stages)
    while remaining:
        nxt = [st for st in remaining if st.driver_shaft == shafts[-1]]
        if len(nxt) != 1:
            raise ValueError(f"machine {machine.machine}: stages are not a chain from {shafts[0]}")
        st = nxt[0]
        remaining.remove(st)
        shafts.append(st.driven_shaft)
        k = len(shafts) - 2
        # by default the shafts on one horizontal line: each next stage's driver turns the
        # other way; a stage's `mirror` key says otherwise
        mirror = k % 2 == 1 if st.mirror is None else st.mirror
        stages.append(TrainStage(k, k + 1, _stage_gears(st, base.gears), mirror))
    idx = {s: i for i, s in enumerate(shafts)}
    bearings = [b for b in machine.bearings if b.shaft in idx]
    tb = tuple(
        TrainBearing(
            idx[b.shaft],
            _bearing_params(machine, b.id, base.bearing),
            support_params(machine, b.id),
        )
        for b in bearings
    )
    tp = TrainParams(n_shafts=len(shafts), stages=tuple(stages), bearings=tb)
    return tp, machine.reference_speed_rpm, shafts, [b.id for b in bearings]
