"""Characteristic frequencies of the gearbox at one speed (shaft, mesh, bearing defect lines).

References
----------
Paper Tables 5-6 (1500 rpm: f_m = 625 Hz; shaft I f_r1 = 25 Hz, BPFO 89.42 Hz; shaft II
f_r2 = 11.79 Hz, BPFO 42.18 Hz).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from simulator.physics.bearing_contact import BearingFrequencies, bearing_frequencies
from simulator.physics.params import GearboxParams

__all__ = ["CharacteristicFrequencies", "characteristic_frequencies"]


@dataclass(frozen=True)
class CharacteristicFrequencies:
    """Frequencies (Hz) of one operating point.

    Attributes
    ----------
    speed_rpm : float
        Input (pinion, shaft I) speed.
    mesh_hz : float
        Gear-mesh frequency ``f_m = f_r1 z_p``.
    shaft1, shaft2 : BearingFrequencies
        Shaft frequency and bearing lines of the bearings on shaft I (pinion) and shaft II.
    """

    speed_rpm: float
    mesh_hz: float
    shaft1: BearingFrequencies
    shaft2: BearingFrequencies

    def as_dict(self) -> dict:
        """Plain nested dict (JSON-serialisable)."""
        return asdict(self)


def characteristic_frequencies(
    params: GearboxParams, speed_rpm: float
) -> CharacteristicFrequencies:
    """Shaft, mesh and bearing frequencies for an input speed.

    Parameters
    ----------
    params : GearboxParams
        Gear tooth numbers and bearing geometry.
    speed_rpm : float
        Pinion (shaft I) speed (rev/min).

    Returns
    -------
    CharacteristicFrequencies

    Examples
    --------
    >>> f = characteristic_frequencies(GearboxParams(), 1500.0)
    >>> f.mesh_hz, round(f.shaft2.shaft_hz, 2), round(f.shaft2.bpfo_hz, 2)
    (625.0, 11.79, 42.18)
    """
    f_r1 = speed_rpm / 60.0
    g = params.gears
    f_r2 = f_r1 * g.teeth_pinion / g.teeth_gear
    return CharacteristicFrequencies(
        speed_rpm=float(speed_rpm),
        mesh_hz=f_r1 * g.teeth_pinion,
        shaft1=bearing_frequencies(params.bearing, f_r1),
        shaft2=bearing_frequencies(params.bearing, f_r2),
    )
