"""Parameters of the gear-shaft-bearing-housing model, in SI units.

Every value of the paper's Tables 1-4 is a default here; values the paper does not give are
derived (see each field's comment and :mod:`simulator.physics.bearing_contact`,
:mod:`simulator.physics.mesh_stiffness`). All dataclasses are frozen: override with
:func:`dataclasses.replace`, also for nested fields::

    p = GearboxParams()
    p2 = dataclasses.replace(p, support=dataclasses.replace(p.support, housing_mass_kg=0.8))

References
----------
Paper Sec. 2.2, Tables 1-4; ``NOTES.md`` errata (pitch diameter, damping ratio, K_sh).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

#: Young's modulus of bearing and gear steel (Pa). The paper gives only Poisson's ratio.
STEEL_YOUNGS_MODULUS_PA = 2.06e11
#: Poisson's ratio of steel (Table 3).
STEEL_POISSON = 0.3


@dataclass(frozen=True)
class BearingParams:
    """Deep-groove ball bearing 6205 (Table 1), one per shaft end.

    Parameters
    ----------
    n_balls : int
        Number of balls ``N_b`` (Table 1: 9).
    ball_diameter_m : float
        Ball diameter ``d_b`` (m), 7.90 mm.
    pitch_diameter_m : float
        Pitch diameter (m). **38.5 mm**, not Table 1's 46.96 mm: 38.5 mm (the mean of bore 25 and
        OD 52 mm) reproduces Table 6 exactly (BPFO 89.42 Hz at 1500 rpm) and Table 1's race
        diameters (30.60 = 38.5 - 7.9, 46.40 = 38.5 + 7.9 mm). See ``NOTES.md``.
    contact_angle_rad : float
        Contact angle (rad), 0 for a radially loaded deep-groove bearing.
    inner_groove_ratio, outer_groove_ratio : float
        Groove curvature radius over ball diameter (usual 0.52 inner, 0.53 outer); the paper does
        not give them. They set the Hertz curvature sums of Eq. (18).
    ball_mass_kg : float
        Ball mass ``m_b`` (kg), Table 2's 2.95 g (a 7.9 mm steel ball weighs about 2.0 g; the
        paper value is kept, it only enters the contact damping of Eq. (19)).
    youngs_modulus_pa, poisson : float
        Elastic constants of the rings and balls.
    hertz_stiffness_n_m15 : float or None
        Ball-race load-deflection constant ``K_sh`` (N/m^1.5) of Eq. (15). ``None`` derives it
        from Eqs. (17)-(18) (~8.7e9 N/m^1.5 for these defaults).
    contact_damping_ratio : float
        Damping ratio ``zeta`` of Eq. (19): 0.10, the ratio Table 2's ``C_s``, ``C_h`` imply.
    linearisation_deflection_m : float
        Deflection (m) at which the Hertz law is linearised to give the stiffness used in Eq. (19)
        (Eq. (19) as printed multiplies a mass by an N/m^1.5 constant, which is not a damping).
        5 um: a typical loaded-ball deflection at the 400 N per bearing of the default load.
    contact_damping_n_s_m : float or None
        Per-ball contact damping ``C_sh`` (N s/m). ``None`` derives
        ``2 zeta sqrt(m_b * 1.5 K_sh sqrt(delta_lin))``.
    """

    n_balls: int = 9
    ball_diameter_m: float = 7.90e-3
    pitch_diameter_m: float = 38.5e-3
    contact_angle_rad: float = 0.0
    inner_groove_ratio: float = 0.52
    outer_groove_ratio: float = 0.53
    ball_mass_kg: float = 2.95e-3
    youngs_modulus_pa: float = STEEL_YOUNGS_MODULUS_PA
    poisson: float = STEEL_POISSON
    hertz_stiffness_n_m15: float | None = None
    contact_damping_ratio: float = 0.10
    linearisation_deflection_m: float = 5.0e-6
    contact_damping_n_s_m: float | None = None


@dataclass(frozen=True)
class SupportParams:
    """Shaft and housing masses, stiffnesses and dampings at one bearing (Table 2).

    Parameters
    ----------
    shaft_mass_kg : float
        Shaft mass at a bearing ``m_s`` (kg), 1.30.
    housing_mass_kg : float
        Housing mass at a bearing ``m_h`` (kg), 0.50.
    shaft_stiffness_n_m : float
        Stiffness ``K_s`` (N/m) tying each bearing's shaft node to its gear body, 3.0e8.
    housing_stiffness_n_m : float
        Housing-to-ground stiffness ``K_h`` (N/m), 5.0e8.
    shaft_damping_n_s_m : float
        ``C_s`` (N s/m), 3949.68 = 2 x 0.10 x sqrt(m_s K_s).
    housing_damping_n_s_m : float
        ``C_h`` (N s/m), 3162.28 = 2 x 0.10 x sqrt(m_h K_h).
    """

    shaft_mass_kg: float = 1.30
    housing_mass_kg: float = 0.50
    shaft_stiffness_n_m: float = 3.0e8
    housing_stiffness_n_m: float = 5.0e8
    shaft_damping_n_s_m: float = 3949.68
    housing_damping_n_s_m: float = 3162.28


@dataclass(frozen=True)
class GearParams:
    """Spur gear pair (Table 3); shaft I carries the pinion (driver), shaft II the gear.

    Parameters
    ----------
    module_m : float
        Module (m), 3 mm.
    teeth_pinion, teeth_gear : int
        Tooth numbers, 25 and 53.
    pressure_angle_rad : float
        Pressure angle (rad), 20 deg.
    width_pinion_m, width_gear_m : float
        Face widths (m), 60 and 50 mm. The mesh stiffness uses the common contact width
        ``min`` of the two (50 mm) for every term of Eq. (26).
    inertia_pinion_kg_m2, inertia_gear_kg_m2 : float
        Polar moments of inertia (kg m^2), 1.37e-3 and 2.31e-2.
    mass_pinion_kg, mass_gear_kg : float
        Gear body masses (kg), 1.56 and 5.85.
    youngs_modulus_pa, poisson : float
        Elastic constants (Pa, -).
    addendum_coef, dedendum_coef : float
        Addendum and dedendum over the module (standard full-depth teeth: 1.0, 1.25).
    bore_radius_pinion_m, bore_radius_gear_m : float
        Hub bore radii (m) used by the fillet-foundation formula of Sainsot et al. (2004);
        not given by the paper: 12.5 mm (the 25 mm bearing seat of shaft I) and 20 mm.
    engagement_ramp_m : float
        Length of path of contact (m) over which a tooth pair's stiffness ramps in and out:
        the width of the Hertzian contact band, 2 b ~ 80 um for the default 800 N (a step would
        be a discontinuous right-hand side for the integrator).
    mesh_damping_ratio : float
        Damping ratio of the mesh, 0.10 (the ratio used throughout Table 2; the paper gives no
        mesh damping). ``C_m = 2 zeta sqrt(mean(K_m) m_e)`` with the equivalent torsional mass
        ``m_e = J_p J_g / (J_p r_bg^2 + J_g r_bp^2)``.
    mesh_damping_n_s_m : float or None
        Explicit ``C_m`` (N s/m) of Eq. (20); ``None`` derives it as above.
    helix_angle_rad : float
        Helix angle ``beta`` (rad), 0 for the paper's spur pair. A helical pair's TVMS is the
        mean of ``helix_slices`` spur slices of the face, each shifted along the path of
        contact by ``z tan(beta_b)`` at its face position ``z``
        (:func:`~simulator.physics.mesh_stiffness.helical_stiffness`). The module, pressure
        angle and tooth form are read as transverse values (a transverse-plane model); the
        axial mesh force is not modelled.
    helix_slices : int
        Number of face slices of a helical pair (20).
    """

    module_m: float = 3.0e-3
    teeth_pinion: int = 25
    teeth_gear: int = 53
    pressure_angle_rad: float = math.radians(20.0)
    width_pinion_m: float = 60.0e-3
    width_gear_m: float = 50.0e-3
    inertia_pinion_kg_m2: float = 1.37e-3
    inertia_gear_kg_m2: float = 2.31e-2
    mass_pinion_kg: float = 1.56
    mass_gear_kg: float = 5.85
    youngs_modulus_pa: float = STEEL_YOUNGS_MODULUS_PA
    poisson: float = STEEL_POISSON
    addendum_coef: float = 1.0
    dedendum_coef: float = 1.25
    bore_radius_pinion_m: float = 12.5e-3
    bore_radius_gear_m: float = 20.0e-3
    engagement_ramp_m: float = 80e-6
    mesh_damping_ratio: float = 0.10
    mesh_damping_n_s_m: float | None = None
    helix_angle_rad: float = 0.0
    helix_slices: int = 20

    @property
    def base_radius_pinion_m(self) -> float:
        """Base-circle radius of the pinion ``r_bp`` (m)."""
        return 0.5 * self.module_m * self.teeth_pinion * math.cos(self.pressure_angle_rad)

    @property
    def base_radius_gear_m(self) -> float:
        """Base-circle radius of the gear ``r_bg`` (m)."""
        return 0.5 * self.module_m * self.teeth_gear * math.cos(self.pressure_angle_rad)

    @property
    def contact_width_m(self) -> float:
        """Common face width in contact (m)."""
        return min(self.width_pinion_m, self.width_gear_m)


@dataclass(frozen=True)
class SpallParams:
    """Tooth spall geometry (Table 4), on one pinion tooth; its width is a run input.

    Parameters
    ----------
    length_m : float
        Extent along the tooth profile (m), 2 mm.
    depth_m : float
        Depth (m), 1 mm.
    distance_to_tip_m : float
        Distance from the tooth tip to the spall edge along the profile (m), 1.8 mm.
    tooth_index : int
        Which pinion tooth is spalled (0 = the tooth entering mesh at t = 0).
    edge_ramp_m : float
        Width of the Hertzian contact band along the path of contact (m): the loaded width
        changes linearly while the band crosses a pit edge. 80 um ~ 2 b, the band width of an
        800 N line contact of these teeth (b = sqrt(4 F R' / (pi b_face E*)) ~ 39 um).
    model : str
        ``"contact_width"`` (default): the loaded width ``b - w_s`` enters every term of
        Eq. (26) while the contact is in the pit (Chaari et al. 2008); ``"pit"``: only the
        Hertzian width drops and the pitted sections lose material (see
        :mod:`simulator.physics.mesh_stiffness`).
    """

    length_m: float = 2.0e-3
    depth_m: float = 1.0e-3
    distance_to_tip_m: float = 1.8e-3
    tooth_index: int = 0
    edge_ramp_m: float = 80e-6
    model: str = "contact_width"


@dataclass(frozen=True)
class IntegrationParams:
    """Time integration settings.

    Parameters
    ----------
    steps_per_sample : int
        RK4 steps per output sample (4 at 20480 Hz: dt = 12.2 us).
    settle_s : float
        Simulated time (s) discarded before the first output sample, after starting from
        static equilibrium (0.25 s; from that start no transient was measurable: the RMS and
        envelope BPFO of consecutive 4 s records agree within 1 % and 5 %).
    mesh_table_points : int
        Points per mesh period of the tabulated mesh stiffness.
    """

    steps_per_sample: int = 4
    settle_s: float = 0.25
    mesh_table_points: int = 512


@dataclass(frozen=True)
class GearboxParams:
    """Everything the 14-DOF model needs, with the paper-spur defaults.

    Parameters
    ----------
    bearing : BearingParams
        The four (identical) bearings.
    support : SupportParams
        Shaft and housing lumped masses at each bearing.
    gears : GearParams
        The gear pair.
    spall : SpallParams
        Tooth spall geometry (its width is chosen per run).
    integration : IntegrationParams
        Step size and transient handling.
    clearance_form : str
        ``"uniform"`` (default): every ball's deflection is reduced by ``c/2``, the usual form
        (Harris). ``"cosine"``: the ``c/2 (1 - cos phi_i)`` term of Eq. (15) as printed.
    """

    bearing: BearingParams = field(default_factory=BearingParams)
    support: SupportParams = field(default_factory=SupportParams)
    gears: GearParams = field(default_factory=GearParams)
    spall: SpallParams = field(default_factory=SpallParams)
    integration: IntegrationParams = field(default_factory=IntegrationParams)
    clearance_form: str = "uniform"
