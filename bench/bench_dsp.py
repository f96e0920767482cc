"""DSP throughput: indicators of one 25.6 kHz sensor watching the six bearings of
``huddersfield-2stage``, against the FFT-only time of the same segments (the limit), a
straightforward full MSB matrix, and ``pybispectra`` when installed.

Run: ``python -m bench.bench_dsp`` or ``clearmon bench``.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from bench._timing import machine_info, measure
from schemas.machine import load_machine
from service.analysis import WindowAnalyzer
from service.dsp.bispectrum import msb_matrix
from service.dsp.spectra import segment_spectra

FS = 25600.0


def _signal(seconds: float) -> np.ndarray:
    rng = np.random.default_rng(0)
    t = np.arange(round(seconds * FS)) / FS
    x = (1 + 0.05 * np.cos(2 * np.pi * 61.66 * t)) * np.cos(2 * np.pi * 846.72 * t)
    return x + 0.5 * rng.standard_normal(t.size)


def run(quick: bool = False) -> dict:
    """Measure; returns absolute CPU times, x real time and the ratios to the baselines."""
    machine = load_machine("huddersfield-2stage")
    an = WindowAnalyzer(machine, "acc1", FS)
    window_s = machine.indicator.window_s
    x = _signal(window_s)
    repeat = 5 if quick else 7
    ours = measure(lambda: an.analyze(x), repeat=repeat)
    q = an.decimation
    sets_raw = {(p.nperseg, p.noverlap) for p in an.plans.values()}

    def fft_raw():
        for n, o in sets_raw:
            segment_spectra(x, n, o)

    xd = x[::q]  # same sample count as the decimated signal the analysis segments

    def fft_ours():
        for n, o in sets_raw:
            segment_spectra(xd, n // q, round(o / q))

    fft_only_raw = measure(fft_raw, repeat=repeat)
    fft_only_ours = measure(fft_ours, repeat=repeat)
    # A straightforward full MSB-SE matrix: every carrier bin x every modulation bin up to
    # 3 x the highest BPFO, at the 1 s resolution a naive implementation would use.
    nper = round(FS)
    X = segment_spectra(x, nper, nper // 2)
    kc = np.arange(150, 2700)  # 150 Hz .. 2.7 kHz carriers
    kx = np.arange(3, 190)  # modulation up to 3 x 61.66 Hz
    full = measure(lambda: msb_matrix(X, kc, kx), repeat=1 if quick else 3, warmup=0)
    res = {
        "window_s": window_s,
        "fs_hz": FS,
        "bearings": len(an.plans),
        "decimation": q,
        "indicators_cpu_s": ours,
        "x_real_time": window_s / ours["median_s"],
        "fft_only_raw_cpu_s": fft_only_raw["median_s"],
        "fft_only_decimated_cpu_s": fft_only_ours["median_s"],
        "ratio_to_fft_only_raw": ours["median_s"] / fft_only_raw["median_s"],
        "ratio_to_fft_only_same_segments": ours["median_s"] / fft_only_ours["median_s"],
        "full_msb_matrix_cpu_s": full["median_s"],
        "speedup_vs_full_matrix": full["median_s"] / ours["median_s"],
        "goals": {"x_real_time": 1000.0, "ratio_to_fft_only": 2.0},
    }
    res.update(_health(machine, an.analyze(x), repeat))
    from service.prognostics.signal_check import signal_fault

    x32 = x.astype(np.float32)  # the monitor's windows are float32 frames
    check = measure(lambda: signal_fault(x32), repeat=repeat)
    res["sensor_check_cpu_s"] = check["median_s"]
    res["sensor_check_ratio_to_indicators"] = check["median_s"] / ours["median_s"]
    try:
        res.update(_pybispectra(X, kc, kx, quick))
    except ImportError:
        res["pybispectra"] = None
    return res


def _health(machine, indicators: dict, repeat: int) -> dict:
    """One health update per bearing (baseline learned, state and RUL per window), beside the
    DSP of the same window: goal at most 1 ms per bearing."""
    from service.health import MachineHealth

    n = 200
    rng = np.random.default_rng(1)
    scales = np.exp(0.05 * rng.standard_normal((machine.health.baseline_windows + n, 1)))

    def series(mh: MachineHealth, rows: np.ndarray, t0: int) -> None:
        for i, f in enumerate(rows):
            for b, ind in indicators.items():
                vals = ind.model_copy(update={"rms": ind.rms * float(f[0])})
                mh.update(b, float(t0 + i) * 10.0, {"acc1": vals})

    def setup() -> MachineHealth:
        mh = MachineHealth(machine)
        series(mh, scales[: machine.health.baseline_windows], 0)
        return mh

    learned = [setup() for _ in range(repeat + 1)]
    it = iter(learned)
    per = measure(lambda: series(next(it), scales[machine.health.baseline_windows :], 10**6),
                  repeat=repeat)  # fmt: skip
    each = per["median_s"] / (n * len(indicators))
    return {
        "health_update_per_bearing_s": each,
        "health_update_per_bearing_spread_s": [
            per["min_s"] / (n * len(indicators)),
            per["max_s"] / (n * len(indicators)),
        ],
        "health_goal_s": 1e-3,
    }


def _pybispectra(X: np.ndarray, kc: np.ndarray, kx: np.ndarray, quick: bool) -> dict:
    """The bifrequency regions of B1's nine MSB values through pybispectra (NOTES.md recipe),
    against our segment spectra + the same MSB values."""
    import pybispectra

    df = FS / (2 * (X.shape[1] - 1))
    freqs = np.arange(X.shape[1]) * df
    Y = np.zeros_like(X)
    half = (X.shape[1] + 1) // 2
    Y[:, 0 : 2 * half : 2] = X[:, :half] ** 2
    data = np.stack([X, Y], axis=1)
    fm, bpfo = 846.72, 61.66
    span = 3 * bpfo + 2 * df

    def go():
        bs = pybispectra.Bispectrum(data, freqs, FS, verbose=False)
        for k in (1, 2, 3):
            c = k * fm
            bs.compute(indices=((0,), (0,), (1,)), f1s=(c - span, c), f2s=(c, c + span))

    def ours():
        kcs = np.round(np.array([1, 2, 3]) * fm / df).astype(int)
        kxs = np.round(np.array([1, 2, 3]) * bpfo / df).astype(int)
        msb_matrix(X, kcs, kxs, sideband_estimator=False)

    t = measure(go, repeat=1 if quick else 3, warmup=1)
    o = measure(ours, repeat=5, warmup=1)
    return {
        "pybispectra_cpu_s": t["median_s"],
        "same_msb_values_ours_cpu_s": o["median_s"],
        "speedup_vs_pybispectra": t["median_s"] / max(o["median_s"], 1e-9),
        "pybispectra_version": pybispectra.__version__,
    }


def main() -> int:
    """Print the figures as JSON."""
    out = {"machine": machine_info(), "dsp": run(quick="--quick" in sys.argv)}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
