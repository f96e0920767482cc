"""Table 11 on a dataset with ground truth: monotonicity of each indicator per bearing and its
Spearman correlation with the true clearance.

The paper (Table 11) found MSB-SE far more monotone than the envelope BPFO amplitude
(0.43-0.57 against 0.14-0.43) on its run-to-failure gearbox.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from schemas.dataset import read_manifest
from schemas.machine import MachineConfig
from service.batch import analyze_paths
from service.dsp.trend import monotonicity, spearman

TABLE11_INDICATORS = ("msb_se", "bpfo_envelope", "rms", "kurtosis")


def evaluate_dataset(
    dataset: str | Path, machine: MachineConfig, smooth: int = 5
) -> dict[str, dict[str, dict[str, float]]]:
    """Per bearing and indicator: ``mon_sign``, ``mon_sign_smoothed``, ``mon_rank`` and
    ``spearman_clearance`` over the records of a synthesized dataset, and ``mon_sign_15``:
    Eq. (30) over the means of 15 equal blocks of records, the paper's 15 time instants
    (its Table 11 values are multiples of 1/14).

    Parameters
    ----------
    dataset : path
        Dataset directory with a manifest holding ground-truth clearances.
    machine : MachineConfig
        The machine.
    smooth : int
        Trailing moving-average window (records) for ``mon_sign_smoothed``.
    """
    man = read_manifest(dataset)
    rows = list(analyze_paths([str(dataset)], machine))
    out: dict[str, dict[str, dict[str, float]]] = {}
    for b in machine.bearings:
        truth = np.array([r.clearance_m.get(b.id, np.nan) for r in man.records])
        out[b.id] = {}
        for ind in TABLE11_INDICATORS:
            v = np.array([row["bearings"][b.id][ind] for row in rows if b.id in row["bearings"]])
            out[b.id][ind] = {
                "mon_sign": monotonicity(v, "sign"),
                "mon_sign_smoothed": monotonicity(v, "sign", smooth=smooth),
                "mon_rank": monotonicity(v, "rank"),
                "spearman_clearance": spearman(v, truth[: v.size]),
                "mon_sign_15": monotonicity(
                    [blk.mean() for blk in np.array_split(v, min(15, v.size))], "sign"
                ),
            }
    return out


def format_table(result: dict[str, Any], smooth: int = 5) -> str:
    """A plain-text Table 11."""
    head = (
        f"{'bearing':8} {'indicator':14} {'mon sign':>9} {f'mon s{smooth}':>9} "
        f"{'mon rank':>9} {'rho(c)':>8} {'mon 15':>7}"
    )
    lines = [head, "-" * len(head)]
    for b, inds in result.items():
        for ind, v in inds.items():
            lines.append(
                f"{b:8} {ind:14} {v['mon_sign']:9.3f} {v['mon_sign_smoothed']:9.3f} "
                f"{v['mon_rank']:9.3f} {v['spearman_clearance']:8.3f} {v['mon_sign_15']:7.3f}"
            )
    return "\n".join(lines)
