"""Validation of the health answer on runs to failure: what ``clearmon evaluate`` computes.

Each PATH is one run (a FEMTO folder or learning ``.npz``, an IMS folder, a synthesized
dataset), read and analysed by :func:`service.batch.analyze_paths`, the code path of
``clearmon analyze`` and of the monitor. Each run ends at its end of life (its last window).

Per run, per indicator (per sensor) and for the health index: Eq. (30) monotonicity over all
windows and over 15 block means, rank monotonicity; across runs: trendability and
prognosability; the lead of the first alarm (and watch) that holds to the end; nuisance episodes
(raised, then cleared) per 10 h monitored, pooled over all runs; and RUL accuracy with the IEEE
PHM 2012 score by leave-one-run-out: for each run, priors are fitted on the other runs
(:func:`service.prognostics.fit.fit_priors`), frozen, and the run's health is recomputed from
its indicators with them; the RUL estimate at each truncation fraction of its life is scored
against the true remaining life. The fractions are those at which the challenge cut its 11
test runs (:data:`CHALLENGE_FRACTIONS`), plus :data:`EXTRA_FRACTIONS`. Priors are pooled over
the runs given (two runs per FEMTO condition are too few to fit a life distribution each); where
the machine has ``[health] operating_points``, the lives are pooled in equivalent time at the
first point (ISO 281, :mod:`service.prognostics.life`), else in plain time; the report groups
the scores by condition.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from schemas.machine import MachineConfig
from schemas.records import HEALTH_STATES, BearingIndicators
from service.batch import analyze_paths
from service.dsp.trend import PAPER_INSTANTS, monotonicity, prognosability, trendability
from service.health import MachineHealth
from service.prognostics.fit import RunHistory, fit_priors
from service.prognostics.life import equivalent_ages
from service.prognostics.metrics import (
    alarm_lead,
    nuisance_episodes,
    percent_error,
    phm2012_score,
)
from service.prognostics.params import Priors
from service.readers import femto_condition, run_name

log = logging.getLogger(__name__)

#: Fractions of life at which the IEEE PHM 2012 challenge truncated its 11 test runs: the
#: test files' counts over the full runs' (Bearing1_3 1802/2375, 1_4 1139/1173.9 from its
#: 339 s actual RUL, 1_5 2302/2463, 1_6 2302/2448, 1_7 1502/2259, 2_3 1202/1955,
#: 2_4 612/751, 2_5 2002/2311, 2_6 572/701, 2_7 172/230, 3_3 352/434), i.e. the elapsed
#: snapshots over elapsed plus actual RUL / 10 s of the challenge document's Table 3.
CHALLENGE_FRACTIONS: tuple[float, ...] = (
    0.759, 0.971, 0.935, 0.940, 0.665, 0.615, 0.815, 0.866, 0.816, 0.748, 0.811,
)  # fmt: skip
#: More truncation points, to see the estimate over the life.
EXTRA_FRACTIONS: tuple[float, ...] = (0.25, 0.5, 0.9, 0.98)
#: State to level: -1 learning, 0 ok, 1 watch, 2 alarm.
LEVEL = {s: i - 1 for i, s in enumerate(HEALTH_STATES)}
N_INSTANTS = PAPER_INSTANTS


@dataclass
class RunData:
    """One run's windows: indicators per sensor, faults and health per bearing."""

    name: str
    condition: int | None
    run_time_s: list[float] = field(default_factory=list)
    #: per window: the reference-shaft speed used (rpm)
    rpm: list[float | None] = field(default_factory=list)
    #: per window: bearing -> sensor -> indicators
    indicators: list[dict[str, dict[str, BearingIndicators]]] = field(default_factory=list)
    faults: list[dict[str, dict[str, str | None]]] = field(default_factory=list)
    health: list[dict[str, dict[str, Any]]] = field(default_factory=list)

    @property
    def hours(self) -> float:
        """Duration monitored (h)."""
        return (self.run_time_s[-1] - self.run_time_s[0]) / 3600.0 if self.run_time_s else 0.0


def read_run(
    path: str,
    machine: MachineConfig,
    *,
    rpm: float | None = None,
    progress: Callable[[int], None] | None = None,
) -> RunData:
    """Analyse one run (with the machine's priors) and keep what the evaluation needs."""
    name = run_name(path)
    cond = femto_condition(name)
    run = RunData(name, cond[0] if cond else None)
    last_t: float | None = None
    for row in analyze_paths([path], machine, rpm=rpm):
        t = row["run_time_s"]
        if t != last_t:
            run.run_time_s.append(t)
            run.rpm.append(row["rpm"])
            run.indicators.append({})
            run.faults.append({})
            run.health.append({})
            last_t = t
            if progress is not None:
                progress(1)
        for b, vals in row["bearings"].items():
            h = vals.pop("health", None)
            run.indicators[-1].setdefault(b, {})[row["sensor"]] = BearingIndicators(**vals)
            if h is not None:
                run.health[-1][b] = h
                run.faults[-1].setdefault(b, {})[row["sensor"]] = h["sensor_faults"].get(
                    row["sensor"]
                )
    return run


def health_of(
    run: RunData,
    machine: MachineConfig,
    priors: Priors | None,
    resets: dict[str, int] | None = None,
) -> list[dict[str, dict[str, Any]]]:
    """The run's health again (per window, per bearing), from its stored indicators, with
    other settings or priors; the run itself is not changed.

    ``resets`` maps a bearing to the window index before which it is reset (a replacement,
    as the engineer's reset call would do it in the running system).
    """
    mh = MachineHealth(machine, priors)
    out = []
    for i, (t, rpm, inds, faults) in enumerate(
        zip(run.run_time_s, run.rpm, run.indicators, run.faults, strict=True)
    ):
        for b, at in (resets or {}).items():
            if at == i and b in mh.trackers:
                mh.reset(b)
        out.append(
            {b: mh.update(b, t, s, faults.get(b), rpm).model_dump() for b, s in inds.items()}
        )
    return out


def _growth_at(level: np.ndarray, clear: np.ndarray, start: int, lvl: int) -> float | None:
    """Clearance growth (um) since ``start`` at the first window at ``lvl`` or above."""
    idx = np.flatnonzero(level[start:] >= lvl)
    return None if idx.size == 0 else float(clear[start + idx[0]] - clear[start])


def clearance_report(
    run: RunData,
    machine: MachineConfig,
    truth: dict[str, Any],
    *,
    growth_um: float = 10.0,
) -> dict[str, Any]:
    """The health answer against a synthesized run's true clearances.

    Parameters
    ----------
    run : RunData
        The analysed dataset (one window per record).
    machine : MachineConfig
        Its machine.
    truth : dict
        The dataset's ground truth (``ground_truth.json``: per record each bearing's clearance
        in um, each bearing's role, the replacements).
    growth_um : float
        The clearance growth (um) before which a wearing bearing should reach ``watch``.

    Returns
    -------
    dict
        Per bearing: role, clearance growth (um) at its first watch and first alarm (None if
        never), watch/alarm episodes, the final state, and the Spearman correlation of the
        health index, MSB-SE and envelope BPFO amplitude with the true clearance.
        Replaced bearings are reset at their replacement, as the engineer would.
    """
    from service.dsp.trend import spearman

    recs = truth["records"]
    if len(recs) != len(run.run_time_s):
        raise ValueError(
            f"{run.name}: {len(run.run_time_s)} windows for {len(recs)} records: the ground "
            "truth needs one window per record"
        )
    resets = {r["bearing"]: int(r["record"]) for r in truth.get("replacements", [])}
    health = health_of(run, machine, None, resets)
    out: dict[str, Any] = {}
    for b in machine.bearings:
        if not any(b.id in h for h in health):
            continue
        start = resets.get(b.id, 0)
        clear = np.array([r["clearance_um"][b.id] for r in recs])
        hs = [h[b.id] for h in health]
        level = np.array([LEVEL[h["state"]] for h in hs])
        w1 = _growth_at(level, clear, start, 1)
        w2 = _growth_at(level, clear, start, 2)
        c0 = clear[start]

        hi = np.array([np.nan if h["health_index"] is None else h["health_index"] for h in hs])
        ok = np.isfinite(hi) & (np.arange(len(hs)) >= start)
        corr: dict[str, float | None] = {}
        for name in ("health_index", "msb_se", "bpfo_envelope"):
            if name == "health_index":
                y = hi
            else:
                y = np.array(
                    [np.mean([getattr(v, name) for v in w[b.id].values()]) for w in run.indicators]
                )
            r = spearman(clear[ok], y[ok]) if ok.sum() > 2 else float("nan")
            corr[name] = None if not np.isfinite(r) else float(r)
        out[b.id] = {
            "role": truth["bearings"].get(b.id, "wearing"),
            "clearance_growth_um": float(clear[-1] - c0),
            "growth_at_first_watch_um": w1,
            "growth_at_first_alarm_um": w2,
            f"watch_within_{growth_um:g}_um": w1 is not None and w1 <= growth_um,
            "watch_episodes": int(np.count_nonzero(np.diff((level >= 1).astype(int)) == 1)),
            "alarm_episodes": int(np.count_nonzero(np.diff((level >= 2).astype(int)) == 1)),
            "final_state": hs[-1]["state"],
            "spearman_with_clearance": corr,
        }
    return out


def history(
    run: RunData,
    bearing: str,
    health: list[dict[str, dict[str, Any]]] | None = None,
    machine: MachineConfig | None = None,
) -> RunHistory:
    """The tracker's history of one bearing over a run (its own health, or ``health``), with
    equivalent ages where the ``machine`` has operating points."""
    windows = run.health if health is None else health
    hs = [h[bearing] for h in windows]
    age = np.array([h["age_s"] for h in hs])
    eq = None
    if machine is not None and machine.health.operating_points:
        rpm = [r for r, h in zip(run.rpm, windows, strict=True) if bearing in h]
        eq = equivalent_ages(
            age,
            rpm,
            [(float(n), float(p)) for n, p in machine.health.operating_points],
            machine.health.load_life_exponent,
        )
    return RunHistory(
        run.name,
        age,
        np.array([np.nan if h["health_index"] is None else h["health_index"] for h in hs]),
        np.array([LEVEL[h["state"]] for h in hs]),
        np.array([np.nan if h["onset_s"] is None else h["onset_s"] for h in hs]),
        eq,
    )


def _fit(hists: Sequence[RunHistory], machine: MachineConfig, source: str | None) -> Priors:
    return fit_priors(
        hists,
        source=source,
        operating_points=[(float(n), float(p)) for n, p in machine.health.operating_points],
        load_exponent=machine.health.load_life_exponent,
    )


def _series(run: RunData, bearing: str) -> dict[str, np.ndarray]:
    out: dict[str, list[float]] = {}
    for inds in run.indicators:
        for s, ind in inds.get(bearing, {}).items():
            for k, v in ind.model_dump().items():
                if v is not None:
                    out.setdefault(f"{k}@{s}", []).append(float(v))
    hi = [h[bearing]["health_index"] for h in run.health if bearing in h]
    out["health_index"] = [v for v in hi if v is not None]
    return {k: np.asarray(v) for k, v in out.items() if len(v) >= 2}


def evaluate_runs(
    runs: Sequence[RunData],
    machine: MachineConfig,
    *,
    bearing: str | None = None,
    fractions: Sequence[float] = CHALLENGE_FRACTIONS + EXTRA_FRACTIONS,
) -> dict[str, Any]:
    """The evaluation report of runs to failure (see the module docstring).

    Parameters
    ----------
    runs : sequence of RunData
        The runs, analysed by :func:`read_run` with the machine's own priors.
    machine : MachineConfig
        The machine (its ``[health]`` settings are used; its priors only for the alarm
        figures, which do not depend on them).
    bearing : str, optional
        The bearing that failed (default: the machine's first bearing).
    fractions : sequence of float
        Truncation fractions of life for the RUL scores.

    Returns
    -------
    dict
        JSON-able report.
    """
    b = bearing or machine.bearings[0].id
    hours = sum(r.hours for r in runs)
    per_run: list[dict[str, Any]] = []
    series = {r.name: _series(r, b) for r in runs}
    nuis = {"alarm": 0, "watch": 0}
    for r in runs:
        h = history(r, b)
        entry: dict[str, Any] = {"run": r.name, "condition": r.condition, "hours": r.hours}
        for lvl_name, lvl in (("alarm", 2), ("watch", 1)):
            on = h.level >= lvl
            lead_s, frac = alarm_lead(on, h.age_s)
            n = nuisance_episodes(on)
            nuis[lvl_name] += n
            entry[lvl_name] = {
                "lead_h": None if lead_s is None else lead_s / 3600.0,
                "lead_pct": None if frac is None else 100.0 * frac,
                "nuisance_episodes": n,
            }
        entry["sensor_fault_windows"] = int(
            sum(1 for f in r.faults if any(v for v in f.get(b, {}).values()))
        )
        entry["indicators"] = {
            k: {
                "monotonicity": monotonicity(y, "sign"),
                "monotonicity_15": monotonicity(y, "sign", instants=N_INSTANTS),
                "rank_monotonicity": monotonicity(y, "rank"),
            }
            for k, y in series[r.name].items()
        }
        per_run.append(entry)
    names = sorted({k for s in series.values() for k in s})
    across: dict[str, Any] = {}
    for k in names:
        ys = [series[r.name][k] for r in runs if k in series[r.name]]
        if len(ys) >= 2:
            logs = [np.log(np.maximum(y, 1e-12)) for y in ys]
            across[k] = {"trendability": trendability(logs), "prognosability": prognosability(logs)}
    rul = _leave_one_out(runs, machine, b, fractions) if len(runs) >= 3 else None
    leads = [e["alarm"]["lead_pct"] for e in per_run]
    summary = {
        "runs": len(runs),
        "hours": hours,
        "alarm_on_every_run": all(v is not None for v in leads),
        "median_alarm_lead_pct": float(np.median([v if v is not None else 0.0 for v in leads])),
        "median_watch_lead_pct": float(np.median([e["watch"]["lead_pct"] or 0.0 for e in per_run])),
        "nuisance_alarm_per_10h": 10.0 * nuis["alarm"] / hours if hours > 0 else None,
        "nuisance_watch_per_10h": 10.0 * nuis["watch"] / hours if hours > 0 else None,
        "mean_phm2012_score": None if rul is None else rul["mean_score_challenge_fractions"],
    }
    return {"bearing": b, "summary": summary, "runs": per_run, "across_runs": across, "rul": rul}


def _leave_one_out(
    runs: Sequence[RunData], machine: MachineConfig, b: str, fractions: Sequence[float]
) -> dict[str, Any]:
    hist = {r.name: history(r, b, machine=machine) for r in runs}
    rows = []
    for r in runs:
        others = [hist[o.name] for o in runs if o.name != r.name]
        priors = _fit(others, machine, f"leave-one-out: all runs but {r.name}")
        h = [w[b] for w in health_of(r, machine, priors)]
        age = np.array([w["age_s"] for w in h])
        life = float(age[-1])
        for f in fractions:
            i = round(f * (len(h) - 1))
            e = h[i]
            actual = life - float(age[i])
            if not actual > 0 or e["rul_s"] is None:
                continue
            er = percent_error(actual, e["rul_s"])
            rows.append(
                {
                    "run": r.name,
                    "condition": r.condition,
                    "fraction": f,
                    "challenge": f in CHALLENGE_FRACTIONS,
                    "actual_rul_s": actual,
                    "rul_s": e["rul_s"],
                    "rul_low_s": e["rul_low_s"],
                    "rul_high_s": e["rul_high_s"],
                    "rul_source": e["rul_source"],
                    "state": e["state"],
                    "percent_error": er,
                    "score": phm2012_score(er),
                    "in_band": bool(e["rul_low_s"] <= actual <= e["rul_high_s"]),
                }
            )
    ch = [x["score"] for x in rows if x["challenge"]]
    by_cond: dict[str, float] = {}
    for c in sorted({x["condition"] for x in rows}, key=str):
        sc = [x["score"] for x in rows if x["challenge"] and x["condition"] == c]
        if sc:
            by_cond[str(c)] = float(np.mean(sc))
    return {
        "protocol": "leave one run out: priors fitted on the other runs, frozen, then the run's "
        "health recomputed causally; RUL at each fraction of its life",
        "mean_score_challenge_fractions": float(np.mean(ch)) if ch else None,
        "mean_score_by_condition": by_cond,
        "band_coverage": float(np.mean([x["in_band"] for x in rows])) if rows else None,
        "estimates": rows,
    }


def fit_machine_priors(runs: Sequence[RunData], machine: MachineConfig, bearing: str) -> Priors:
    """Priors from all the runs (to freeze into a machine's ``[health]`` section); lives in
    equivalent time at the machine's first operating point, if it has any."""
    return _fit([history(r, bearing, machine=machine) for r in runs], machine, None)


def score_truncated(
    runs: Sequence[RunData],
    actual_rul_s: dict[str, float],
    machine: MachineConfig,
    bearing: str,
    priors: Priors | None = None,
    priors_source: str = "the machine's [health] section",
) -> dict[str, Any]:
    """The challenge's own scoring of truncated runs: one RUL estimate at the last window of
    each run, against its actual remaining life.

    Parameters
    ----------
    runs : sequence of RunData
        Truncated runs (monitoring stopped before failure).
    actual_rul_s : dict
        Run name to its actual remaining life after the last window (s).
    machine : MachineConfig
        The machine (its ``[health]`` settings; its priors unless ``priors`` is given).
    bearing : str
        The bearing scored.
    priors : Priors, optional
        Frozen priors (e.g. fitted on runs to failure given in the same call).
    priors_source : str
        Where the priors come from, for the report.

    Returns
    -------
    dict
        JSON-able: per run the estimate, band, source, state, percent error and score (0 when
        there is no estimate yet: the baseline still learning), the mean score overall and by
        condition, and how often the actual RUL lies inside the 10-90 % band.
    """
    rows = []
    for r in runs:
        h = health_of(r, machine, priors)[-1][bearing]
        actual = float(actual_rul_s[r.name])
        est = h["rul_s"]
        er = None if est is None else percent_error(actual, est)
        rows.append(
            {
                "run": r.name,
                "condition": r.condition,
                "monitored_s": float(h["age_s"]),
                "actual_rul_s": actual,
                "rul_s": est,
                "rul_low_s": h["rul_low_s"],
                "rul_high_s": h["rul_high_s"],
                "rul_source": h["rul_source"],
                "state": h["state"],
                "percent_error": er,
                "score": 0.0 if er is None else phm2012_score(er),
                "in_band": est is not None and h["rul_low_s"] <= actual <= h["rul_high_s"],
            }
        )
    by_cond: dict[str, float] = {}
    for c in sorted({x["condition"] for x in rows}, key=str):
        by_cond[str(c)] = float(np.mean([x["score"] for x in rows if x["condition"] == c]))
    return {
        "protocol": "the estimate at each truncated run's last window against its actual RUL "
        f"(IEEE PHM 2012 score); priors: {priors_source}, frozen",
        "mean_score": float(np.mean([x["score"] for x in rows])) if rows else None,
        "mean_score_by_condition": by_cond,
        "band_coverage": float(np.mean([x["in_band"] for x in rows])) if rows else None,
        "estimates": rows,
    }


def priors_toml(priors: Priors) -> str:
    """The ``[health]`` keys that carry learned priors (hours), for a machine TOML."""
    d = priors.degradation
    sd_a = d.cov[0][0] ** 0.5
    sd_b = d.cov[1][1] ** 0.5
    corr = d.cov[0][1] / (sd_a * sd_b) if sd_a > 0 and sd_b > 0 else 0.0
    lines = [
        f"life_scale_h = {priors.life.scale_s / 3600.0:.6g}",
        f"weibull_shape = {priors.life.shape:.6g}",
        f"failure_health_index = {float(np.exp(d.failure_log_hi)):.6g}",
        f"onset_log_hi = {d.mean[0]:.6g}",
        f"onset_log_hi_sd = {sd_a:.6g}",
        f"degradation_rate_per_h = {max(d.mean[1], 1e-12) * 3600.0:.6g}",
        f"degradation_rate_sd_per_h = {sd_b * 3600.0:.6g}",
        f"degradation_rate_ab_corr = {max(min(corr, 0.99), -0.99):.6g}",
        f"model_noise_sd = {d.noise_var**0.5:.6g}",
        *(
            [
                f"onset_life_scale_h = {priors.after_onset.scale_s / 3600.0:.6g}",
                f"onset_life_shape = {priors.after_onset.shape:.6g}",
            ]
            if priors.after_onset is not None
            else []
        ),
        *(
            [
                f"alarm_life_scale_h = {priors.after_alarm.scale_s / 3600.0:.6g}",
                f"alarm_life_shape = {priors.after_alarm.shape:.6g}",
            ]
            if priors.after_alarm is not None
            else []
        ),
        f'priors_source = "{d.source}"',
    ]
    return "\n".join(lines) + "\n"


#: The grid of state settings the defaults were chosen from (docs/health.md): indicator sets,
#: (watch, alarm) levels and confirmation windows; clear 30, hysteresis 0.7, baseline 100.
TUNING_GRID: dict[str, tuple[Any, ...]] = {
    "indicators": (
        ("rms", "peak", "bpfo_envelope", "msb_se"),
        ("rms", "peak", "bpfo_envelope", "msb_se", "kurtosis"),
        ("rms", "peak"),
        ("rms", "bpfo_envelope", "msb_se", "velocity_rms"),
    ),
    "levels": ((2.0, 4.0), (2.5, 5.0), (3.0, 6.0)),
    "confirm": (3, 5),
}
#: Nuisance alarm episodes per 10 h allowed on the training runs (the goal).
MAX_NUISANCE_PER_10H = 1.0
#: Median leads closer than this (percentage points) are a tie, broken by fewer nuisances.
LEAD_TIE_PCT = 1.0


def _alarm_figures(
    run: RunData, b: str, health: list[dict[str, dict[str, Any]]]
) -> tuple[float | None, int, float]:
    h = history(run, b, health)
    on = h.level >= 2
    _, frac = alarm_lead(on, h.age_s)
    return (None if frac is None else 100.0 * frac), nuisance_episodes(on), run.hours


def select_states(
    figures: dict[Any, dict[str, tuple[float | None, int, float]]], names: Sequence[str]
) -> Any:
    """The setting with the largest median alarm lead over the runs ``names``, among those that
    alarm on every run and make at most :data:`MAX_NUISANCE_PER_10H` nuisance episodes per
    10 h; leads within :data:`LEAD_TIE_PCT` tie, broken by fewer nuisance episodes.

    Returns None if no setting qualifies.
    """
    ok = []
    for g, per in figures.items():
        leads = [per[n][0] for n in names]
        hours = sum(per[n][2] for n in names)
        nuis = sum(per[n][1] for n in names)
        if any(v is None for v in leads) or 10.0 * nuis / hours > MAX_NUISANCE_PER_10H:
            continue
        ok.append((float(np.median(leads)), nuis, g))
    if not ok:
        return None
    top = max(m for m, _, _ in ok)
    near = [(n, -m, g) for m, n, g in ok if m >= top - LEAD_TIE_PCT]
    return min(near, key=lambda x: (x[0], x[1]))[2]


def tune_states(runs: Sequence[RunData], machine: MachineConfig, bearing: str) -> dict[str, Any]:
    """Leave-one-run-out choice of the state settings over :data:`TUNING_GRID`.

    For each run, the setting is selected on the other runs (:func:`select_states`), frozen,
    and the run is scored with it; the report gives the held-out figures and the setting the
    rule picks on all the runs (the one to freeze as the default).
    """
    import itertools

    figures: dict[Any, dict[str, tuple[float | None, int, float]]] = {}
    for inds, (w, a), conf in itertools.product(*TUNING_GRID.values()):
        cfg = machine.health.model_copy(
            update={"indicators": list(inds), "watch": w, "alarm": a, "confirm": conf}
        )
        m = machine.model_copy(update={"health": cfg})
        figures[(inds, w, a, conf)] = {}
        for r in runs:
            figures[(inds, w, a, conf)][r.name] = _alarm_figures(r, bearing, health_of(r, m, None))
    names = [r.name for r in runs]
    held = []
    for r in runs:
        g = select_states(figures, [n for n in names if n != r.name])
        lead, nuis, hours = figures[g][r.name] if g is not None else (None, 0, r.hours)
        held.append({"run": r.name, "selected": _setting(g), "lead_pct": lead,
                     "nuisance_episodes": nuis, "hours": hours})  # fmt: skip
    hours = sum(x["hours"] for x in held)
    leads = [x["lead_pct"] for x in held]
    best = select_states(figures, names)
    return {
        "protocol": "leave one run out: state settings selected on the other runs by the rule "
        "(largest median alarm lead; every run alarms; <= 1 nuisance episode per 10 h; "
        f"ties within {LEAD_TIE_PCT} point: fewer nuisance), frozen, scored on the run",
        "held_out": held,
        "held_out_median_lead_pct": float(np.median([v if v is not None else 0.0 for v in leads])),
        "held_out_alarm_on_every_run": all(v is not None for v in leads),
        "held_out_nuisance_per_10h": 10.0 * sum(x["nuisance_episodes"] for x in held) / hours,
        "selected_on_all_runs": _setting(best),
        "grid": [
            {
                **_setting(g),
                "median_lead_pct": float(np.median([v[0] or 0.0 for v in per.values()])),
                "nuisance_per_10h": 10.0
                * sum(v[1] for v in per.values())
                / sum(v[2] for v in per.values()),
                "alarm_on_every_run": all(v[0] is not None for v in per.values()),
            }
            for g, per in figures.items()
        ],
    }


def _setting(g: Any) -> dict[str, Any]:
    if g is None:
        return {}
    inds, w, a, conf = g
    return {"indicators": list(inds), "watch": w, "alarm": a, "confirm": conf}
