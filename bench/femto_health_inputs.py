"""The FEMTO learning runs' health inputs, stored small for fast tests.

Writes ``tests/data/femto_learning_inputs.npz``: for each of the six learning runs, the run
time and speed of every window and, per sensor, the indicators the health layer may fuse
(:data:`STORED`), as ``clearmon analyze``'s code path (:func:`service.evaluation.read_run`)
computes them. Every other indicator of a record is left out (the tests rebuild records with
them at 0; the health layer reads only the fused indicators). The tests that read the file
(``tests/test_femto_health.py``) recompute the health, the fitted priors and the
leave-one-out figures from it in seconds instead of minutes; :func:`load_runs` reads it back.

Run from the repository root (about 1 min on one core)::

    nice -n 10 .venv/bin/python -m bench.femto_health_inputs

Data: FEMTO-ST PRONOSTIA learning set (P. Nectoux et al., IEEE PHM 2012).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

from schemas.machine import MachineConfig, load_machine
from schemas.records import INDICATOR_NAMES, BearingIndicators
from service.evaluation import RunData, health_of, read_run
from service.readers import femto_condition

RUNS = ("Bearing1_1", "Bearing1_2", "Bearing2_1", "Bearing2_2", "Bearing3_1", "Bearing3_2")
#: Indicators stored per sensor (those a FEMTO health setting fuses).
STORED = ("rms", "peak", "hf_energy")
SENSORS = ("horiz", "vert")
BEARING = "bearing"
REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "tests" / "data" / "femto_learning_inputs.npz"
DATA = REPO.parent / "shared" / "data" / "femto" / "learning"

log = logging.getLogger(__name__)


def load_runs(machine: MachineConfig, path: Path = OUT) -> list[RunData]:
    """The six runs rebuilt from the file at ``path``, their health computed with
    ``machine``'s ``[health]`` and priors (indicators not stored are 0 in the rebuilt records:
    the health layer does not read them)."""
    z = np.load(path)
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
                vals = dict.fromkeys(INDICATOR_NAMES, 0.0)
                vals.update({k: float(cols[s, k][i]) for k in stored})
                per[s] = BearingIndicators(**vals)
            run.indicators.append({BEARING: per})
            run.faults.append({BEARING: dict.fromkeys(SENSORS)})
        run.health = health_of(run, machine, None)
        runs.append(run)
    return runs


def main(argv: list[str] | None = None) -> int:
    """Read the six runs and write the file."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DATA, help="folder of BearingX_Y.npz")
    ap.add_argument("--out", type=Path, default=OUT, help="the file written")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    machine = load_machine("femto")
    arrays: dict[str, np.ndarray] = {}
    for name in RUNS:
        run = read_run(str(args.data / f"{name}.npz"), machine)
        arrays[f"{name}/run_time_s"] = np.asarray(run.run_time_s, dtype=np.float64)
        arrays[f"{name}/rpm"] = np.asarray(run.rpm, dtype=np.float64)
        for s in SENSORS:
            for k in STORED:
                arrays[f"{name}/{s}/{k}"] = np.array(
                    [getattr(w[BEARING][s], k) for w in run.indicators], dtype=np.float64
                )
        log.info("%s: %d windows", name, len(run.run_time_s))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **arrays)
    log.info("wrote %s (%d bytes)", args.out, args.out.stat().st_size)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
