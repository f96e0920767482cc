"""The FEMTO learning runs rebuilt from ``tests/data/femto_learning_inputs.npz`` (the fused
indicators per window and sensor, written by ``python -m bench.femto_health_inputs``): the
health layer's inputs as the pipeline computed them, without the minutes of signal
processing. Indicators not stored are 0 in the rebuilt records (the health layer does not
read them)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the bench/ package
from bench.femto_health_inputs import BEARING, RUNS, SENSORS, load_runs
from schemas.machine import MachineConfig
from service.evaluation import RunData

__all__ = [
    "ALARM_LEAD_PCT",
    "BEARING",
    "INPUTS",
    "NUISANCE",
    "RUNS",
    "SENSORS",
    "WATCH_LEAD_PCT",
    "WATCH_NUISANCE",
    "femto_runs",
]

INPUTS = Path(__file__).resolve().parent / "data" / "femto_learning_inputs.npz"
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
    return load_runs(machine, INPUTS)
