"""Sustained load in CI: the short version of ``bench/bench_load.py``.

24 sensors of 20.48 kHz at 10x real time (~20 MB/s of frames) into one ``clearmon monitor``
process with MCAP logging and indicators on, for 15 s of wall time: no frame lost, every window
computed and its record delivered, indicator lag bounded, memory flat.
"""

from __future__ import annotations

import pytest

#: Bounds asserted (the figures measured are in docs/reliability.md).
LAG_P99_MAX_S = 3.0  # a 8 s hop is 0.8 s of wall time at 10x: a monitor falling behind
#                      accumulates lag linearly and crosses this within the run
RSS_GROWTH_MAX_MB = 64.0


@pytest.mark.slow
def test_24_sensors_at_10x_real_time():
    from bench.bench_load import run

    res = run(quick=True, duration_s=15.0)
    print("load:", res)
    assert res["frames_sent"] == 24 * 1500
    assert res["frames_lost"] == 0 and res["frames_dropped"] == {}
    assert res["windows_computed"] == res["windows_expected"] == 24 * 18
    assert res["windows_skipped"] == {}
    assert res["records_received"] == res["records_expected"]
    assert res["lag_p99_s"] <= LAG_P99_MAX_S, res
    assert res["rss_growth_mb"] <= RSS_GROWTH_MAX_MB, res
    assert res["storage_ok"]
