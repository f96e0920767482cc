"""The leave-one-run-out choice of the state settings (indicators, watch and alarm levels,
confirmation) over :data:`TUNING_GRID`, by the rule of :func:`select_states`."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np

from schemas.machine import MachineConfig
from service.evaluation.runs import RunData, health_of, history
from service.prognostics.metrics import alarm_lead, nuisance_episodes

#: The grid of state settings the defaults were chosen from (docs/health.md): indicator sets,
#: (watch, alarm) levels and confirmation windows; clear 30, hysteresis 0.7, baseline 100.
TUNING_GRID: dict[str, tuple[Any, ...]] = {
    "indicators": (
        ("rms", "peak", "bpfo_envelope", "msb_se"),
        ("rms", "peak", "bpfo_envelope", "msb_se", "kurtosis"),
        ("rms", "peak"),
        ("rms", "bpfo_envelope", "msb_se", "velocity_rms"),
        ("hf_energy",),
        ("rms", "peak", "hf_energy"),
    ),
    "levels": ((2.0, 4.0), (2.5, 5.0), (3.0, 6.0)),
    "confirm": (3, 5),
}
#: Nuisance alarm episodes per 10 h allowed on the training runs (the goal).
MAX_NUISANCE_PER_10H = 1.0
#: Median leads closer than this (percentage points) are a tie, broken by fewer nuisances.
LEAD_TIE_PCT = 1.0
#: Statistics of the leads over the training runs a rule may maximise: the median (the rule
#: the first defaults were chosen by) and the lower quartile (``q25``: it does not reward a
#: setting that suits half the runs; the criterion of the nested leave one out).
LEAD_STATISTICS: dict[str, Any] = {
    "median": np.median,
    "q25": lambda x: np.percentile(x, 25.0),
}


def _alarm_figures(
    run: RunData, b: str, health: list[dict[str, dict[str, Any]]]
) -> tuple[float | None, int, float]:
    h = history(run, b, health)
    on = h.level >= 2
    _, frac = alarm_lead(on, h.age_s)
    return (None if frac is None else 100.0 * frac), nuisance_episodes(on), run.hours


def select_states(
    figures: dict[Any, dict[str, tuple[float | None, int, float]]],
    names: Sequence[str],
    statistic: str = "median",
) -> Any:
    """The setting with the largest median (or ``statistic``: a key of
    :data:`LEAD_STATISTICS`) alarm lead over the runs ``names``, among those that alarm on
    every run and make at most :data:`MAX_NUISANCE_PER_10H` nuisance episodes per 10 h; leads
    within :data:`LEAD_TIE_PCT` tie, broken by fewer nuisance episodes.

    Returns None if no setting qualifies.
    """
    stat = LEAD_STATISTICS[statistic]
    ok = []
    for g, per in figures.items():
        leads = [v for n in names if (v := per[n][0]) is not None]
        hours = sum(per[n][2] for n in names)
        nuis = sum(per[n][1] for n in names)
        if len(leads) < len(names) or 10.0 * nuis / hours > MAX_NUISANCE_PER_10H:
            continue
        ok.append((float(stat(leads)), nuis, g))
    if not ok:
        return None
    top = max(m for m, _, _ in ok)
    near = [(n, -m, g) for m, n, g in ok if m >= top - LEAD_TIE_PCT]
    return min(near, key=lambda x: (x[0], x[1]))[2]


def tune_states(
    runs: Sequence[RunData], machine: MachineConfig, bearing: str, statistic: str = "median"
) -> dict[str, Any]:
    """Leave-one-run-out choice of the state settings over :data:`TUNING_GRID`.

    For each run, the setting is selected on the other runs (:func:`select_states` with
    ``statistic``, a key of :data:`LEAD_STATISTICS`), frozen, and the run is scored with it;
    the report gives the held-out figures and the setting the rule picks on all the runs (the
    one to freeze as the default).
    """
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
    held: list[dict[str, Any]] = []
    for r in runs:
        g = select_states(figures, [n for n in names if n != r.name], statistic)
        lead, nuis, hours = figures[g][r.name] if g is not None else (None, 0, r.hours)
        held.append({"run": r.name, "selected": _setting(g), "lead_pct": lead,
                     "nuisance_episodes": nuis, "hours": hours})  # fmt: skip
    hours = sum(x["hours"] for x in held)
    leads = [x["lead_pct"] for x in held]
    best = select_states(figures, names, statistic)
    return {
        "protocol": "leave one run out: state settings selected on the other runs by the rule "
        f"(largest {statistic} alarm lead; every run alarms; <= 1 nuisance episode per 10 h; "
        f"ties within {LEAD_TIE_PCT} point: fewer nuisance), frozen, scored on the run",
        "held_out": held,
        "held_out_median_lead_pct": float(np.median([v if v is not None else 0.0 for v in leads])),
        "held_out_q25_lead_pct": float(
            np.percentile([v if v is not None else 0.0 for v in leads], 25.0)
        ),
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
