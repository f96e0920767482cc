"""Indicator records for the historian's tests: several bearings and sensors, health with
state changes, absent velocity RMS on one sensor, spikes, late and repeated records."""

from __future__ import annotations

import numpy as np

from schemas.records import INDICATOR_NAMES, BearingHealth, BearingIndicators, IndicatorRecord

T0 = 1_700_000_000 * 10**9  # 2023-11-14, ns
HOP_NS = 10 * 10**9  # 10 s windows
STATES = ("learning", "ok", "watch", "alarm")


def states_for(n: int, rng: np.random.Generator) -> list[str]:
    """A state per window: learning first, then runs of ok/watch/alarm."""
    out: list[str] = []
    while len(out) < n:
        s = "learning" if not out else str(rng.choice(STATES[1:]))
        out += [s] * int(rng.integers(1, 40))
    return out[:n]


def make_records(
    n_windows: int = 600,
    machines: tuple[str, ...] = ("rig-a",),
    bearings: tuple[str, ...] = ("B1", "B2"),
    sensors: tuple[str, ...] = ("acc1", "acc2"),
    seed: int = 0,
    t0: int = T0,
) -> list[IndicatorRecord]:
    """Every (machine, bearing, sensor) record of ``n_windows`` 10 s windows, in time order.

    Sensor ``acc2`` is no accelerometer (``velocity_rms`` None); each window's records of a
    bearing carry the same health; a few windows spike (x50).
    """
    rng = np.random.default_rng(seed)
    out = []
    for m in machines:
        for b in bearings:
            states = states_for(n_windows, rng)
            for k in range(n_windows):
                t = t0 + k * HOP_NS
                hi = None if states[k] == "learning" else float(rng.gamma(2.0, 1.0))
                health = BearingHealth(
                    state=states[k],  # type: ignore[arg-type]
                    health_index=hi,
                    deviations={} if hi is None else {"rms": hi, "peak": 0.5 * hi},
                    age_s=10.0 * k,
                    rul_s=None if hi is None else 1e5 - 10.0 * k,
                    rul_low_s=None if hi is None else 5e4 - 10.0 * k,
                    rul_high_s=None if hi is None else 2e5 - 10.0 * k,
                    rul_source=None if hi is None else "prior",
                    baseline_windows=min(k + 1, 100),
                )
                for s in sensors:
                    vals = {name: float(rng.lognormal(0.0, 0.3)) for name in INDICATOR_NAMES}
                    if rng.random() < 0.01:
                        vals["msb_se"] *= 50.0
                    if s == "acc2":
                        vals["velocity_rms"] = None  # type: ignore[assignment]
                    out.append(
                        IndicatorRecord(
                            machine=m,
                            sensor=s,
                            bearing=b,
                            window_start_ns=t,
                            window_s=10.0,
                            rpm=1500.0 + float(rng.normal()),
                            first_seq=k * 100,
                            last_seq=k * 100 + 99,
                            monitor="mon-1",
                            indicators=BearingIndicators(**vals),
                            health=health,
                        )
                    )
    out.sort(key=lambda r: (r.window_start_ns, r.machine, r.bearing, r.sensor))
    return out


def shuffled_batches(
    records: list[IndicatorRecord], seed: int = 1, repeat: float = 0.2
) -> list[list[IndicatorRecord]]:
    """The records in random order and random batch sizes, with ``repeat`` of them written a
    second time (late duplicates)."""
    rng = np.random.default_rng(seed)
    idx = list(rng.permutation(len(records)))
    idx += list(rng.choice(len(records), int(repeat * len(records)), replace=False))
    batches, i = [], 0
    while i < len(idx):
        n = int(rng.integers(1, 200))
        batches.append([records[j] for j in idx[i : i + n]])
        i += n
    return batches
