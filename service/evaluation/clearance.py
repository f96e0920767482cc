"""A synthesized run's health answer against its true clearances (its ``ground_truth.json``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from schemas.machine import MachineConfig
from service.dsp.trend import spearman
from service.evaluation.runs import LEVEL, RunData, health_of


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
