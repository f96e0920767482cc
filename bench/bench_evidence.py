"""Evidence snapshots: size (JSON, MCAP message, zstd chunk) and CPU cost per bearing-window,
beside the indicators of the same window (``bench_dsp``'s machine, signal and rate: one
25.6 kHz sensor of ``huddersfield-2stage`` watching its six bearings).

A monitor takes a snapshot only when a bearing's state changes to watch or alarm (or when
asked), on its own thread: the cost per window is that of the windows that trigger one.

Run: ``python -m bench.bench_evidence`` or ``clearmon bench --only evidence``.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from bench._timing import machine_info, measure
from bench.bench_dsp import FS, _signal
from schemas.machine import load_machine
from service.analysis import WindowAnalyzer
from service.evidence import evidence_record
from service.storage.evidence_codec import encode_evidence_message
from service.storage.logger import McapLogger


def run(quick: bool = False) -> dict:
    """Measure; CPU seconds per snapshot, bytes per snapshot, ratio to the indicators."""
    machine = load_machine("huddersfield-2stage")
    window_s = machine.indicator.window_s
    x = _signal(window_s).astype(np.float32)  # the monitor's windows are float32
    bearings = [b.id for b in machine.bearings]
    rpm = machine.reference_speed_rpm
    repeat = 3 if quick else 5

    def one(bid: str):
        return evidence_record(
            machine, "acc1", bid, x, FS, rpm, monitor="bench", window_start_ns=0, trigger="alarm"
        )

    per = {bid: measure(lambda b=bid: one(b), repeat=repeat)["median_s"] for bid in bearings}
    an = WindowAnalyzer(machine, "acc1", FS)
    ind = measure(lambda: an.analyze(x), repeat=repeat)["median_s"]
    recs = [one(bid) for bid in bearings]
    msgs = [encode_evidence_message(r) for r in recs]
    with tempfile.TemporaryDirectory() as tmp:
        sizes = []
        for n in (0, len(recs)):
            log = McapLogger(Path(tmp) / str(n), machine, {}, fsync=False, recover=False)
            for r in recs[:n]:
                log.write_evidence(r)
            log.close()
            sizes.append(log.path.stat().st_size if log.path else 0)
    costs = sorted(per.values())
    return {
        "window_s": window_s,
        "fs_hz": FS,
        "bearings": len(bearings),
        "snapshot_cpu_s": {"median": float(np.median(costs)), "min": costs[0], "max": costs[-1]},
        "snapshot_cpu_s_per_bearing": per,
        "indicators_cpu_s_six_bearings": ind,
        "snapshot_ratio_to_indicators": float(np.median(costs)) / ind,
        "json_bytes": {
            "median": int(np.median([len(m) for m in msgs])),
            "max": max(map(len, msgs)),
        },
        "mcap_message_bytes": max(map(len, msgs)),
        "mcap_zstd_bytes_per_snapshot": (sizes[1] - sizes[0]) / len(recs),
        "bins": {
            "spectrum": max(len(r.evidence.spectrum.values) for r in recs),
            "envelope": max(len(r.evidence.envelope_spectrum.values) for r in recs),
        },
        "faults": {r.bearing: r.evidence.diagnosis["fault"] for r in recs},
    }


def main() -> int:
    """Print the figures as JSON."""
    out = {"machine": machine_info(), "evidence": run(quick="--quick" in sys.argv)}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
