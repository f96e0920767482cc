"""The settings of the dataset synthesis (:mod:`simulator.synth`): :class:`SynthParams`, the
confounder-free variant :data:`HONEST` (``clearmon synth --honest``) and the C3 clearance
ranges the wear paths start from (paper Table 8). Reasons for each choice: ``docs/synth.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = [
    "BORES_MM",
    "C3_RANGES_UM",
    "HONEST",
    "PHASE_MODELS",
    "SIGNATURES",
    "SynthParams",
    "c3_range_um",
]

#: C3 radial clearance ranges (um) of deep-groove ball bearings by bore, paper Table 8.
C3_RANGES_UM: tuple[tuple[float, float, float, float], ...] = (
    (10, 18, 11, 25),
    (18, 24, 13, 28),
    (24, 30, 13, 28),
    (30, 40, 15, 33),
    (40, 50, 18, 36),
    (50, 65, 23, 43),
)
#: Bore (mm) of the designations of the preset.
BORES_MM = {"6205": 25.0, "6206": 30.0, "6207": 35.0, "6305": 25.0, "6308": 40.0}


def c3_range_um(designation: str) -> tuple[float, float]:
    """C3 clearance range (um) for a designation such as ``"6207 C3"`` (paper Table 8)."""
    bore = BORES_MM.get(designation.split()[0] if designation else "", 30.0)
    for lo, hi, cmin, cmax in C3_RANGES_UM:
        if lo < bore <= hi:
            return cmin, cmax
    return C3_RANGES_UM[-1][2:]


#: Phase models of the synthesis (see :class:`SynthParams`).
PHASE_MODELS = ("independent", "shared")
#: Sources of the clearance signature (see :class:`SynthParams`).
SIGNATURES = ("paper-spur", "own")


@dataclass(frozen=True)
class SynthParams:
    """Settings of the synthesis (SI units; see ``docs/synth.md`` for the reasons).

    The defaults reproduce the first published dataset (its Table 11 is confounded by gear
    wear, record-relative noise and independent phases; ``docs/synth.md``). :data:`HONEST`
    holds the settings without those confounders.

    Attributes
    ----------
    record_s : float
        Length of each record (s).
    fs_hz : float or None
        Sample rate (Hz); default the machine's first sensor.
    interval_s : float
        Time between record starts (s): hourly, as in the paper's 838 records.
    start : str
        ISO 8601 UTC start of the run.
    wear_um : float
        Mean clearance growth over the life (um): ~20 um, as measured after the paper's run.
    wear_cv : float
        Coefficient of variation of a bearing's total wear between bearings.
    gamma_shape_per_record : float
        Shape of the gamma-process increments per record (small: noisy; large: smooth).
    speed_jitter : float
        Relative standard deviation of the speed between records.
    mesh_amp : dict
        Amplitude (m/s^2) of mesh harmonic 1, 2, 3 per stage id.
    amp_scatter : float
        Relative per-record scatter of the mesh amplitudes (load, temperature).
    gear_wear_end : float
        Gear wear level reached at the end of the run (the path is ``w = w_end (t / T)^2``);
        0: the gears do not wear (mesh amplitudes and shaft-order depths stay constant).
    gear_wear_gain : float
        Relative growth of the mesh harmonics at full gear wear (``w = 1``).
    shaft_depth : tuple
        Depth of the shaft-order sidebands at no and at full gear wear.
    path_gain : dict
        Transmission-path gain of each bearing's sidebands to the one sensor (near B3 and B5).
    lowpass_hz, resonance_hz, resonance_q, resonance_gain : float
        Transmission path: 4th-order low-pass and one structural resonance.
    process_noise, measurement_noise : float
        RMS of the process noise (through the path) and of the white measurement noise, as a
        fraction of the noise reference: the record's deterministic RMS when
        ``noise_level_m_s2`` is None, else ``noise_level_m_s2``.
    noise_level_m_s2 : float or None
        Fixed absolute noise reference (m/s^2 RMS); None: relative to each record.
    phases : str
        ``"independent"``: a fresh random phase per line group and record, and a fresh cage
        angle per (stage, harmonic, bearing). ``"shared"``: every kinematically locked line
        takes the phase ``2 pi f t0 + offset`` of one random record start ``t0`` (offsets fixed
        for the run, so equal lines keep their relative phase), and each bearing has one cage
        angle per record, shared by all its carriers.
    slip : float
        Mean rolling-element slip (fraction): each bearing's cage runs at ``(1 - s)`` times its
        kinematic speed, ``s`` uniform in ``[0.5, 1.5] x slip`` per bearing and record.
    speed_wander : float
        RMS relative speed fluctuation within a record (0: constant speed).
    wander_time_s : float
        Correlation time (s) of the speed fluctuation (first-order low-pass of white noise).
    control_bearings : tuple of str
        Bearings whose clearance stays at its start value (controls).
    replace_bearing : str or None
        A bearing replaced during the run: its clearance restarts from a new C3 value.
    replace_at : float
        When (fraction of the run, 0..1) ``replace_bearing`` is replaced.
    clearance_gain : float
        Scale of every clearance sideband (1: the physics; 0: none, to measure the floor).
    signature : str
        ``"paper-spur"``: every bearing's sidebands from the paper-spur model (6205, 1500 rpm,
        625 Hz mesh), by absolute clearance. ``"own"``: each (bearing, carrier stage) from the
        coupled model of this machine (:func:`simulator.machine_signature.fit_train_signatures`,
        golden file ``simulator/data/signature_<machine>.json``).
    """

    record_s: float = 20.0
    fs_hz: float | None = None
    interval_s: float = 3600.0
    start: str = "2019-03-04T08:00:00Z"
    wear_um: float = 20.0
    wear_cv: float = 0.25
    gamma_shape_per_record: float = 0.5
    speed_jitter: float = 0.001
    mesh_amp: dict[str, tuple[float, float, float]] = field(
        default_factory=lambda: {
            "g12": (1.0, 0.6, 0.35),
            "g34": (0.8, 0.5, 0.3),
            "g56": (0.6, 0.4, 0.25),
            "g78": (0.7, 0.4, 0.25),
        }
    )
    amp_scatter: float = 0.05
    gear_wear_end: float = 1.0
    gear_wear_gain: float = 0.6
    shaft_depth: tuple[float, float] = (0.02, 0.10)
    path_gain: dict[str, float] = field(
        default_factory=lambda: {"B1": 0.5, "B2": 0.5, "B3": 1.0, "B4": 0.7, "B5": 1.0, "B6": 0.7}
    )
    lowpass_hz: float = 3500.0
    resonance_hz: float = 2900.0
    resonance_q: float = 8.0
    resonance_gain: float = 2.0
    process_noise: float = 0.5
    measurement_noise: float = 1.0
    noise_level_m_s2: float | None = None
    phases: str = "independent"
    slip: float = 0.0
    speed_wander: float = 0.0
    wander_time_s: float = 5.0
    control_bearings: tuple[str, ...] = ()
    replace_bearing: str | None = None
    replace_at: float = 0.5
    clearance_gain: float = 1.0
    signature: str = "paper-spur"

    def __post_init__(self) -> None:
        if self.phases not in PHASE_MODELS:
            raise ValueError(f"phases must be one of {PHASE_MODELS}, got {self.phases!r}")
        for name in ("gear_wear_end", "gear_wear_gain", "slip", "speed_wander", "clearance_gain"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.slip >= 0.2:
            raise ValueError(f"slip must be < 0.2 (a fraction), got {self.slip}")
        if self.speed_wander >= 0.1:
            raise ValueError(f"speed_wander must be < 0.1 (a fraction), got {self.speed_wander}")
        if self.noise_level_m_s2 is not None and not self.noise_level_m_s2 >= 0:
            raise ValueError(f"noise_level_m_s2 must be >= 0, got {self.noise_level_m_s2}")
        if not 0.0 < self.replace_at < 1.0:
            raise ValueError(f"replace_at must lie in (0, 1), got {self.replace_at}")
        if self.signature not in SIGNATURES:
            raise ValueError(f"signature must be one of {SIGNATURES}, got {self.signature!r}")
        if self.slip > 0 and self.phases != "shared":
            raise ValueError("slip needs phases='shared' (one cage per bearing and record)")
        if not self.wander_time_s > 0:
            raise ValueError(f"wander_time_s must be > 0, got {self.wander_time_s}")

    def manifest_fields(self) -> dict[str, object]:
        """The settings that change the physics of a run, for the manifest."""
        return {
            "gear_wear_end": self.gear_wear_end,
            "gear_wear_gain": self.gear_wear_gain,
            "noise_level_m_s2": self.noise_level_m_s2,
            "process_noise": self.process_noise,
            "measurement_noise": self.measurement_noise,
            "phases": self.phases,
            "slip": self.slip,
            "speed_jitter": self.speed_jitter,
            "speed_wander": self.speed_wander,
            "wander_time_s": self.wander_time_s,
            "control_bearings": list(self.control_bearings),
            "replace_bearing": self.replace_bearing,
            "replace_at": self.replace_at,
            "clearance_gain": self.clearance_gain,
            "signature": self.signature,
            "wear_um": self.wear_um,
        }


#: The synthesis without the confounders of the default (``docs/synth.md``, "The honest
#: variant"); each value's physical reason is written there and beside it here.
HONEST = {
    # gears that do not wear: every change of the signal is then the bearings'
    "gear_wear_end": 0.0,
    # the default's noise reference at the start of the run (deterministic RMS of a new
    # gearbox, 1.58 m/s^2), fixed: sensor and process noise do not follow the gear mesh
    "noise_level_m_s2": 1.6,
    # one cage per bearing, kinematically locked lines share the record's start
    "phases": "shared",
    # rolling-element slip 0.5-2 % in practice (Randall & Antoni 2011): 0.625-1.875 %
    "slip": 0.0125,
    # speed control under constant load: ~0.5 rpm RMS on 1036.8 rpm, over seconds
    "speed_wander": 0.0005,
    # B6 (6308, BPFO 10.42 Hz) has lines no other bearing shares: a clean control
    "control_bearings": ("B6",),
    # B5 (6207, BPFO 12.09 Hz, near the sensor) replaced half-way: clearance reset
    "replace_bearing": "B5",
    # each bearing's sidebands from the coupled model of this machine, not paper-spur's 6205
    "signature": "own",
}
