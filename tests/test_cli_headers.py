"""Printed headers of ``clearmon evaluate`` and ``clearmon demo``: every column apart, every
note from the machine's own layout."""

from __future__ import annotations

import io

from clearmon.commands.evaluate import print_clearance
from clearmon.demo import demo_baseline_windows
from clearmon.demo_summary import sharing_notes
from schemas.machine import load_machine


def test_clearance_table_columns_stay_apart() -> None:
    per = {
        "B1": {
            "role": "wearing",
            "clearance_growth_um": 20.0,
            "growth_at_first_watch_um": None,
            "growth_at_first_alarm_um": None,
            "watch_episodes": 0,
            "alarm_episodes": 0,
            "final_state": "learning",
            "spearman_with_clearance": {"health_index": 0.5, "msb_se": 0.25, "bpfo_envelope": None},
        }
    }
    out = io.StringIO()
    print_clearance("run", per, out)
    head, row = out.getvalue().splitlines()[2:4]
    assert row.split() == ["B1", "wearing", "20.0", "-", "-", "0", "0", "learning", "0.50", "/",
                           "0.25", "/", "-"]  # fmt: skip
    assert head.index("final") + len("final") == row.index("learning") + len("learning")


def test_baseline_is_a_tenth_of_the_run() -> None:
    assert demo_baseline_windows(240) == 24
    assert demo_baseline_windows(60) == 6
    assert demo_baseline_windows(12) == 5  # the schema's least


def test_sharing_notes_from_the_machine() -> None:
    m = load_machine("huddersfield-2stage")
    f = m.frequencies()
    detail = {
        "bearings": [
            {
                "id": b.id,
                "shaft": b.shaft,
                "sensors": [s.id for s in m.sensors],
                "frequencies": {"bpfo_hz": f.bearings[b.id].bpfo_hz},
            }
            for b in m.bearings
        ]
    }
    notes = sharing_notes(detail)
    assert len(notes) == 2, notes
    assert notes[0].startswith("rms, kurtosis: broadband values of sensor acc1")
    # B3 and B4: both 6305 on shaft sh2, BPFO 2.5731 x 15.39 Hz
    assert notes[1].startswith("B3 = B4: the same shaft (sh2)")
    assert "BPFO 39.61 Hz" in notes[1]
