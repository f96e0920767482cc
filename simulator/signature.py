"""The clearance signature: how a bearing's radial clearance modulates the gear mesh,
measured on the 14-DOF physics model and reduced to a small table.

For each clearance of a sweep, the model (paper-spur, 1500 rpm, 60 N m) is run from several
starting cage positions; at the housing of the bearings of shaft I the complex ratios

    U[k, h] = X(k f_m + h BPFO) / X(k f_m),   L[k, h] = X(k f_m - h BPFO) / X(k f_m)

(k, h = 1..3) are read by a Hann-windowed DFT at the exact frequencies. Their magnitudes are
averaged over the cage positions, and so is the coupling phase ``arg(U L)`` that MSB-SE sees
(the sidebands' phase relative to the carrier). The table is stored as a golden file,
``simulator/data/clearance_signature.json``; regenerate it with
``python -m simulator.signature`` (about a minute on one core).

:mod:`simulator.synth` uses it to put physics-derived clearance sidebands on every mesh
harmonic of the two-stage rig: a reduced-order model, not hand-tuned constants.

Per machine (``python -m simulator.signature --machine NAME``, golden file
``simulator/data/signature_<machine>.json``): :mod:`simulator.machine_signature` measures one
table per (bearing, carrier stage) on the models of :mod:`simulator.machine_model`; this module
holds the table, its reading, the paper-spur sweep and the golden files.
"""

from __future__ import annotations

import json
import logging
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

GOLDEN = "clearance_signature.json"
#: The sweep of the golden file (um), the cage positions (rad) and the run settings.
DEFAULT_CLEARANCES_UM = tuple(range(0, 100, 10))
# Fractions of the ball spacing (2 pi / 9 for the 6205): distinct starting positions.
DEFAULT_CAGE_PHASES = (0.0, 0.1745329, 0.3490659, 0.5235988)
DEFAULT_DURATION_S = 4.0
DEFAULT_FS_HZ = 20480.0
HARMONICS = 3
#: Golden file of the per-bearing signatures of a machine.
MACHINE_GOLDEN = "signature_{machine}.json"


@dataclass(frozen=True)
class ClearanceSignature:
    """Sideband-to-carrier ratios against clearance.

    Attributes
    ----------
    clearances_m : ndarray, shape (n,)
        The sweep (m), increasing.
    upper_mag, lower_mag : ndarray, shape (n, K, H)
        ``|U|`` and ``|L|`` (dimensionless).
    coupling_rad : ndarray, shape (n, K, H)
        ``arg(U L)`` (rad): the phase MSB sees.
    meta : dict
        How the table was made.
    """

    clearances_m: np.ndarray
    upper_mag: np.ndarray
    lower_mag: np.ndarray
    coupling_rad: np.ndarray
    meta: dict[str, Any]

    def at(self, clearance_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(|U|, |L|, arg(U L))`` at a clearance (m): linear, clipped to the sweep."""
        c = float(np.clip(clearance_m, self.clearances_m[0], self.clearances_m[-1]))
        i = int(np.searchsorted(self.clearances_m, c, side="right") - 1)
        i = min(max(i, 0), self.clearances_m.size - 2)
        w = (c - self.clearances_m[i]) / (self.clearances_m[i + 1] - self.clearances_m[i])
        ph0, ph1 = self.coupling_rad[i], self.coupling_rad[i + 1]
        dph = np.angle(np.exp(1j * (ph1 - ph0)))  # shortest way round
        return (
            (1 - w) * self.upper_mag[i] + w * self.upper_mag[i + 1],
            (1 - w) * self.lower_mag[i] + w * self.lower_mag[i + 1],
            ph0 + w * dph,
        )

    def to_json(self) -> str:
        """Stable JSON text (the golden file)."""
        d = {
            "clearances_m": self.clearances_m.tolist(),
            "upper_mag": np.round(self.upper_mag, 12).tolist(),
            "lower_mag": np.round(self.lower_mag, 12).tolist(),
            "coupling_rad": np.round(self.coupling_rad, 12).tolist(),
            "meta": self.meta,
        }
        return json.dumps(d, indent=1, sort_keys=True) + "\n"

    @classmethod
    def from_json(cls, text: str) -> ClearanceSignature:
        """Parse :meth:`to_json` output."""
        d = json.loads(text)
        return cls(
            clearances_m=np.asarray(d["clearances_m"], dtype=float),
            upper_mag=np.asarray(d["upper_mag"], dtype=float),
            lower_mag=np.asarray(d["lower_mag"], dtype=float),
            coupling_rad=np.asarray(d["coupling_rad"], dtype=float),
            meta=d["meta"],
        )


def load_signature() -> ClearanceSignature:
    """The golden signature shipped with the package."""
    text = resources.files("simulator.data").joinpath(GOLDEN).read_text(encoding="utf-8")
    return ClearanceSignature.from_json(text)


def dft_at(x: np.ndarray, fs: float, freqs: np.ndarray) -> np.ndarray:
    """Hann-windowed DFT of ``x`` (sampled at ``fs`` Hz) at arbitrary frequencies ``freqs`` (Hz)."""
    n = x.size
    w = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)
    t = np.arange(n) / fs
    return np.exp(-2j * np.pi * np.outer(freqs, t)) @ (w * x)


def sideband_ratios(
    x: np.ndarray, fs_hz: float, mesh_hz: float, bpfo_hz: float, harmonics: int = HARMONICS
) -> tuple[np.ndarray, np.ndarray]:
    """Complex ``U[k, h]`` and ``L[k, h]`` of one record (see the module docstring).

    Parameters
    ----------
    x : ndarray
        Housing acceleration (m/s^2).
    fs_hz : float
        Sample rate (Hz).
    mesh_hz, bpfo_hz : float
        Mesh frequency and BPFO (Hz).
    harmonics : int
        K = H.
    """
    k = np.arange(1, harmonics + 1)
    h = np.arange(1, harmonics + 1)
    fc = k * mesh_hz
    Xc = dft_at(x, fs_hz, fc)
    up = dft_at(x, fs_hz, (fc[:, None] + h[None, :] * bpfo_hz).ravel()).reshape(k.size, h.size)
    lo = dft_at(x, fs_hz, (fc[:, None] - h[None, :] * bpfo_hz).ravel()).reshape(k.size, h.size)
    return up / Xc[:, None], lo / Xc[:, None]


class Sweep:
    """A clearance sweep being measured: each run's ratios (one cage position) are collected,
    and each clearance's runs averaged into ``|U|``, ``|L|`` and the coupling phase
    ``arg(mean(U L / |U L|))`` (see the module docstring)."""

    def __init__(self) -> None:
        self._runs: tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]] = ([], [], [])
        self.upper_mag: list[np.ndarray] = []
        self.lower_mag: list[np.ndarray] = []
        self.coupling_rad: list[np.ndarray] = []

    def add_run(self, U: np.ndarray, L: np.ndarray) -> None:
        """Collect one run's complex ratios ``U[k, h]``, ``L[k, h]`` (dimensionless)."""
        self._runs[0].append(np.abs(U))
        self._runs[1].append(np.abs(L))
        self._runs[2].append(U * L / np.maximum(np.abs(U * L), 1e-30))

    def end_clearance(self) -> None:
        """Average the runs collected since the last call into the next row of the table."""
        u, lo, cp = self._runs
        self.upper_mag.append(np.mean(u, axis=0))
        self.lower_mag.append(np.mean(lo, axis=0))
        self.coupling_rad.append(np.angle(np.mean(cp, axis=0)))
        self._runs = ([], [], [])

    def signature(
        self, clearances_um: tuple[float, ...], meta: dict[str, Any]
    ) -> ClearanceSignature:
        """The table of the sweep over ``clearances_um`` (um), one row per clearance."""
        return ClearanceSignature(
            np.asarray(clearances_um, dtype=float) * 1e-6,
            np.asarray(self.upper_mag),
            np.asarray(self.lower_mag),
            np.asarray(self.coupling_rad),
            meta,
        )


def fit_signature(
    clearances_um: tuple[float, ...] = DEFAULT_CLEARANCES_UM,
    cage_phases: tuple[float, ...] = DEFAULT_CAGE_PHASES,
    duration_s: float = DEFAULT_DURATION_S,
    fs_hz: float = DEFAULT_FS_HZ,
) -> ClearanceSignature:
    """Run the physics model over a clearance sweep and reduce it to a signature.

    Runs ``len(clearances_um) x len(cage_phases)`` simulations of ``duration_s`` each.
    """
    from simulator.physics import GearboxParams, simulate

    params = GearboxParams()
    sweep = Sweep()
    for c in clearances_um:
        for ph in cage_phases:
            r = simulate(
                params, clearance_m=c * 1e-6, duration_s=duration_s, fs_hz=fs_hz, cage_phase_rad=ph
            )
            f = r.frequencies
            sweep.add_run(*sideband_ratios(r.accel[:, 0], fs_hz, f.mesh_hz, f.shaft1.bpfo_hz))
        sweep.end_clearance()
        u, lo = sweep.upper_mag[-1], sweep.lower_mag[-1]
        log.info("clearance %g um: |U|+|L| at k=1,h=1: %.4g", c, u[0, 0] + lo[0, 0])
    meta = {
        "model": "simulator.physics, paper-spur defaults (Tables 1-4), 1500 rpm, 60 N m",
        "output": "vertical housing acceleration at bearings 1,2 (shaft I)",
        "cage_phases_rad": list(cage_phases),
        "duration_s": duration_s,
        "fs_hz": fs_hz,
        "regenerate": "python -m simulator.signature",
    }
    return sweep.signature(clearances_um, meta)


def machine_signatures_json(sigs: dict[str, dict[str, ClearanceSignature]]) -> str:
    """Stable JSON text of :func:`fit_machine_signatures` (the golden file)."""
    d = {b: {s: json.loads(v.to_json()) for s, v in st.items()} for b, st in sigs.items()}
    return json.dumps(d, indent=1, sort_keys=True) + "\n"


def load_machine_signatures(machine_name: str) -> dict[str, dict[str, ClearanceSignature]]:
    """The golden per-bearing signatures of a machine shipped with the package.

    Raises
    ------
    FileNotFoundError
        If none has been generated for that machine.
    """
    name = MACHINE_GOLDEN.format(machine=machine_name)
    text = resources.files("simulator.data").joinpath(name).read_text(encoding="utf-8")
    d = json.loads(text)
    return {
        b: {s: ClearanceSignature.from_json(json.dumps(v)) for s, v in st.items()}
        for b, st in d.items()
    }


def main(argv: list[str] | None = None) -> int:
    """Regenerate the golden file (``--machine NAME``: the per-bearing signatures)."""
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--machine"] and len(argv) == 2:
        from schemas.machine import load_machine
        from simulator.machine_signature import fit_train_signatures

        m = load_machine(argv[1])
        out = Path(__file__).parent / "data" / MACHINE_GOLDEN.format(machine=m.machine)
        out.write_text(machine_signatures_json(fit_train_signatures(m)), encoding="utf-8")
        log.info("wrote %s", out)
        return 0
    sig = fit_signature()
    out = Path(__file__).parent / "data" / GOLDEN
    out.write_text(sig.to_json(), encoding="utf-8")
    log.info("wrote %s", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
