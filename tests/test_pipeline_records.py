"""RecordPipeline, the one step from a sensor's complete window to its records with health:
its records equal the analyzer's indicators bit for bit, a bearing's records wait for every
sensor that watches it and share one health answer (the tracker's own, computed once), a
group older than the bearing's last health is released without it, and without health each
window's records leave at once."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.machine import load_machine
from service.analysis import AnalysisError, analyze_array
from service.health import MachineHealth
from service.pipeline.records import RecordPipeline
from service.prognostics.signal_check import signal_fault
from service.windows import WindowReady

FS = 25600.0  # femto's sample rate (Hz)
N = 2560  # one 0.1 s window of femto's [indicator] (samples)
HOP_NS = 100_000_000  # femto's hop, 0.1 s (ns)


def window(sensor: str, k: int, seed: int) -> WindowReady:
    """Window ``k`` of a sensor: a 1 kHz tone of amplitude 0.5 in unit-variance noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) / FS
    x = (0.5 * np.sin(2 * np.pi * 1000.0 * t) + rng.standard_normal(N)).astype(np.float32)
    return WindowReady(sensor, x, k * HOP_NS, FS, 1800.0, 10 * k, 10 * k + 9, k)


@pytest.fixture(scope="module")
def femto():
    return load_machine("femto")


def test_records_wait_for_both_sensors_and_share_the_trackers_answer(femto):
    pipe = RecordPipeline(femto, "m1")
    ref = MachineHealth(femto)
    for k in range(3):
        wh, wv = window("horiz", k, 2 * k), window("vert", k, 2 * k + 1)
        assert pipe.window(wh) == []  # vert has not given window k yet
        recs = pipe.window(wv)
        assert [(r.sensor, r.bearing, r.window_start_ns) for r in recs] == [
            ("horiz", "bearing", k * HOP_NS),
            ("vert", "bearing", k * HOP_NS),
        ]
        for r, w in zip(recs, (wh, wv), strict=True):
            (want,) = analyze_array(w.x, FS, femto, w.sensor, rpm=1800.0)
            assert r.indicators == want.bearings["bearing"]  # exact: same analyzer
            assert (r.window_s, r.rpm, r.monitor) == (0.1, 1800.0, "m1")
            assert (r.first_seq, r.last_seq) == (10 * k, 10 * k + 9)
        h = ref.update(
            "bearing",
            k * HOP_NS / 1e9,
            {r.sensor: r.indicators for r in recs},
            {"horiz": signal_fault(wh.x), "vert": signal_fault(wv.x)},
            1800.0,
        )
        assert recs[0].health == recs[1].health == h
        assert h.missing_sensors == [] and h.baseline_windows == k + 1
    assert pipe.health is not None and pipe.health.last_t == {"bearing": 0.2}


def test_a_group_older_than_the_last_health_leaves_without_it(femto):
    pipe = RecordPipeline(femto, max_pending=1)
    skipped: list[tuple[str, int]] = []
    pipe.on_skip = lambda reason, n: skipped.append((reason, n))
    assert pipe.window(window("horiz", 0, 1)) == []
    # vert lags: horiz's window 1 releases window 0 alone (beyond max_pending = 1) ...
    (late,) = pipe.window(window("horiz", 1, 2))
    assert late.window_start_ns == 0 and late.health is not None
    assert late.health.missing_sensors == ["vert"]
    # ... so vert's window 0, no newer than the bearing's last health, takes none
    recs = pipe.window(window("vert", 0, 4))
    assert [(r.sensor, r.window_start_ns, r.health) for r in recs] == [("vert", 0, None)]
    assert skipped == [("health_out_of_order", 1)]
    # at the end the held group leaves with its health
    (rest,) = pipe.flush_records()
    assert (rest.sensor, rest.window_start_ns) == ("horiz", HOP_NS)
    assert rest.health is not None and rest.health.baseline_windows == 2


def test_without_health_each_window_leaves_at_once(femto):
    pipe = RecordPipeline(femto, with_health=False)
    (rec,) = pipe.window(window("horiz", 0, 1))
    assert rec.health is None and rec.sensor == "horiz"
    assert pipe.flush() == []


def test_an_unanalysable_rate_is_an_analysis_error(femto):
    pipe = RecordPipeline(femto)
    w = window("horiz", 0, 1)
    slow = WindowReady("horiz", w.x[:64], 0, 100.0, None, 0, 0, 0)
    with pytest.raises(AnalysisError):
        pipe.window(slow)
    assert pipe.health is not None and pipe.health.last_t == {}
