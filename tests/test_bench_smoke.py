"""Smoke test of the API and end-to-end benchmarks: they run (real monitor, real API over
HTTP, loopback only) with tiny loads and return finite positive figures. No speed target is
asserted: CI machines are noisy."""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the bench/ package


def _positive(x: object) -> bool:
    return isinstance(x, int | float) and math.isfinite(x) and x > 0


def test_bench_api_tiny() -> None:
    from bench import bench_api

    res = bench_api.run(quick=True, tiny=True)
    assert res["points"] == bench_api.POINTS
    for name in ("trend", "health", "trend_uncached", "health_uncached"):
        r = res[name]
        for who in ("api", "minimal"):
            for key in ("req_s", "req_s_min", "req_s_max", "p50_ms", "p99_ms"):
                assert _positive(r[who][key]), (name, who, key, r[who][key])
            assert r[who]["p50_ms"] <= r[who]["p99_ms"]
        assert _positive(r["ratio"]) and (name.endswith("_uncached") or _positive(r["bytes"]))
        assert r["ratio_min"] <= r["ratio"] <= r["ratio_max"]


def test_bench_e2e_tiny() -> None:
    from bench import bench_e2e

    res = bench_e2e.run(quick=True, tiny=True)
    assert res["windows"] >= 1 and res["missing"] == 0
    lat = res["latency_beyond_window_ms"]
    assert all(_positive(lat[k]) for k in ("p50", "p99", "min", "max", "mean")), lat
    assert lat["min"] <= lat["p50"] <= lat["p99"] <= lat["max"]
