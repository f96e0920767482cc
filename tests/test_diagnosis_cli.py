"""``clearmon diagnose`` and the diagnosis on the real records of ../shared/data.

The real-data tests skip without the datasets (fail under ``CI=true``). Expected answers: the
records' published fault (CWRU Bearing Data Center; IMS test 2: bearing 1 outer race at the
end). Confidence bounds are what was measured (docs/diagnosis.md, "Measured") less a margin:
OR007 and IR007 measured 1.00 (their evidence is 25x and 4x the threshold's -log10 p), so >= 0.9;
normal_0 measured 0.71 (its best family, the cage series, at 29 % of the threshold), so >= 0.5.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from clearmon.cli import main
from schemas.machine import load_machine
from service.diagnosis import diagnose_paths, diagnose_window

KEYS = {"source", "bearing", "sensor", "window_start_s", "fault", "confidence", "evidence"}


def rows(capsys, *args):
    assert main(["diagnose", *map(str, args), "--json"]) == 0
    return [json.loads(line) for line in capsys.readouterr().out.splitlines()]


class TestCli:
    def test_json_rows_and_table(self, tmp_path, capsys):
        rng = np.random.default_rng(0)
        f = tmp_path / "noise.npy"
        np.save(f, rng.standard_normal(120_000))
        out = rows(capsys, f, "--machine", "cwru-de")
        assert len(out) == 1 and KEYS <= set(out[0])
        r = out[0]
        assert (r["bearing"], r["sensor"], r["fault"]) == ("DE", "de", "none")
        assert 0.0 <= r["confidence"] <= 1.0
        assert r["evidence"]["harmonics"][0]["order"] == 1
        assert main(["diagnose", str(f), "--machine", "cwru-de"]) == 0
        text = capsys.readouterr().out.splitlines()
        assert text[0].split()[:3] == ["source", "window", "s"] and "none" in text[1]

    def test_bad_fs_exits_2(self, tmp_path, capsys):
        f = tmp_path / "x.npy"
        np.save(f, np.zeros(1000))
        assert main(["diagnose", str(f), "--machine", "cwru-de", "--fs", "-1"]) == 2
        assert "--fs must be positive" in capsys.readouterr().err

    def test_rows_equal_the_window_function(self, tmp_path):
        m = load_machine("cwru-de")
        x = np.random.default_rng(3).standard_normal(130_000)
        f = tmp_path / "r.npy"
        np.save(f, x)
        (row,) = list(diagnose_paths([str(f)], m))
        d = diagnose_window(m, "DE", x[:120_000], 12000.0)
        assert row["fault"] == d.fault and row["confidence"] == round(d.confidence, 4)


class TestRealData:
    """Sources and fault frequencies: ../shared/data/README.md."""

    def test_cwru_outer_race(self, shared_data, capsys):
        (r,) = rows(capsys, shared_data / "cwru" / "OR007@6_0.mat", "--machine", "cwru-de")
        assert r["fault"] == "outer_race" and r["confidence"] >= 0.9
        h1 = r["evidence"]["harmonics"][0]
        assert h1["frequency_hz"] == pytest.approx(107.6, abs=0.3)  # data README: 107.6 Hz
        assert h1["snr_db"] > 15

    def test_cwru_inner_race(self, shared_data, capsys):
        (r,) = rows(capsys, shared_data / "cwru" / "IR007_0.mat", "--machine", "cwru-de")
        assert r["fault"] == "inner_race" and r["confidence"] >= 0.9
        h1 = r["evidence"]["harmonics"][0]
        assert h1["frequency_hz"] == pytest.approx(161.7, abs=0.3)  # data README: 161.7 Hz

    def test_cwru_normal_is_none(self, shared_data, capsys):
        (r,) = rows(
            capsys, shared_data / "cwru" / "normal_0.mat", "--machine", "cwru-de", "--fs", 48000
        )
        assert r["fault"] == "none" and r["confidence"] >= 0.5

    def test_ims_test2_early_none_late_outer_race_on_bearing_1(self, shared_data, capsys):
        out = rows(capsys, shared_data / "ims" / "2nd_test", "--machine", "ims")
        early = [r for r in out if "2004.02.12" in r["source"]]
        late = {r["bearing"]: r for r in out if "2004.02.19" in r["source"]}
        assert len(early) == 8 and {r["fault"] for r in early} == {"none"}
        assert late["B1"]["fault"] == "outer_race" and late["B1"]["confidence"] >= 0.9
