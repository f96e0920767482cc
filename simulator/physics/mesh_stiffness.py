"""Time-varying mesh stiffness (TVMS) of the spur pair by the potential-energy method.

Each tooth is a non-uniform cantilever on the gear body. For a contact point on the involute
the compliances of bending, shear and axial compression are integrated over the tooth sections
from the root circle to the contact point; the Hertzian term is the constant of Yang and Sun;
the fillet-foundation term is the formula of Sainsot et al. (2004). The pair stiffnesses of the
one or two pairs in contact (contact ratio 1.69 for the defaults) add up (Eq. 25).

Tooth profile: involute above the base circle; where the root circle lies below the base circle
(the 25-tooth pinion) the flank continues as a radial line down to the root circle, the usual
simplification of the fillet in energy-method models. The gear (53 teeth) has its root circle
above its base circle, so its flank is involute from root to tip.

Spall (Table 4): a pit of width ``w_s`` (across the face), ``l_s`` along the profile and depth
``d_s`` on one pinion tooth, ``L`` = 1.8 mm from the tip along the profile. Two models:

- ``"contact_width"`` (default; Chaari et al. 2008): while that tooth's contact point lies inside
  the pit, the loaded face width is ``b - w_s`` in every term of Eq. (26) (all are proportional
  to the width), so the pair stiffness is scaled by ``(b - w_s) / b``;
- ``"pit"``: only the Hertzian width drops to ``b - w_s`` in the pit, and the tooth sections through
  the pit lose a ``w_s x d_s`` strip of material (lower area and second moment). This milder
  model keeps the rest of the face width loaded through the tooth beam.

A pair does not engage as a step either: its stiffness is weighted by the share of the
(elliptical) Hertzian pressure band (``GearParams.engagement_ramp_m``) lying on the path of
contact. Both ramps are physical (finite contact band) and keep the right-hand side
continuous, which the fixed-step RK4 needs for its accuracy (``docs/physics.md``, step-halving
figures).

The pit edges are not steps: the loaded fraction follows the share of the Hertzian contact band
(``SpallParams.edge_ramp_m`` along the path of contact, ~2 b = 80 um at the default load) that
lies over the pit.

References
----------
Paper Eqs. (25)-(26) (the bending integrand is squared in the energy method:
``[(d - x) cos a1 - h sin a1]^2 / (E I_x)``; printed without the square);
X. Tian, *Dynamic simulation for system response of gearbox including localized gear faults*,
MSc thesis, U. Alberta, 2004; Z. Chen, Y. Shao, Eng. Fail. Anal. 18 (2011) 2149-2164;
P. Sainsot, P. Velex, O. Duverger, J. Mech. Des. 126 (2004) 748-752;
F. Chaari, W. Baccar, M. S. Abbes, M. Haddar, Eur. J. Mech. A 27 (2008) 691-705 (spalling).

Size: about 530 lines of one derivation (tooth geometry -> section compliances -> pair
stiffness -> helical slices -> the table the integrator reads), whose steps share private
kernels and the spall model; split apart they would only be read together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from simulator.physics.params import GearParams, SpallParams

__all__ = [
    "MeshGeometry",
    "MeshStiffnessTable",
    "mesh_geometry",
    "mesh_stiffness_table",
    "pair_stiffness",
    "table_at",
]

#: Sainsot et al. (2004) Table 1: rows L*, M*, P*, Q*; columns A..F of
#: ``X* = A/theta_f^2 + B h_f^2 + C h_f/theta_f + D/theta_f + E h_f + F``.
_SAINSOT = np.array(
    [
        [-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045],
        [60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086],
        [-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236],
        [-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904],
    ]
)

_GL_X, _GL_W = np.polynomial.legendre.leggauss(48)


def _inv(a):
    return np.tan(a) - a


def _band_share(lo, hi, centre, half):
    """Share of an elliptical (Hertzian) pressure band of half-width ``half`` at ``centre``
    that lies inside ``[lo, hi]``; a step when ``half`` is 0."""
    if half <= 0.0:
        return ((centre >= lo) & (centre <= hi)).astype(float)

    def cdf(u):
        u = np.clip(u, -1.0, 1.0)
        return 0.5 + (u * np.sqrt(1.0 - u * u) + np.arcsin(u)) / np.pi

    return np.clip(cdf((hi - centre) / half) - cdf((lo - centre) / half), 0.0, 1.0)


@dataclass(frozen=True)
class _Tooth:
    z: int
    r_base: float
    r_root: float
    r_tip: float
    half_angle_base: float  # alpha_2 = pi/(2z) + inv(alpha_0)
    r_bore: float

    def half_angle(self, r):
        r = np.asarray(r, dtype=float)
        a_r = np.arccos(np.minimum(self.r_base / np.maximum(r, self.r_base), 1.0))
        return self.half_angle_base - _inv(a_r)

    @property
    def root_half_angle(self) -> float:
        return float(self.half_angle(self.r_root))


def _tooth(gp: GearParams, z: int, r_bore: float) -> _Tooth:
    m = gp.module_m
    rp = 0.5 * m * z
    return _Tooth(
        z=z,
        r_base=rp * math.cos(gp.pressure_angle_rad),
        r_root=rp - gp.dedendum_coef * m,
        r_tip=rp + gp.addendum_coef * m,
        half_angle_base=math.pi / (2 * z) + float(_inv(gp.pressure_angle_rad)),
        r_bore=r_bore,
    )


@dataclass(frozen=True)
class MeshGeometry:
    """Line-of-action geometry of the pair (SI units).

    Attributes
    ----------
    base_pitch_m : float
        ``p_b = pi m cos(alpha)``.
    contact_ratio : float
        Transverse contact ratio ``eps``.
    xi_start_m, xi_end_m : float
        Roll distance on the pinion (from its base tangency point) where a tooth pair enters and
        leaves contact.
    center_distance_m : float
        Operating (= standard) centre distance.
    """

    base_pitch_m: float
    contact_ratio: float
    xi_start_m: float
    xi_end_m: float
    center_distance_m: float


def mesh_geometry(gp: GearParams) -> MeshGeometry:
    """Contact path of the standard spur pair.

    Parameters
    ----------
    gp : GearParams
        Gear pair.

    Returns
    -------
    MeshGeometry
        ``eps = [sqrt(r_ap^2 - r_bp^2) + sqrt(r_ag^2 - r_bg^2) - a sin(alpha)] / p_b``.
    """
    tp = _tooth(gp, gp.teeth_pinion, gp.bore_radius_pinion_m)
    tg = _tooth(gp, gp.teeth_gear, gp.bore_radius_gear_m)
    a = 0.5 * gp.module_m * (gp.teeth_pinion + gp.teeth_gear)
    pb = math.pi * gp.module_m * math.cos(gp.pressure_angle_rad)
    xi_end = math.sqrt(tp.r_tip**2 - tp.r_base**2)
    xi_start = a * math.sin(gp.pressure_angle_rad) - math.sqrt(tg.r_tip**2 - tg.r_base**2)
    return MeshGeometry(
        base_pitch_m=pb,
        contact_ratio=(xi_end - xi_start) / pb,
        xi_start_m=xi_start,
        xi_end_m=xi_end,
        center_distance_m=a,
    )


def _section_props(h, width, strip_w, strip_d):
    """Area and second moment of a ``2h x width`` section minus a ``strip_w x strip_d`` pit."""
    t = 2.0 * h
    a_full = t * width
    i_full = width * t**3 / 12.0
    d = np.minimum(strip_d, 0.9 * t)
    a_pit = strip_w * d
    arm = h - 0.5 * d  # pit centroid from the section centre
    area = a_full - a_pit
    e = -a_pit * arm / area  # centroid shift of the remaining section
    i_c = i_full - (strip_w * d**3 / 12.0 + a_pit * arm**2) - area * e**2
    return area, i_c


def _tooth_compliance(
    tooth: _Tooth,
    r_contact: np.ndarray,
    width: float,
    e_mod: float,
    nu: float,
    pit_band: tuple[float, float] | None = None,
    pit_width: float = 0.0,
    pit_depth: float = 0.0,
) -> np.ndarray:
    """Bending + shear + axial + fillet-foundation compliance of one tooth (m/N)."""
    g_mod = e_mod / (2.0 * (1.0 + nu))
    rc = np.atleast_1d(np.asarray(r_contact, dtype=float))
    beta_c = tooth.half_angle(rc)
    a_c = np.arccos(tooth.r_base / rc)
    a1 = a_c - beta_c  # load angle to the perpendicular of the tooth centreline
    y_p = rc * np.cos(beta_c)
    h_p = rc * np.sin(beta_c)

    segments = []
    if tooth.r_root < tooth.r_base:
        segments.append(("radial", tooth.r_root, np.full_like(rc, tooth.r_base)))
    r_lo = max(tooth.r_root, tooth.r_base)
    segments.append(("involute", r_lo, rc))

    comp = np.zeros_like(rc)
    for kind, lo, hi in segments:
        half = 0.5 * (hi - lo)[:, None]
        r = 0.5 * (hi + lo)[:, None] + half * _GL_X[None, :]
        w = half * _GL_W[None, :]
        if kind == "radial":
            beta = np.full_like(r, tooth.half_angle_base)
            dydr = np.cos(beta)
        else:
            beta = tooth.half_angle(r)
            dydr = (
                np.cos(beta)
                + np.sin(beta) * np.sqrt(np.maximum(r**2 - tooth.r_base**2, 0.0)) / tooth.r_base
            )
        y = r * np.cos(beta)
        h = r * np.sin(beta)
        if pit_band is not None and pit_width > 0.0:
            in_pit = (r >= pit_band[0]) & (r <= pit_band[1])
            area, inertia = _section_props(
                h, width, np.where(in_pit, pit_width, 0.0), np.where(in_pit, pit_depth, 0.0)
            )
        else:
            area, inertia = 2.0 * h * width, 2.0 * h**3 * width / 3.0
        ca, sa = np.cos(a1)[:, None], np.sin(a1)[:, None]
        moment_arm = (y_p[:, None] - y) * ca - h_p[:, None] * sa
        integrand = (
            moment_arm**2 / (e_mod * inertia)
            + 1.2 * ca**2 / (g_mod * area)
            + sa**2 / (e_mod * area)
        )
        comp += np.sum(integrand * dydr * w, axis=1)

    # fillet-foundation (Sainsot et al. 2004)
    theta_f = tooth.root_half_angle
    h_f = tooth.r_root / tooth.r_bore
    basis = np.array([1 / theta_f**2, h_f**2, h_f / theta_f, 1 / theta_f, h_f, 1.0])
    l_s, m_s, p_s, q_s = _SAINSOT @ basis
    s_f = 2.0 * tooth.r_root * theta_f
    u_f = y_p - h_p * np.tan(a1) - tooth.r_root
    ratio = u_f / s_f
    comp += (
        np.cos(a1) ** 2
        / (e_mod * width)
        * (l_s * ratio**2 + m_s * ratio + p_s * (1.0 + q_s * np.tan(a1) ** 2))
    )
    return comp


def _spall_band(gp: GearParams, sp: SpallParams) -> tuple[float, float]:
    """Radii on the pinion flank between which the spall lies (m)."""
    t = _tooth(gp, gp.teeth_pinion, gp.bore_radius_pinion_m)
    # involute arc length from the base circle: s(r) = (r^2 - r_b^2) / (2 r_b)
    s_tip = (t.r_tip**2 - t.r_base**2) / (2.0 * t.r_base)
    s_hi = s_tip - sp.distance_to_tip_m
    s_lo = max(s_hi - sp.length_m, 0.0)
    to_r = lambda s: math.sqrt(t.r_base**2 + 2.0 * t.r_base * s)  # noqa: E731
    return to_r(s_lo), to_r(s_hi)


def pair_stiffness(
    gp: GearParams,
    xi_pinion_m: np.ndarray,
    spall_width_m: float = 0.0,
    spall: SpallParams | None = None,
) -> np.ndarray:
    """Stiffness of one tooth pair along the line of action (N/m).

    Parameters
    ----------
    gp : GearParams
        Gear pair.
    xi_pinion_m : array_like
        Roll distance of the contact point on the pinion, from its base tangency point (m),
        within ``[xi_start, xi_end]`` of :func:`mesh_geometry`.
    spall_width_m : float
        Spall width (m) on this pinion tooth (0: healthy).
    spall : SpallParams or None
        Spall geometry (Table 4 defaults when ``None``).

    Returns
    -------
    ndarray
        ``1 / [1/k_h + sum_{p,g} (1/k_b + 1/k_s + 1/k_a + 1/k_f)]`` (Eqs. 25-26).
    """
    spall = spall or SpallParams()
    xi = np.atleast_1d(np.asarray(xi_pinion_m, dtype=float))
    geo = mesh_geometry(gp)
    tp = _tooth(gp, gp.teeth_pinion, gp.bore_radius_pinion_m)
    tg = _tooth(gp, gp.teeth_gear, gp.bore_radius_gear_m)
    width = gp.contact_width_m
    e_mod, nu = gp.youngs_modulus_pa, gp.poisson
    r_cp = np.sqrt(tp.r_base**2 + xi**2)
    xi_g = geo.center_distance_m * math.sin(gp.pressure_angle_rad) - xi
    r_cg = np.sqrt(tg.r_base**2 + xi_g**2)

    if spall.model not in ("contact_width", "pit"):
        raise ValueError(f"spall model must be 'contact_width' or 'pit', got {spall.model!r}")
    band = _spall_band(gp, spall) if spall_width_m > 0.0 else None
    in_pit = np.zeros(xi.shape)  # fraction of the contact band inside the pit
    if band is not None:
        xa, xb = (math.sqrt(r**2 - tp.r_base**2) for r in band)
        in_pit = _band_share(xa, xb, xi, 0.5 * spall.edge_ramp_m)
    comp_g = _tooth_compliance(tg, r_cg, width, e_mod, nu)
    if band is not None and spall.model == "pit":
        comp_p = _tooth_compliance(tp, r_cp, width, e_mod, nu, band, spall_width_m, spall.depth_m)
    else:
        comp_p = _tooth_compliance(tp, r_cp, width, e_mod, nu)
    loaded_width = width - spall_width_m * in_pit
    if spall.model == "contact_width":
        # every term of Eq. (26) is proportional to the loaded width: b -> b - w_s in the pit
        comp_h_full = 4.0 * (1.0 - nu**2) / (math.pi * e_mod * width)
        return loaded_width / width / (comp_h_full + comp_p + comp_g)
    comp_h = 4.0 * (1.0 - nu**2) / (math.pi * e_mod * loaded_width)
    return 1.0 / (comp_h + comp_p + comp_g)


@dataclass(frozen=True)
class MeshStiffnessTable:
    """TVMS over one pinion revolution, tabulated for the integrator.

    Attributes
    ----------
    stiffness_n_m : ndarray
        ``K_m`` at pinion angles ``2 pi k / n`` (k = 0..n-1), tooth ``spall.tooth_index``
        spalled when ``spall_width_m > 0``; tooth 0 enters contact at angle 0.
    points_per_mesh : int
        Table points per mesh period.
    geometry : MeshGeometry
        Contact path.
    single_pair_n_m, double_pair_n_m : float
        Healthy-mesh TVMS averaged over the single- and double-contact zones.
    mean_n_m : float
        Mean TVMS over the revolution.
    """

    stiffness_n_m: np.ndarray
    points_per_mesh: int
    geometry: MeshGeometry
    single_pair_n_m: float
    double_pair_n_m: float
    mean_n_m: float

    def pinion_angle(self) -> np.ndarray:
        """Pinion angles of the table (rad)."""
        n = self.stiffness_n_m.size
        return 2.0 * np.pi * np.arange(n) / n


def helical_stiffness(
    spur_n_m: np.ndarray,
    base_pitch_m: float,
    teeth: int,
    face_width_m: float,
    helix_angle_rad: float,
    pressure_angle_rad: float,
    slices: int = 20,
) -> np.ndarray:
    """TVMS of a helical pair from the TVMS of the spur pair of the same transverse profile.

    The face is cut into ``slices`` thin spur slices of width ``b / N``; slice ``j`` at face
    position ``z_j = (j + 1/2) b / N`` meets its contact ``z_j tan(beta_b)`` further along the
    path of contact (``tan beta_b = tan beta cos alpha``), so ``K(xi) = (1/N) sum_j
    K_spur(xi + z_j tan beta_b)`` with ``K_spur`` of the full face width.

    Parameters
    ----------
    spur_n_m : ndarray, shape (teeth * n,)
        Spur TVMS (N/m) over one pinion revolution, ``n`` points per base pitch.
    base_pitch_m : float
        Transverse base pitch (m).
    teeth : int
        Pinion teeth (periods in the table).
    face_width_m : float
        Contact face width ``b`` (m).
    helix_angle_rad, pressure_angle_rad : float
        Helix angle ``beta`` and (transverse) pressure angle ``alpha`` (rad).
    slices : int
        ``N`` >= 1.

    Returns
    -------
    ndarray
        Helical TVMS (N/m) at the same pinion angles; its mean equals the spur table's.

    References
    ----------
    Z. Wan, H. Cao, Y. Zi, W. He, Y. Chen, "Mesh stiffness calculation using an accumulated
    integral potential energy method and dynamic analysis of helical gears", Mech. Mach. Theory
    92 (2015) 447-463 (slicing of the face into staggered spur slices).
    """
    if slices < 1:
        raise ValueError(f"slices must be >= 1, got {slices}")
    k = np.asarray(spur_n_m, dtype=float)
    n_rev = k.size
    period = teeth * base_pitch_m  # roll distance of one pinion revolution
    xi = np.arange(n_rev) * period / n_rev
    tan_bb = math.tan(helix_angle_rad) * math.cos(pressure_angle_rad)
    out = np.zeros(n_rev)
    for j in range(slices):
        shift = (j + 0.5) * face_width_m / slices * tan_bb
        out += np.interp(xi + shift, xi, k, period=period)
    return out / slices


def mesh_stiffness_table(
    gp: GearParams,
    spall_width_m: float = 0.0,
    spall: SpallParams | None = None,
    points_per_mesh: int = 512,
) -> MeshStiffnessTable:
    """Tabulate the TVMS over one pinion revolution.

    Parameters
    ----------
    gp : GearParams
        Gear pair.
    spall_width_m : float
        Spall width on pinion tooth ``spall.tooth_index`` (m), 0 for a healthy gear.
    spall : SpallParams or None
        Spall geometry (Table 4 defaults when ``None``).
    points_per_mesh : int
        Table resolution per mesh period.

    Returns
    -------
    MeshStiffnessTable

    Raises
    ------
    ValueError
        If the spall is at least as wide as the contact face or negative.

    References
    ----------
    Paper Eq. (25); Table 4 for the spall.
    """
    spall = spall or SpallParams()
    if not 0.0 <= spall_width_m < gp.contact_width_m:
        raise ValueError(
            f"spall width must be in [0, {gp.contact_width_m * 1e3:g}) mm, "
            f"got {spall_width_m * 1e3:g} mm"
        )
    geo = mesh_geometry(gp)
    z = gp.teeth_pinion
    pb = geo.base_pitch_m
    n_pairs_max = math.ceil(geo.contact_ratio)
    n = points_per_mesh
    local = pb * np.arange(n) / n  # roll distance within one mesh period
    # pair stiffness only depends on the position along the path: evaluate it once per
    # (position in the period, pair rank j) and tile over the teeth of the revolution
    k_total = np.zeros(z * n)
    path = geo.xi_end_m - geo.xi_start_m
    half = 0.5 * gp.engagement_ramp_m
    for j in range(-1, n_pairs_max + 1):
        xi_rel = local + j * pb
        # share of the Hertzian contact band that lies on the path of contact
        share = _band_share(0.0, path, xi_rel, half)
        if half <= 0.0:
            share[xi_rel >= path] = 0.0
        active = share > 0.0
        if not np.any(active):
            continue
        xi = geo.xi_start_m + xi_rel[active]
        k_h = np.zeros(n)
        k_h[active] = share[active] * pair_stiffness(gp, xi, 0.0, spall)
        k_rev = np.tile(k_h, z)
        if spall_width_m > 0.0:
            k_s = np.zeros(n)
            k_s[active] = share[active] * pair_stiffness(gp, xi, spall_width_m, spall)
            # in period m, pair rank j is tooth m - j
            m = (spall.tooth_index + j) % z
            k_rev[m * n : (m + 1) * n] = k_s
        k_total += k_rev

    if gp.helix_angle_rad != 0.0:
        k_total = helical_stiffness(
            k_total, pb, z, gp.contact_width_m, gp.helix_angle_rad, gp.pressure_angle_rad,
            gp.helix_slices,
        )  # fmt: skip
    healthy = k_total
    if spall_width_m > 0.0:
        healthy = mesh_stiffness_table(gp, 0.0, spall, points_per_mesh).stiffness_n_m
    local = np.tile(local, z)
    frac = local / pb
    double = frac < geo.contact_ratio - 1.0
    return MeshStiffnessTable(
        stiffness_n_m=k_total,
        points_per_mesh=points_per_mesh,
        geometry=geo,
        single_pair_n_m=float(healthy[~double].mean()),
        double_pair_n_m=float(healthy[double].mean()),
        mean_n_m=float(k_total.mean()),
    )


@numba.njit(cache=True)
def table_at(t, w, tables, off, n):
    """TVMS at time ``t`` (N/m): periodic Catmull-Rom (C1) interpolation of a table.

    The table is the ``n`` values ``tables[off:off + n]`` over one mesh period of a pinion
    turning at ``w`` (rad/s); several stages' tables may share one array (``off`` apart).
    """
    pos = (w * t / (2.0 * np.pi)) % 1.0 * n
    i1 = int(pos)
    if i1 >= n:
        i1 = n - 1
    u = pos - i1
    i0 = i1 - 1 if i1 > 0 else n - 1
    i2 = i1 + 1 if i1 + 1 < n else 0
    i3 = i2 + 1 if i2 + 1 < n else 0
    y0, y1, y2, y3 = tables[off + i0], tables[off + i1], tables[off + i2], tables[off + i3]
    return y1 + 0.5 * u * (
        y2 - y0 + u * (2.0 * y0 - 5.0 * y1 + 4.0 * y2 - y3 + u * (3.0 * (y1 - y2) + y3 - y0))
    )
