"""Characteristic frequencies of shafts, gear meshes and rolling-element bearings.

Pure functions of geometry and speed (SI: Hz, m, rad); no project imports. The machine
configuration (:mod:`schemas.machine`) calls them to validate and to predict lines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class BearingFrequencies:
    """Fault frequencies of one bearing at one shaft speed (Hz)."""

    shaft_hz: float
    bpfo_hz: float
    bpfi_hz: float
    bsf_hz: float
    ftf_hz: float


@dataclass(frozen=True)
class BearingOrders:
    """Fault frequencies as multiples of the bearing's shaft frequency (dimensionless)."""

    bpfo: float
    bpfi: float
    bsf: float
    ftf: float

    def at(self, shaft_hz: float) -> BearingFrequencies:
        """The frequencies at shaft frequency ``shaft_hz`` (Hz)."""
        return BearingFrequencies(
            shaft_hz=shaft_hz,
            bpfo_hz=self.bpfo * shaft_hz,
            bpfi_hz=self.bpfi * shaft_hz,
            bsf_hz=self.bsf * shaft_hz,
            ftf_hz=self.ftf * shaft_hz,
        )


def bearing_orders(
    n_balls: int, ball_diameter_m: float, pitch_diameter_m: float, contact_angle_rad: float = 0.0
) -> BearingOrders:
    """Kinematic fault orders of a rolling-element bearing with a stationary outer race.

    Parameters
    ----------
    n_balls : int
        Number of rolling elements Z.
    ball_diameter_m : float
        Ball diameter d (m).
    pitch_diameter_m : float
        Pitch diameter D (m); must exceed ``ball_diameter_m``.
    contact_angle_rad : float
        Contact angle a (rad).

    Returns
    -------
    BearingOrders
        BPFO = Z/2 (1 - d/D cos a), BPFI = Z/2 (1 + d/D cos a), FTF = 1/2 (1 - d/D cos a),
        BSF = D/(2d) (1 - (d/D)^2 cos^2 a), all per unit shaft frequency (BSF is the
        single-impact ball spin frequency).

    References
    ----------
    Paper Table 6 (reproduced exactly with D = 38.5 mm, see NOTES.md); R. B. Randall and
    J. Antoni, "Rolling element bearing diagnostics - a tutorial", MSSP 25 (2011), Eq. (1)-(4).

    Examples
    --------
    >>> o = bearing_orders(9, 7.90e-3, 38.5e-3)
    >>> round(o.bpfo * 25.0, 2), round(o.bpfi * 25.0, 2), round(o.bsf * 25.0, 2)
    (89.42, 135.58, 58.35)
    """
    ratio = ball_diameter_m / pitch_diameter_m * math.cos(contact_angle_rad)
    return BearingOrders(
        bpfo=n_balls / 2.0 * (1.0 - ratio),
        bpfi=n_balls / 2.0 * (1.0 + ratio),
        bsf=pitch_diameter_m / (2.0 * ball_diameter_m) * (1.0 - ratio**2),
        ftf=0.5 * (1.0 - ratio),
    )


def mesh_frequency(driver_shaft_hz: float, driver_teeth: int) -> float:
    """Gear-mesh frequency f_m = f_r x Z_driver (Hz).

    References
    ----------
    Paper Table 7 note and Table 9.
    """
    return driver_shaft_hz * driver_teeth
