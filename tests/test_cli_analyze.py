"""``clearmon analyze`` end to end: table, JSON lines, exit codes, real datasets."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from clearmon.cli import main
from schemas.dataset import DatasetRecord, Manifest, write_manifest
from service.dsp.envelope import band_envelope
from service.dsp.spectra import segment_spectra
from service.readers import read_file

FS = 20480


@pytest.fixture
def am_file(tmp_path):
    t = np.arange(9 * FS) / FS
    x = (1 + 0.3 * np.cos(2 * np.pi * 89.416 * t)) * np.cos(2 * np.pi * 625 * t)
    p = tmp_path / "am.npy"
    np.save(p, x.astype(np.float32))
    return p


def test_json_lines(am_file, capsys):
    assert main(["analyze", str(am_file), "--machine", "paper-spur", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(rows) == 1
    r = rows[0]
    assert r["sensor"] == "acc1" and r["window_s"] == 8.0 and r["time"] is None
    assert r["bearings"]["B1"]["msb_se"] == pytest.approx(0.15**2, rel=0.05)
    assert set(r["bearings"]["B1"]) == {
        "msb_se",
        "msb_coherence",
        "bpfo_envelope",
        "rms",
        "kurtosis",
        "crest_factor",
        "peak",
        "velocity_rms",
        "hf_energy",
        "health",
    }
    # one window: the baseline is still learning, so no health index and no RUL yet
    h = r["bearings"]["B1"]["health"]
    assert h["state"] == "learning" and h["baseline_windows"] == 1
    assert h["health_index"] is None and h["rul_s"] is None
    assert r["run_time_s"] == 0.0
    # paper-spur's sensor is in m/s^2: velocity of the carrier and both sidebands (mm/s RMS)
    want = (
        1e3
        / np.sqrt(2)
        * np.sqrt(
            sum((a / (2 * np.pi * f)) ** 2 for a, f in ((1, 625), (0.15, 714.416), (0.15, 535.584)))
        )
    )
    assert r["bearings"]["B1"]["velocity_rms"] == pytest.approx(want, rel=0.01)


def test_table(am_file, capsys):
    assert main(["analyze", str(am_file), "--machine", "paper-spur"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "msb_se" in out[0] and len(out) == 3  # header + B1 + B2


def test_dataset_directory_rows_have_times(tmp_path, capsys):
    t = np.arange(8 * FS) / FS
    recs = []
    for i in range(3):
        x = (1 + 0.1 * (i + 1) * np.cos(2 * np.pi * 89.416 * t)) * np.cos(2 * np.pi * 625 * t)
        np.save(tmp_path / f"r{i}.npy", x.astype(np.float32))
        recs.append(DatasetRecord(file=f"r{i}.npy", start_ns=(1333354455 + 3600 * i) * 10**9))
    write_manifest(
        tmp_path, Manifest(machine="paper-spur", sample_rate_hz=FS, channels=["acc1"], records=recs)
    )
    assert main(["analyze", str(tmp_path), "--machine", "paper-spur", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["time"] for r in rows] == [
        "2012-04-02T08:14:15Z",
        "2012-04-02T09:14:15Z",
        "2012-04-02T10:14:15Z",
    ]
    v = [r["bearings"]["B1"]["msb_se"] for r in rows]
    assert v[0] < v[1] < v[2]


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["/no/such/file.npy", "--machine", "paper-spur"], "no such file"),
        (["{f}", "--machine", "nope"], "not a preset"),
        (["{f}", "--machine", "paper-spur", "--fs", "-3"], "--fs must be positive"),
        (["{f}", "--machine", "paper-spur", "--sensor", "zz"], "unknown sensor"),
        (["{f}", "--machine", "paper-spur", "--channel", "4"], "channel 4"),
        (["{f}", "--machine", "paper-spur", "--fs", "1000"], "Nyquist"),
    ],
)
def test_errors_are_one_line_exit_2(am_file, args, msg):
    args = [a.replace("{f}", str(am_file)) for a in args]
    p = subprocess.run(
        [sys.executable, "-m", "clearmon.cli", "analyze", *args], capture_output=True, text=True
    )
    assert p.returncode == 2
    assert msg in p.stderr
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


class TestRealData:
    """Validation on ../shared/data (skips when absent). Sources in ../shared/data/README.md."""

    def rows(self, capsys, *args):
        assert main(["analyze", *map(str, args), "--json"]) == 0
        return [json.loads(line) for line in capsys.readouterr().out.splitlines()]

    def test_cwru_outer_race_against_normal(self, shared_data, capsys):
        cw = shared_data / "cwru"
        fault = self.rows(capsys, cw / "OR007@6_0.mat", "--machine", "cwru-de")[0]
        normal = self.rows(capsys, cw / "normal_0.mat", "--machine", "cwru-de", "--fs", 48000)[0]
        f, n = fault["bearings"]["DE"], normal["bearings"]["DE"]
        assert f["msb_se"] >= 10 * n["msb_se"]
        assert f["bpfo_envelope"] >= 10 * n["bpfo_envelope"]
        assert fault["rpm"] == pytest.approx(1796, abs=2)  # from the file's RPM variable

    def test_ims_failure_snapshot_shows_bpfo(self, shared_data):
        # Last snapshot of test 2, bearing 1 outer race: envelope peak at ~234.4 Hz
        # (BPFO 236.4 Hz predicted; the README of the data notes the observed 234.4 Hz).
        r = read_file(shared_data / "ims" / "2nd_test" / "2004.02.19.06.22.39")
        env, fs_env = band_envelope(r.data[:, 0], 20480.0, (1000.0, 8000.0))
        n = round(fs_env)  # 1 Hz bins
        amp = np.abs(segment_spectra(env, n // 4, n // 8)).mean(axis=0)
        df = fs_env / (n // 4)
        k = int(np.argmax(amp[round(200 / df) : round(260 / df)])) + round(200 / df)
        assert k * df == pytest.approx(234.4, abs=2 * df)
        assert amp[k] > 3 * np.median(amp[round(150 / df) : round(350 / df)])

    def test_femto_one_row_per_snapshot(self, shared_data, capsys):
        d = shared_data / "femto" / "Bearing1_1"
        rows = self.rows(capsys, d, "--machine", "femto", "--sensor", "horiz")
        assert len(rows) == len(list(d.glob("acc_*.csv")))
        starts = [r["window_start_s"] for r in rows]
        assert starts == sorted(starts) and starts[0] == 0.0
        # README of the data: horizontal RMS 0.56 g at the start, 4-6 g at the end
        assert rows[0]["bearings"]["bearing"]["rms"] == pytest.approx(0.56, abs=0.05)
        assert rows[-1]["bearings"]["bearing"]["rms"] > 3.0
