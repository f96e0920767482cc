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

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from schemas.machine import MachineConfig
from service.dsp.trend import PAPER_INSTANTS, monotonicity, prognosability, trendability
from service.evaluation.runs import RunData, health_of, history, rul_history
from service.health import health_priors
from service.prognostics.fit import RunHistory, fit_band_scale, fit_priors
from service.prognostics.metrics import (
    alarm_lead,
    nuisance_episodes,
    percent_error,
    phm2012_score,
)
from service.prognostics.params import Priors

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
N_INSTANTS = PAPER_INSTANTS


def _fit(hists: Sequence[RunHistory], machine: MachineConfig, source: str | None) -> Priors:
    return fit_priors(
        hists,
        source=source,
        operating_points=[(float(n), float(p)) for n, p in machine.health.operating_points],
        load_exponent=machine.health.load_life_exponent,
        # a configured failure criterion is not learned: fitted priors keep the machine's
        indicator_failure=health_priors(machine.health).indicator_failure,
        # the onset ages' Weibull only where the machine's RUL while ok reads it
        before_onset=machine.health.rul_while_ok == "onset_then_episode",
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


def fold_priors(runs: Sequence[RunData], machine: MachineConfig, bearing: str) -> dict[str, Priors]:
    """The leave-one-out folds' priors: for each run, the priors fitted on all the others
    (what :func:`evaluate_runs` scores that run with); lives in equivalent time where the
    machine has operating points, the machine's configured failure criterion kept; fitted on
    the index the RUL follows (:func:`~service.evaluation.runs.rul_history`)."""
    hist = {r.name: rul_history(r, bearing, machine) for r in runs}
    return {
        r.name: _fit(
            [hist[o.name] for o in runs if o.name != r.name],
            machine,
            f"leave-one-out: all runs but {r.name}",
        )
        for r in runs
    }


def run_estimates(
    r: RunData, machine: MachineConfig, b: str, priors: Priors, fractions: Sequence[float]
) -> list[dict[str, Any]]:
    """The run's RUL estimates at each fraction of its life, with ``priors``."""
    h = [w[b] for w in health_of(r, machine, priors)]
    age = np.array([w["age_s"] for w in h])
    life = float(age[-1])
    rows = []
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
    return rows


def band_scale(
    runs: Sequence[RunData], machine: MachineConfig, bearing: str, fractions: Sequence[float]
) -> float:
    """The RUL band's calibration on ``runs``: :func:`~service.prognostics.fit.fit_band_scale`
    of their leave-one-out estimates at ``fractions`` (each run's with priors fitted on the
    others), so that 80 % of them hold their actual RUL. The band is calibrated about the
    median, whatever quantile the machine answers with (``[health] rul_quantile``)."""
    if machine.health.rul_quantile != 0.5:
        health = machine.health.model_copy(update={"rul_quantile": 0.5})
        machine = machine.model_copy(update={"health": health})
    folds = fold_priors(runs, machine, bearing)
    rows = [x for r in runs for x in run_estimates(r, machine, bearing, folds[r.name], fractions)]
    return fit_band_scale(
        [(x["rul_low_s"], x["rul_s"], x["rul_high_s"], x["actual_rul_s"]) for x in rows]
    )


def _leave_one_out(
    runs: Sequence[RunData], machine: MachineConfig, b: str, fractions: Sequence[float]
) -> dict[str, Any]:
    folds = fold_priors(runs, machine, b)
    rows = []
    scales: dict[str, float] = {}
    for r in runs:
        others = [o for o in runs if o.name != r.name]
        # nested: the band's calibration comes from the other runs' own leave one out
        scales[r.name] = band_scale(others, machine, b, fractions) if len(others) >= 3 else 1.0
        priors = dataclasses.replace(folds[r.name], rul_band_scale=scales[r.name])
        rows += run_estimates(r, machine, b, priors, fractions)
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
        "band_scale": scales,
        "estimates": rows,
    }


def fit_machine_priors(
    runs: Sequence[RunData],
    machine: MachineConfig,
    bearing: str,
    fractions: Sequence[float] = CHALLENGE_FRACTIONS + EXTRA_FRACTIONS,
) -> Priors:
    """Priors from all the runs (to freeze into a machine's ``[health]`` section); lives in
    equivalent time at the machine's first operating point, if it has any; the RUL band's
    calibration from the runs' leave-one-out estimates at ``fractions`` (three runs or
    more; else 1)."""
    priors = _fit([rul_history(r, bearing, machine) for r in runs], machine, None)
    c = band_scale(runs, machine, bearing, fractions) if len(runs) >= 3 else 1.0
    return dataclasses.replace(priors, rul_band_scale=c)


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
        *(
            [
                f"onset_age_scale_h = {priors.before_onset.scale_s / 3600.0:.6g}",
                f"onset_age_shape = {priors.before_onset.shape:.6g}",
            ]
            if priors.before_onset is not None
            else []
        ),
        f"rul_band_scale = {priors.rul_band_scale:.6g}",
        f'priors_source = "{d.source}"',
    ]
    return "\n".join(lines) + "\n"
