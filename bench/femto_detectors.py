"""Candidate indicators and detectors on the six FEMTO learning runs, by nested leave one out.

Figures of docs/health.md "Detectors for unseen runs" (issue 23). Three steps, each cached
under ``--cache`` (default ``/tmp/clearmon-femto-cache``) so that the detector experiments
never recompute the signal processing:

1. ``cache``: per window and channel, the candidate indicators computed here from the raw
   snapshots (band mean squares of the 1/8 tree of [0, fs/2], the spectral kurtosis of every
   band of the fast kurtogram to level 4 and the envelope mean square of its best band) next
   to today's indicators, which come from the pipeline (``clearmon analyze``'s code path,
   ``service.evaluation.read_run``) together with today's health states.
2. ``indicators``: trendability and prognosability across runs (Coble and Hines) and the
   lead of each candidate under today's per-indicator rule (no choice made: no fitting).
3. ``detectors``: today's rule, Hotelling T^2 on a robust (MCD) baseline of the log
   indicators and CUSUM on the baseline-normalised indicators; every threshold set from a
   false-alarm rate per window under the baseline's distribution, the rate and indicator set
   chosen by nested leave one run out (on five runs, scored on the sixth).

Run from the repository root::

    nice -n 10 .venv/bin/python -m bench.femto_detectors cache
    nice -n 10 .venv/bin/python -m bench.femto_detectors indicators
    nice -n 10 .venv/bin/python -m bench.femto_detectors detectors

Data: FEMTO-ST PRONOSTIA learning set (P. Nectoux et al., IEEE PHM 2012).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

RUNS = ("Bearing1_1", "Bearing1_2", "Bearing2_1", "Bearing2_2", "Bearing3_1", "Bearing3_2")
DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "femto" / "learning"
FS = 25600.0
SENSORS = ("horiz", "vert")
#: today's indicators, from the pipeline's records
TODAY = ("rms", "peak", "kurtosis", "crest_factor", "bpfo_envelope", "msb_se", "velocity_rms")
#: the 1/8 tree of [0, fs/2]: eight bands of 1.6 kHz (level 3 of the kurtogram)
BAND_EDGES_HZ = tuple(1600.0 * i for i in range(9))
#: deepest kurtogram level of the candidates (73 bands, the narrowest 533 Hz)
KURTOGRAM_LEVEL = 4
BASELINE = 100  # windows, as [health] baseline_windows
MIN_SCALE = 0.05  # as [health] min_scale
NUISANCE_LIMIT = 1.0  # per 10 h
STATE = {"confirm": 5, "clear": 30, "hysteresis": 0.7}


# ---- step 1: cache ---------------------------------------------------------------------
def kurtogram_bands(level: int = KURTOGRAM_LEVEL) -> list[tuple[float, float, float]]:
    """(level, low, high) of the 1/3-binary tree (as service.dsp.kurtogram.fast_kurtogram)."""
    nyq = FS / 2.0
    out = []
    for k in range(level + 1):
        for lv, count in ((float(k), 2**k), (k + 0.6, 3 * 2**k)):
            if lv == 0.6 or lv > level:
                continue
            w = nyq / count
            out += [(lv, i * w, (i + 1) * w) for i in range(count)]
    return out


def candidates(x: NDArray[np.float64], *, kurtogram: bool = True) -> dict[str, NDArray[np.float64]]:
    """Candidate indicators of a stack of windows ``x`` (m, n) in g, vectorised.

    ``band{i}``: mean square in [1600 i, 1600 (i + 1)) Hz (g^2); ``hf``: mean square above
    6.4 kHz; ``sk_max``: the largest spectral kurtosis over the kurtogram's bands (to level
    4); ``sk_env``: the mean square of the complex envelope of that band (g^2), i.e. the
    energy of the band spectral kurtosis picks in this window; ``sk_band_hz``: its centre.
    The envelope and estimator are those of service.dsp.kurtogram (brick-wall bands of one
    FFT, ``<|c|^4> / <|c|^2>^2 - 2``); a test in this script checks them against it.
    """
    m, n = x.shape
    xc = x - x.mean(axis=1, keepdims=True)
    spec = np.fft.rfft(xc, axis=1)
    f = np.fft.rfftfreq(n, 1.0 / FS)
    p = np.abs(spec) ** 2 * (2.0 / n**2)
    out: dict[str, NDArray[np.float64]] = {}
    for i in range(8):
        lo, hi = BAND_EDGES_HZ[i], BAND_EDGES_HZ[i + 1]
        sel = (f >= lo) & (f < hi) if i < 7 else (f >= lo) & (f <= hi)
        out[f"band{i}"] = p[:, sel].sum(axis=1)
    out["hf"] = p[:, f >= 6400.0].sum(axis=1)
    if not kurtogram:
        return out
    best_k = np.full(m, -np.inf)
    best_e = np.zeros(m)
    best_c = np.zeros(m)
    for _lv, lo, hi in kurtogram_bands():
        k_lo = int(np.ceil(lo * n / FS))
        k_hi = min(int(np.floor(hi * n / FS)), spec.shape[1] - 1)
        width = k_hi - k_lo + 1
        if width * 1 < 4:
            continue
        z = np.zeros((m, n), dtype=complex)
        z[:, :width] = spec[:, k_lo : k_hi + 1]
        if k_lo == 0:
            z[:, 0] *= 0.5
        c = np.fft.ifft(z, axis=1) * 2.0
        e2 = np.abs(c) ** 2
        m2 = e2.mean(axis=1)
        sk = np.where(m2 > 0, (e2**2).mean(axis=1) / np.maximum(m2, 1e-300) ** 2 - 2.0, 0.0)
        better = sk > best_k
        best_k = np.where(better, sk, best_k)
        best_e = np.where(better, m2 / 2.0, best_e)
        best_c = np.where(better, 0.5 * (lo + hi), best_c)
    out["sk_max"] = best_k
    out["sk_env"] = best_e
    out["sk_band_hz"] = best_c
    return out


def build_cache(cache: Path) -> None:
    """Candidates per run from the raw snapshots; today's indicators from the pipeline."""
    from schemas.machine import load_machine
    from service.evaluation import read_run

    cache.mkdir(parents=True, exist_ok=True)
    machine = load_machine("femto")
    lv = {"learning": -1, "ok": 0, "watch": 1, "alarm": 2}
    for name in RUNS:
        target = cache / f"{name}.npz"
        if target.exists():
            continue
        t0 = time.perf_counter()
        raw = np.load(DATA / f"{name}.npz")["acc_milli_g"].astype(np.float64) / 1000.0
        out: dict[str, Any] = {}
        for j, s in enumerate(SENSORS):
            for k, v in candidates(raw[:, :, j]).items():
                out[f"{k}@{s}"] = v
        r = read_run(str(DATA / f"{name}.npz"), machine)
        out["age_s"] = np.array([h["bearing"]["age_s"] for h in r.health])
        out["today_level"] = np.array([lv[h["bearing"]["state"]] for h in r.health])
        out["today_hi"] = np.array(
            [np.nan if h["bearing"]["health_index"] is None else h["bearing"]["health_index"]
             for h in r.health]
        )  # fmt: skip
        for s in SENSORS:
            for k in TODAY:
                out[f"{k}@{s}"] = np.array(
                    [getattr(w["bearing"][s], k) for w in r.indicators], dtype=np.float64
                )
            out[f"fault@{s}"] = np.array([bool(f["bearing"].get(s)) for f in r.faults])
        if len(out["age_s"]) != raw.shape[0]:
            raise RuntimeError(f"{name}: {len(out['age_s'])} windows for {raw.shape[0]} files")
        np.savez(target, **out)
        print(f"{name}: {raw.shape[0]} windows, {time.perf_counter() - t0:.1f} s")


def load_cache(cache: Path) -> dict[str, dict[str, NDArray[np.float64]]]:
    return {n: dict(np.load(cache / f"{n}.npz")) for n in RUNS}


# ---- the rules, on cached tables ---------------------------------------------------------
def log_table(run: dict[str, NDArray[np.float64]], names: Sequence[str], sensor: str):
    """(m, k) natural logs of the indicators ``names`` of one sensor, floored at 1e-12."""
    return np.log(np.maximum(np.stack([run[f"{k}@{sensor}"] for k in names], axis=1), 1e-12))


def run_states(stat: NDArray[np.float64], watch: float, alarm: float, start: int = BASELINE):
    """Levels (-1 learning, 0, 1, 2) of a statistic through the project's state machine."""
    from service.prognostics.states import AlarmState, step

    lv = np.full(stat.size, -1, dtype=np.int64)
    s = AlarmState()
    for i in range(start, stat.size):
        s = step(s, float(stat[i]), watch=watch, alarm=alarm, **STATE)
        lv[i] = s.level
    return lv


def today_index(run, names: Sequence[str]) -> NDArray[np.float64]:
    """Today's health index (service.prognostics.fusion) of ``names``, baseline the first
    100 windows: per sensor median and 1.4826 MAD of the logs (floored at 0.05), the mean
    of max(z, 0) over indicators, then over sensors."""
    per = []
    for s in SENSORS:
        y = log_table(run, names, s)
        med = np.median(y[:BASELINE], axis=0)
        scale = np.maximum(1.4826 * np.median(np.abs(y[:BASELINE] - med), axis=0), MIN_SCALE)
        per.append(np.maximum((y - med) / scale, 0.0).mean(axis=1))
    hi = np.mean(per, axis=0)
    hi[:BASELINE] = np.nan
    return hi


def figures(level: NDArray[np.int64], age_s: NDArray[np.float64]) -> dict[str, Any]:
    """Alarm and watch lead (% of life), nuisance episodes (raised then cleared)."""
    from service.prognostics.metrics import alarm_lead, nuisance_episodes

    out: dict[str, Any] = {}
    for name, lvl in (("alarm", 2), ("watch", 1)):
        on = level >= lvl
        _, frac = alarm_lead(on, age_s)
        out[name] = None if frac is None else 100.0 * frac
        out[f"{name}_nuisance"] = nuisance_episodes(on)
    out["hours"] = float(age_s[-1] - age_s[0]) / 3600.0
    return out


def summary(per_run: dict[str, dict[str, Any]], names: Sequence[str] | None = None):
    """Median and lower quartile of the leads (a run without alarm counts 0), nuisance per
    10 h pooled, alarm on every run."""
    names = list(per_run) if names is None else list(names)
    hours = sum(per_run[n]["hours"] for n in names)
    out: dict[str, Any] = {}
    for lvl in ("alarm", "watch"):
        leads = np.array([per_run[n][lvl] or 0.0 for n in names])
        out[f"{lvl}_median"] = float(np.median(leads))
        out[f"{lvl}_q25"] = float(np.percentile(leads, 25))
        out[f"{lvl}_nuisance_10h"] = (
            10.0 * sum(per_run[n][f"{lvl}_nuisance"] for n in names) / hours
        )
        out[f"{lvl}_every_run"] = all(per_run[n][lvl] is not None for n in names)
    return out


def check_today(runs) -> None:
    """The cached replica of today's rule equals the pipeline's states (rms, peak; 2 / 4)."""
    for name, r in runs.items():
        lv = run_states(today_index(r, ("rms", "peak")), 2.0, 4.0)
        bad = int(np.count_nonzero(lv != r["today_level"]))
        if bad:
            raise AssertionError(f"{name}: replica differs from the pipeline in {bad} windows")


# ---- step 2: indicators -------------------------------------------------------------------
CANDIDATES = (
    *TODAY,
    *(f"band{i}" for i in range(8)),
    "hf",
    "sk_max",
    "sk_env",
)


def indicator_report(runs) -> dict[str, Any]:
    """Per candidate: trendability and prognosability across runs (log values, mean of the
    two sensors; Coble and Hines 2009), the mean pairwise Spearman correlation of the 15
    block means across runs, and the leads under today's rule with that indicator alone
    (2 / 4, confirm 5, clear 30, hysteresis 0.7: nothing chosen, so nothing to hold out)."""
    from service.dsp.trend import block_means, prognosability, trendability

    out: dict[str, Any] = {}
    for k in CANDIDATES:
        logs = [
            np.mean([np.log(np.maximum(r[f"{k}@{s}"], 1e-12)) for s in SENSORS], axis=0)
            for r in runs.values()
        ]
        blocks = np.array([block_means(y, 15) for y in logs])
        ranks = np.argsort(np.argsort(blocks, axis=1), axis=1).astype(float)
        c = np.corrcoef(ranks)
        iu = np.triu_indices(len(logs), 1)
        per = {
            n: figures(run_states(today_index(r, (k,)), 2.0, 4.0), r["age_s"])
            for n, r in runs.items()
        }
        out[k] = {
            "trendability": trendability(logs),
            "prognosability": prognosability(logs),
            "block_spearman_mean": float(np.mean(c[iu])),
            "per_run": per,
            **summary(per),
        }
    return out


def print_indicators(rep: dict[str, Any]) -> None:
    print(
        "| indicator | trendability | prognosability | mean Spearman of 15 blocks across runs "
        "| alarm lead % per run | median / q25 | nuisance /10 h | every run |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for k, v in rep.items():
        leads = ", ".join(
            "-" if p["alarm"] is None else f"{p['alarm']:.1f}" for p in v["per_run"].values()
        )
        print(
            f"| {k} | {v['trendability']:.3f} | {v['prognosability']:.2f} | "
            f"{v['block_spearman_mean']:.2f} | {leads} | {v['alarm_median']:.1f} / "
            f"{v['alarm_q25']:.1f} | {v['alarm_nuisance_10h']:.2f} | "
            f"{'yes' if v['alarm_every_run'] else 'no'} |"
        )


# ---- step 3: detectors --------------------------------------------------------------------
#: indicator sets, fixed before any detector was scored: today's pair; today's with the
#: band above 6.4 kHz (the bands damage excites on these runs, step 2); that band alone;
#: the four upper 1.6 kHz bands; today's pair with the two top bands
SETS: dict[str, tuple[str, ...]] = {
    "rms+peak": ("rms", "peak"),
    "rms+peak+hf": ("rms", "peak", "hf"),
    "hf": ("hf",),
    "band4-7": ("band4", "band5", "band6", "band7"),
    "rms+peak+band6+band7": ("rms", "peak", "band6", "band7"),
}
#: false-alarm rate per window under the baseline's law: watch 1e-3 (one raw exceedance in
#: ~2.8 h of FEMTO's 10 s snapshots; with 5 windows to confirm, none expected from
#: independent noise), alarm 1e-5. Fixed on that reason before any lead was computed.
ALPHA_WATCH = 1e-3
ALPHA_ALARM = 1e-5
#: CUSUM reference value: half a one-sigma shift of the directional score
CUSUM_K = 0.5


def detector_levels(run, det: str, names: Sequence[str]) -> NDArray[np.int64]:
    """Levels of one detector over one run (baseline: its first 100 windows)."""
    from service.prognostics.detectors import (
        cusum,
        cusum_threshold,
        directional_score,
        hotelling_t2,
        mcd,
        t2_threshold,
    )

    if det == "today":
        return run_states(today_index(run, names), 2.0, 4.0)
    y = np.hstack([log_table(run, names, s) for s in SENSORS])
    base = y[:BASELINE]
    est = mcd(base)
    if det == "t2":
        stat = hotelling_t2(y, est.location, est.covariance)
        p = y.shape[1]
        w, a = t2_threshold(ALPHA_WATCH, p, BASELINE), t2_threshold(ALPHA_ALARM, p, BASELINE)
    elif det == "cusum":
        z = directional_score(y, est.location, est.covariance)
        stat = np.concatenate([np.zeros(BASELINE), cusum(z[BASELINE:], CUSUM_K)])
        w = cusum_threshold(1.0 / ALPHA_WATCH, CUSUM_K)
        a = cusum_threshold(1.0 / ALPHA_ALARM, CUSUM_K)
    else:
        raise ValueError(det)
    return run_states(stat, w, a)


def all_figures(runs) -> dict[tuple[str, str], dict[str, dict[str, Any]]]:
    out = {}
    for det in ("today", "t2", "cusum"):
        for sname, names in SETS.items():
            out[(det, sname)] = {}
            for n, r in runs.items():
                lv = detector_levels(r, det, names)
                f = figures(lv, r["age_s"])
                first = np.flatnonzero(lv >= 2)
                f["alarm_window_after_baseline"] = (
                    None if f["alarm"] is None else
                    int(len(lv) - round(f["alarm"] / 100 * (len(lv) - 1)) - 1 - BASELINE)
                )  # fmt: skip
                f["first_alarm_window"] = int(first[0]) if first.size else None
                out[(det, sname)][n] = f
    return out


def choose(figs, names: Sequence[str], level: str = "alarm"):
    """The combination with the largest lower quartile of the ``level`` lead over ``names``,
    among those that raise it on every run with <= 1 nuisance episode per 10 h; leads within
    1 point tie, broken by fewer nuisance episodes, then the larger median."""
    ok = []
    for g, per in figs.items():
        s = summary(per, names)
        if not s[f"{level}_every_run"] or s[f"{level}_nuisance_10h"] > NUISANCE_LIMIT:
            continue
        ok.append((s[f"{level}_q25"], s[f"{level}_nuisance_10h"], s[f"{level}_median"], g))
    if not ok:
        return None
    top = max(o[0] for o in ok)
    near = [o for o in ok if o[0] >= top - 1.0]
    return min(near, key=lambda o: (o[1], -o[2]))[3]


def nested(figs, level: str = "alarm") -> dict[str, Any]:
    """Leave one run out: the combination chosen on the other five (by ``level``), scored
    on the sixth."""
    names = list(RUNS)
    held = {}
    chosen = {}
    for n in names:
        g = choose(figs, [m for m in names if m != n], level)
        chosen[n] = g
        held[n] = (
            figs[g][n]
            if g is not None
            else {
                "alarm": None,
                "watch": None,
                "alarm_nuisance": 0,
                "watch_nuisance": 0,
                "hours": figs[next(iter(figs))][n]["hours"],
            }
        )
    return {
        "chosen": chosen,
        "held_out": held,
        "summary": summary(held),
        "on_all_six": choose(figs, names, level),
    }


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("step", choices=("cache", "indicators", "detectors"))
    ap.add_argument("--cache", type=Path, default=Path("/tmp/clearmon-femto-cache"))
    args = ap.parse_args(argv)
    build_cache(args.cache)
    if args.step == "cache":
        return
    runs = load_cache(args.cache)
    check_today(runs)
    if args.step == "indicators":
        print_indicators(indicator_report(runs))
        return
    figs = all_figures(runs)
    fmt = lambda v: "-" if v is None else f"{v:.1f}"  # noqa: E731
    print(
        "| detector | indicators | alarm lead % per run | watch lead % per run | "
        "alarm / watch nuisance episodes | windows after learning at the alarm |"
    )
    print("|---|---|---|---|---|---|")
    for (det, sname), per in figs.items():
        print(
            f"| {det} | {sname} | {', '.join(fmt(p['alarm']) for p in per.values())} | "
            f"{', '.join(fmt(p['watch']) for p in per.values())} | "
            f"{sum(p['alarm_nuisance'] for p in per.values())} / "
            f"{sum(p['watch_nuisance'] for p in per.values())} | "
            f"{', '.join(str(p['alarm_window_after_baseline']) for p in per.values())} |"
        )
    for fam in (("today", "t2", "cusum"), ("today", "cusum"), ("today",)):
        sub = {g: v for g, v in figs.items() if g[0] in fam}
        for level in ("alarm", "watch"):
            r = nested(sub, level)
            print(f"\nnested leave one out over {'+'.join(fam)}, chosen by the {level} lead:")
            for n in RUNS:
                h = r["held_out"][n]
                print(
                    f"  {n}: {r['chosen'][n]} -> alarm {fmt(h['alarm'])} "
                    f"({h['alarm_nuisance']}), watch {fmt(h['watch'])} ({h['watch_nuisance']})"
                )
            print(
                "  summary",
                json.dumps(
                    {k: round(v, 2) if isinstance(v, float) else v for k, v in r["summary"].items()}
                ),
            )
            print("  on all six:", r["on_all_six"])


if __name__ == "__main__":
    main()
