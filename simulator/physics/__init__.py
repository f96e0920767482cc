"""The paper's 14-DOF gear-shaft-bearing-housing model (pure maths: no IO, no project imports).

Room map:

====================== ===================================================================
``params``             frozen dataclasses of Tables 1-4 in SI units, derived-value notes
``bearing_contact``    Hertz ball-race stiffness K_sh (Eqs. 17-18), contact damping (Eq. 19),
                       bearing frequencies, compiled ball-force sum (Eqs. 15-16)
``mesh_stiffness``     TVMS by the potential-energy method (Eqs. 25-26), tooth spall (Table 4)
``model``              equations of motion in the stable form (Eqs. 1-14 corrected), packed
                       parameters, static equilibrium
``integrate``          compiled fixed-step RK4 kernel (numba)
``simulation``         :func:`simulate`: validation, static start, settling, recording
``frequencies``        shaft, mesh, BPFO/BPFI/BSF/FTF lines of an operating point
``modes``              single-mass values and linearised coupled modes
``geartrain``          the model generalised to a chain of stages with any bearings
``train_params``       its stages, bearings, train and result; the paper's pair as a train
``errors``             ``PhysicsError`` and its subclasses
====================== ===================================================================

Public API::

    from simulator.physics import GearboxParams, simulate, SimulationResult
    res = simulate(GearboxParams(), clearance_m=30e-6, spall_width_m=0.0, duration_s=2.0,
                   fs_hz=20480.0, speed_rpm=1500.0, torque_nm=60.0, cage_phase_rad=0.0)
    res.accel  # (n, 2): vertical housing acceleration at bearings 1,2 (shaft I) and 3,4 (shaft II)

See ``docs/physics.md`` for the equations, the derived parameters and the verification figures.
"""

from simulator.physics.errors import IntegrationError, InvalidParameterError, PhysicsError
from simulator.physics.frequencies import CharacteristicFrequencies, characteristic_frequencies
from simulator.physics.modes import coupled_modes, single_mass_frequencies
from simulator.physics.params import (
    BearingParams,
    GearboxParams,
    GearParams,
    IntegrationParams,
    SpallParams,
    SupportParams,
)
from simulator.physics.simulation import ACCEL_COLUMNS, SimulationResult, simulate

__all__ = [
    "ACCEL_COLUMNS",
    "BearingParams",
    "CharacteristicFrequencies",
    "GearParams",
    "GearboxParams",
    "IntegrationError",
    "IntegrationParams",
    "InvalidParameterError",
    "PhysicsError",
    "SimulationResult",
    "SpallParams",
    "SupportParams",
    "characteristic_frequencies",
    "coupled_modes",
    "simulate",
    "single_mass_frequencies",
]
