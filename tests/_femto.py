"""The FEMTO learning runs rebuilt from ``tests/data/femto_learning_inputs.npz`` (the fused
indicators per window and sensor, written by ``python -m bench.femto_health_inputs``): the
health layer's inputs as the pipeline computed them, without the minutes of signal
processing. Indicators not stored are 0 in the rebuilt records (the health layer does not
read them)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from schemas.machine import MachineConfig
from schemas.records import INDICATOR_NAMES, BearingIndicators
from service.evaluation import RunData, health_of
from service.readers import femto_condition

INPUTS = Path(__file__).resolve().parent / "data" / "femto_learning_inputs.npz"
RUNS = ("Bearing1_1", "Bearing1_2", "Bearing2_1", "Bearing2_2", "Bearing3_1", "Bearing3_2")
SENSORS = ("horiz", "vert")
BEARING = "bearing"
#: The femto preset's alarm and watch leads (% of life) and alarm nuisance episodes per run
#: (fusing ``hf_energy``, confirm 3),
#: in RUNS order (golden: ``clearmon evaluate ../shared/data/femto/learning/*.npz --json``).
ALARM_LEAD_PCT = (49.2, 83.3, 86.5, 77.8, 3.7, 12.3)
WATCH_LEAD_PCT = (50.2, 83.3, 87.3, 78.5, 53.3, 91.7)
NUISANCE = (0, 0, 0, 0, 0, 0)
#: Watch nuisance episodes per run (two on Bearing1_1).
WATCH_NUISANCE = (2, 0, 0, 0, 0, 0)


def femto_runs(machine: MachineConfig) -> list[RunData]:
    """The six runs, their health computed with ``machine``'s ``[health]`` and priors."""
    z = np.load(INPUTS)
    stored = sorted({k.split("/")[2] for k in z.files if k.count("/") == 2})
    runs = []
    for name in RUNS:
        cond = femto_condition(name)
        run = RunData(name, cond[0] if cond else None)
        run.run_time_s = [float(t) for t in z[f"{name}/run_time_s"]]
        run.rpm = [float(r) for r in z[f"{name}/rpm"]]
        cols = {(s, k): z[f"{name}/{s}/{k}"] for s in SENSORS for k in stored}
        for i in range(len(run.run_time_s)):
            per = {}
            for s in SENSORS:
                vals = {k: 0.0 for k in INDICATOR_NAMES}
                vals.update({k: float(cols[s, k][i]) for k in stored})
                per[s] = BearingIndicators(**vals)
            run.indicators.append({BEARING: per})
            run.faults.append({BEARING: {s: None for s in SENSORS}})
        run.health = health_of(run, machine, None)
        runs.append(run)
    return runs
