"""How the femto preset's warnings depend on the baseline's length: a sensitivity check.

The baseline (``[health] baseline_windows``, 100 windows: 1000 s of FEMTO's snapshots every
10 s) was held at 100 in every grid of docs/health.md, never tuned, and is not chosen here. On
three of the six learning runs (Bearing1_2, 2_1, 2_2) the high band's alarm comes 23-77 windows
after the baseline and holds to the end, a lead of 78-87 % of the life; the high band also
rises through the first 20-30 % of every run (a run-in). If those early alarms are the run-in
measured against a baseline taken inside it, a longer baseline moves them later; if they are a
departure the bearing keeps, they stay. This script prints, for baselines of 50, 100, 200 and
300 windows (the last is 58 % of Bearing3_1's 515), the alarm and watch lead of each run (% of
life, the first alarm that holds to the end), the windows between the end of learning and that
alarm, and the nuisance episodes, with the preset otherwise as it is. It chooses nothing: the
figures say how much of the lead rests on where the baseline sits.

Run from the repository root (seconds, from the stored inputs)::

    .venv/bin/python -m bench.femto_baseline
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench.femto_health_inputs import BEARING, load_runs
from schemas.machine import MachineConfig, load_machine
from service.evaluation.runs import history
from service.prognostics.metrics import alarm_lead, nuisance_episodes

BASELINES = (50, 100, 200, 300)


def with_baseline(machine: MachineConfig, windows: int) -> MachineConfig:
    """``machine`` with ``[health] baseline_windows`` set to ``windows``."""
    health = machine.health.model_copy(update={"baseline_windows": windows})
    return machine.model_copy(update={"health": health})


def figures(machine: MachineConfig) -> list[dict[str, Any]]:
    """Per run: the alarm and watch lead (% of life), the windows from the end of learning
    to the alarm that holds, and the nuisance episodes of each level."""
    out = []
    for r in load_runs(machine):
        h = history(r, BEARING)
        row: dict[str, Any] = {"run": r.name, "windows": len(h.level)}
        learned = int(np.argmax(h.level >= 0)) if np.any(h.level >= 0) else len(h.level)
        for name, lvl in (("alarm", 2), ("watch", 1)):
            on = h.level >= lvl
            _, frac = alarm_lead(on, h.age_s)
            row[name] = None if frac is None else 100.0 * frac
            row[f"{name}_nuisance"] = nuisance_episodes(on)
            if name == "alarm":
                held = np.flatnonzero(~on)
                start = int(held[-1]) + 1 if held.size else 0
                row["after_learning"] = start - learned if frac is not None else None
        out.append(row)
    return out


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


def main() -> None:
    """Print the table of each baseline length."""
    base = load_machine("femto")
    for n in BASELINES:
        rows = figures(with_baseline(base, n))
        leads = [r["alarm"] or 0.0 for r in rows]
        watch = [r["watch"] or 0.0 for r in rows]
        print(
            f"baseline {n} windows: alarm "
            + ", ".join(_pct(r["alarm"]) for r in rows)
            + f" (median {np.median(leads):.1f}, q25 {np.percentile(leads, 25):.1f}); "
            + "windows after learning "
            + ", ".join(str(r["after_learning"]) for r in rows)
            + f"; nuisance alarm {sum(r['alarm_nuisance'] for r in rows)}; watch "
            + ", ".join(_pct(r["watch"]) for r in rows)
            + f" (median {np.median(watch):.1f}); nuisance watch "
            + str(sum(r["watch_nuisance"] for r in rows))
        )


if __name__ == "__main__":
    main()
