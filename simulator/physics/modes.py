"""Linearised modes of the 14-DOF model about its static equilibrium.

- :func:`single_mass_frequencies`: ``sqrt(K_s/m_s)/2pi`` and ``sqrt(K_h/m_h)/2pi``, the two
  "resonances" quoted in Sec. 2.3 (2417.74 and 5032.92 Hz), which are single-mass values, not
  modes of the coupled system (``NOTES.md``).
- :func:`linearise`: state matrix ``A = d f / d y`` of :func:`simulator.physics.model.rhs` at the
  static equilibrium (central differences, mesh and cage frozen at ``t0``).
- :func:`coupled_modes`: eigenvalues of ``A`` as frequencies, damping ratios and the group of
  degrees of freedom that holds most of each mode's kinetic energy.

References
----------
Paper Sec. 2.3; ``NOTES.md`` ("the two resonances").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from simulator.physics.model import N_DOF, ModelArrays, build_model, rhs
from simulator.physics.model import static_equilibrium as _static_equilibrium
from simulator.physics.params import GearboxParams

__all__ = ["Mode", "coupled_modes", "linearise", "single_mass_frequencies"]

#: DOF index -> group name used to label modes.
_GROUPS = (
    "pinion", "pinion", "torsion", "gear", "gear", "torsion",
    "shaft1", "shaft1", "housing1", "housing1", "shaft2", "shaft2", "housing2", "housing2",
)  # fmt: skip


def single_mass_frequencies(params: GearboxParams) -> tuple[float, float]:
    """Shaft and housing single-mass natural frequencies (Hz).

    Parameters
    ----------
    params : GearboxParams
        Uses ``support`` (Table 2).

    Returns
    -------
    (float, float)
        ``sqrt(K_s/m_s)/2pi`` (2417.74 Hz) and ``sqrt(K_h/m_h)/2pi`` (5032.92 Hz).

    Examples
    --------
    >>> fs, fh = single_mass_frequencies(GearboxParams())
    >>> round(fs, 2), round(fh, 2)
    (2417.74, 5032.92)
    """
    s = params.support
    return (
        math.sqrt(s.shaft_stiffness_n_m / s.shaft_mass_kg) / (2.0 * math.pi),
        math.sqrt(s.housing_stiffness_n_m / s.housing_mass_kg) / (2.0 * math.pi),
    )


def linearise(model: ModelArrays, y0: np.ndarray, t0: float = 0.0) -> np.ndarray:
    """State matrix of the equations of motion at ``y0`` (central differences).

    Parameters
    ----------
    model : ModelArrays
        Packed run inputs.
    y0 : ndarray, shape (28,)
        Linearisation point (normally the static equilibrium).
    t0 : float
        Time whose TVMS and ball positions are frozen (s).

    Returns
    -------
    ndarray, shape (28, 28)
        ``A[i, j] = d ydot_i / d y_j``.
    """
    n = 2 * N_DOF
    a = np.empty((n, n))
    fp = np.empty(n)
    fm = np.empty(n)
    for j in range(n):
        h = 1e-10 if j < N_DOF else 1e-7
        if j in (2, 5):
            h = 1e-10 / model.p[13]  # rotations: about 1e-10 m at the base circle
        yp = y0.copy()
        ym = y0.copy()
        yp[j] += h
        ym[j] -= h
        rhs(t0, yp, model.p, model.k_table, fp)
        rhs(t0, ym, model.p, model.k_table, fm)
        a[:, j] = (fp - fm) / (2.0 * h)
    return a


@dataclass(frozen=True)
class Mode:
    """One linearised mode.

    Attributes
    ----------
    frequency_hz : float
        Damped natural frequency ``|Im lambda| / 2pi``.
    damping_ratio : float
        ``-Re lambda / |lambda|``.
    eigenvalue : complex
        ``lambda`` (1/s).
    group : str
        DOF group with the largest share of the mode's kinetic energy (``pinion``, ``gear``,
        ``torsion``, ``shaft1``, ``housing1``, ``shaft2``, ``housing2``).
    energy_share : float
        That group's share of the kinetic energy.
    """

    frequency_hz: float
    damping_ratio: float
    eigenvalue: complex
    group: str
    energy_share: float


def coupled_modes(
    params: GearboxParams | None = None,
    clearance_m: float | tuple[float, float] = 0.0,
    speed_rpm: float = 1500.0,
    torque_nm: float = 60.0,
    t0: float = 0.0,
    cage_phase_rad: tuple[float, float] = (0.0, 0.0),
) -> tuple[list[Mode], np.ndarray]:
    """Linearised modes of the coupled model at its static equilibrium.

    Parameters
    ----------
    params : GearboxParams or None
        Model parameters (paper-spur defaults when ``None``).
    clearance_m : float or (float, float)
        Radial clearance of the bearings on shaft I and II (m).
    speed_rpm, torque_nm : float
        Operating point (sets the static load and the frozen mesh phase).
    t0 : float
        Time of the frozen mesh stiffness and ball positions (s).
    cage_phase_rad : (float, float)
        Ball 0 angle of the bearings on shaft I and II at t = 0 (rad). With a large clearance
        a single ball can carry the load; if it sits exactly on the load line the frozen
        linearisation has no transverse stiffness there (an extra eigenvalue near 0).

    Returns
    -------
    modes : list of Mode
        Oscillatory modes (``Im lambda > 0``), sorted by frequency.
    eigenvalues : ndarray of complex, shape (28,)
        All eigenvalues of the state matrix (two are ~0: the rigid torsional mode).
    """
    params = params or GearboxParams()
    pair = np.broadcast_to(np.asarray(clearance_m, dtype=float), (2,))
    c = (float(pair[0]), float(pair[1]))
    phases = (float(cage_phase_rad[0]), float(cage_phase_rad[1]))
    model = build_model(params, c, 0.0, speed_rpm, torque_nm, phases)
    y0 = _static_equilibrium(model, t0)
    a = linearise(model, y0, t0)
    lam, vec = np.linalg.eig(a)
    p = model.p
    inertia = np.array(
        [p[0], p[0], p[2], p[1], p[1], p[3], p[4], p[4], p[5], p[5], p[4], p[4], p[5], p[5]]
    )
    modes = []
    groups = sorted(set(_GROUPS))
    for k in np.flatnonzero(lam.imag > 1e-6 * np.abs(lam).max()):
        vel = vec[N_DOF:, k]
        energy = inertia * np.abs(vel) ** 2
        share = {g: energy[[i for i in range(N_DOF) if _GROUPS[i] == g]].sum() for g in groups}
        total = sum(share.values())
        best = max(share, key=lambda g: share[g])
        modes.append(
            Mode(
                frequency_hz=float(lam[k].imag / (2.0 * np.pi)),
                damping_ratio=float(-lam[k].real / abs(lam[k])),
                eigenvalue=complex(lam[k]),
                group=best,
                energy_share=float(share[best] / total),
            )
        )
    modes.sort(key=lambda m: m.frequency_hz)
    return modes, lam
