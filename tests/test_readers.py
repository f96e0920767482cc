"""Readers: every format into records, and clear errors for unreadable input."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.io import savemat, wavfile

from clearmon.cli import main
from schemas.dataset import DatasetRecord, Manifest, write_manifest
from schemas.errors import ConfigError
from schemas.machine import load_machine, machine_from_dict, machine_to_toml
from service.offline.batch import analyze_paths
from service.readers import (
    ReaderError,
    femto_condition,
    read_file,
    read_path,
    run_clock,
    run_name,
)


def test_npy_1d_and_2d(tmp_path):
    np.save(tmp_path / "a.npy", np.arange(100, dtype=np.float32))
    np.save(tmp_path / "b.npy", np.ones((100, 3)))
    assert read_file(tmp_path / "a.npy").data.shape == (100, 1)
    assert read_file(tmp_path / "b.npy").data.shape == (100, 3)


def test_wav(tmp_path):
    wavfile.write(tmp_path / "a.wav", 8000, (np.ones(800) * 16384).astype(np.int16))
    r = read_file(tmp_path / "a.wav")
    assert r.fs_hz == 8000.0
    assert r.data[0, 0] == pytest.approx(0.5)


def test_csv_and_txt(tmp_path):
    (tmp_path / "a.csv").write_text("t,x\n" + "\n".join(f"{i},{i * 2}" for i in range(50)))
    (tmp_path / "b.txt").write_text("\n".join(f"{i}\t{-i}" for i in range(50)))
    assert read_file(tmp_path / "a.csv").data[3, 1] == 6.0
    assert read_file(tmp_path / "b.txt").data[3, 1] == -3.0


def test_mat_cwru_layout(tmp_path):
    savemat(
        tmp_path / "r.mat",
        {
            "X001_DE_time": np.ones((500, 1)),
            "X001_FE_time": np.zeros((500, 1)),
            "X001RPM": np.array([[1797]]),
        },
    )
    r = read_file(tmp_path / "r.mat")
    assert r.rpm == 1797.0
    assert r.data.shape == (500, 2) and r.data[0, 0] == 1.0  # DE first


def test_ims_name_gives_time(tmp_path):
    f = tmp_path / "2004.02.12.10.32.39"
    f.write_text("\n".join("0.1\t0.2\t0.3\t0.4" for _ in range(64)))
    r = read_file(f)
    assert r.data.shape == (64, 4)
    assert r.start_ns == 1076581959 * 10**9


def test_femto_time_of_day_and_midnight(tmp_path):
    d = tmp_path / "Bearing"
    d.mkdir()
    for i, (h, m) in enumerate([(23, 59), (0, 0)], start=1):
        rows = "\n".join(f"{h},{m},50,0,0.1,0.2" for _ in range(256))
        (d / f"acc_{i:05d}.csv").write_text(rows)
    recs = list(read_path(d))
    assert [r.elapsed_s for r in recs] == [0.0, 60.0]  # 23:59:50 -> 00:00:50


def test_dataset_directory(tmp_path):
    for i in range(3):
        np.save(tmp_path / f"r{i}.npy", np.full(100, i, dtype=np.float32))
    write_manifest(
        tmp_path,
        Manifest(
            machine="paper-spur",
            sample_rate_hz=1000,
            channels=["acc1"],
            records=[
                DatasetRecord(file=f"r{i}.npy", start_ns=i * 3600 * 10**9, rpm=1500.0)
                for i in range(3)
            ],
        ),
    )
    recs = list(read_path(tmp_path))
    assert [r.start_ns for r in recs] == [0, 3600 * 10**9, 7200 * 10**9]
    assert recs[2].data[0, 0] == 2.0 and recs[0].fs_hz == 1000.0


@pytest.mark.parametrize(
    ("name", "content", "msg"),
    [
        ("x.npy", b"not numpy", "not a readable .npy"),
        ("x.csv", b"a,b\nc,d\n", "not numeric"),
        ("x.wav", b"RIFF0000", "not a readable WAV"),
        ("x.mat", b"garbage", "not a readable MATLAB"),
        ("x.bin", b"1234", "unknown format"),
        ("x.csv", b"", "empty file"),
    ],
)
def test_unreadable_files_name_the_problem(tmp_path, name, content, msg):
    f = tmp_path / name
    f.write_bytes(content)
    with pytest.raises(ReaderError, match=msg) as e:
        read_file(f)
    assert str(f) in str(e.value)


def test_bad_manifest(tmp_path):
    (tmp_path / "manifest.json").write_text("{")
    with pytest.raises(ReaderError, match="not valid JSON"):
        list(read_path(tmp_path))


# ---- FEMTO: the run's clock -----------------------------------------------------------------
def _tod(h, m, s, us=0):
    return h * 3600.0 + m * 60.0 + s + us / 1e6


class TestRunClock:
    def test_regular_run(self):
        c = run_clock(_tod(9, 0, 0) + 10.0 * np.arange(5))
        assert c.elapsed_s.tolist() == [0.0, 10.0, 20.0, 30.0, 40.0]
        assert c.interval_s == 10.0 and c.midnights == () and c.glitches == ()

    def test_midnight_counted_once(self):
        t = [_tod(23, 59, 40), _tod(23, 59, 50), _tod(0, 0, 0), _tod(0, 0, 10), _tod(0, 0, 20)]
        c = run_clock(t)
        assert c.elapsed_s.tolist() == [0.0, 10.0, 20.0, 30.0, 40.0]
        assert c.midnights == (2,) and c.glitches == ()

    def test_backward_and_duplicate_glitch_adds_no_day(self):
        # Bearing1_1's pattern: two snapshots stamped hours earlier, both with the same time
        t = [_tod(15, 32, 29), _tod(15, 32, 39), _tod(15, 32, 49)]
        t += [_tod(9, 38, 46, 865660)] * 2 + [_tod(15, 33, 19), _tod(15, 33, 29)]
        c = run_clock(t)
        assert c.elapsed_s.tolist() == [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0]
        assert c.glitches == (3, 4) and c.midnights == ()

    def test_repeated_stamp_is_a_glitch(self):
        c = run_clock([100.0, 110.0, 110.0, 130.0, 140.0])
        assert c.elapsed_s.tolist() == [0.0, 10.0, 20.0, 30.0, 40.0] and c.glitches == (2,)

    def test_glitch_and_midnight_in_one_run(self):
        t = [_tod(23, 59, 30), _tod(23, 59, 40), _tod(12, 0, 0), _tod(0, 0, 0), _tod(0, 0, 10)]
        c = run_clock(t)
        assert c.elapsed_s.tolist() == [0.0, 10.0, 20.0, 30.0, 40.0]
        assert c.glitches == (2,) and c.midnights == (3,)

    def test_long_backward_step_is_not_midnight(self):
        # 18:00 -> 06:00 wraps to a 12 h gap: far more than 1 h or ten intervals
        c = run_clock([_tod(17, 59, 50), _tod(18, 0, 0), _tod(6, 0, 0), _tod(18, 0, 20)])
        assert c.elapsed_s.tolist() == [0.0, 10.0, 20.0, 30.0] and c.midnights == ()

    def test_single_forward_jump_is_a_glitch(self):
        t = [_tod(10, 0, 0), _tod(10, 0, 10), _tod(14, 0, 0), _tod(10, 0, 30), _tod(10, 0, 40)]
        c = run_clock(t)
        assert c.elapsed_s.tolist() == [0.0, 10.0, 20.0, 30.0, 40.0] and c.glitches == (2,)

    def test_pause_is_kept(self):
        # a forward gap followed by snapshots that go on from it is a real pause
        c = run_clock([_tod(10, 0, 0), _tod(10, 0, 10), _tod(12, 0, 0), _tod(12, 0, 10)])
        assert c.elapsed_s.tolist() == [0.0, 10.0, 7200.0, 7210.0] and c.glitches == ()

    def test_wrap_gap_scales_with_the_interval(self):
        # snapshots every 20 min: a 40 min gap across midnight is still a day wrap
        t = [_tod(23, 0, 0), _tod(23, 20, 0), _tod(23, 40, 0), _tod(0, 20, 0), _tod(0, 40, 0)]
        c = run_clock(t)
        assert c.elapsed_s[-1] == 100 * 60.0 and c.midnights == (3,)
        assert run_clock(t, max_gap_s=1.0).midnights == (3,)  # 10 x 20 min still allowed

    def test_empty_and_single(self):
        assert run_clock([]).elapsed_s.shape == (0,)
        assert run_clock([5.0]).elapsed_s.tolist() == [0.0]

    @pytest.mark.parametrize(
        ("t", "kw", "msg"),
        [
            ([[1.0, 2.0]], {}, "1-D"),
            ([1.0, 86400.0], {}, r"\[0, 86400\)"),
            ([1.0, float("nan")], {}, "finite"),
            ([1.0, 2.0], {"max_gap_s": 0.0}, "max_gap_s must be positive"),
        ],
    )
    def test_errors(self, t, kw, msg):
        with pytest.raises(ValueError, match=msg):
            run_clock(t, **kw)


def _femto_csv(d, name, tod_row, acc_milli_g, sep=","):
    """One snapshot in the published six-column layout (h, m, s, us, horizontal g, vertical g)."""
    g = acc_milli_g / 1000.0
    lines = [
        sep.join(str(v) for v in (t[0], t[1], t[2], t[3], repr(h), repr(v)))
        for t, h, v in zip(tod_row.tolist(), g[:, 0].tolist(), g[:, 1].tolist(), strict=True)
    ]
    (d / name).write_text("\n".join(lines) + "\n")


def _stamps(h, m, s, n=256):
    """A snapshot's time columns: the first sample at h:m:s, then 1/25.6 kHz steps (us)."""
    us = (np.arange(n) * 1e6 / 25600).astype(np.int32)
    return np.column_stack([np.full(n, h), np.full(n, m), np.full(n, s), us]).astype(np.int32)


def test_femto_directory_glitch_is_not_a_day(tmp_path, caplog):
    d = tmp_path / "Bearing1_1"
    d.mkdir()
    times = [(15, 32, 39), (15, 32, 49), (9, 38, 46), (9, 38, 46), (15, 33, 19)]
    for i, hms in enumerate(times, start=1):
        _femto_csv(d, f"acc_{i:05d}.csv", _stamps(*hms), np.full((256, 2), 100, np.int32))
    with caplog.at_level("WARNING", logger="service.readers"):
        recs = list(read_path(d))
    assert [r.elapsed_s for r in recs] == [0.0, 10.0, 20.0, 30.0, 40.0]
    glitches = [m for m in caplog.messages if "clock glitch" in m]
    assert len(glitches) == 2 and "acc_00003.csv stamped 09:38:46" in glitches[0]
    assert all(r.rpm == 1800.0 for r in recs)  # condition 1, from the folder's name


def test_femto_semicolon_snapshots_keep_their_times_of_day(tmp_path):
    # the published Bearing1_4 (a test run) separates its columns with semicolons: the same
    # values and times of day as a comma-separated run, not 0.1 s snapshots back to back
    runs = {}
    for sep, name in ((",", "comma"), (";", "semicolon")):
        d = tmp_path / name / "Bearing1_4"
        d.mkdir(parents=True)
        for i, hms in enumerate([(11, 0, 0), (11, 0, 10), (11, 0, 20)], start=1):
            acc = np.full((256, 2), 100 * i, np.int32)
            _femto_csv(d, f"acc_{i:05d}.csv", _stamps(*hms), acc, sep=sep)
        runs[name] = list(read_path(d))
    semi = runs["semicolon"]
    assert [r.elapsed_s for r in semi] == [0.0, 10.0, 20.0]
    assert [r.rpm for r in semi] == [1800.0] * 3  # condition 1, from the folder's name
    for a, b in zip(runs["comma"], semi, strict=True):
        np.testing.assert_array_equal(a.data, b.data)
    assert semi[2].data[0, 4] == 0.3  # horizontal g of the third snapshot


def test_femto_directory_skips_the_temperature_files(tmp_path, caplog):
    # the published run folders hold temp_NNNNN.csv (hour, minute, second, 0.1 s, degC at
    # 10 Hz) beside the snapshots: not vibration, and of another column count
    d = tmp_path / "Bearing2_3"
    d.mkdir()
    for i, hms in enumerate([(10, 0, 0), (10, 0, 10), (10, 0, 20)], start=1):
        _femto_csv(d, f"acc_{i:05d}.csv", _stamps(*hms), np.full((256, 2), 100, np.int32))
    for i in (1, 2):
        (d / f"temp_{i:05d}.csv").write_text("10,0,0,0.0,35.2\n10,0,0,0.1,35.2\n")
    with caplog.at_level("INFO", logger="service.readers"):
        recs = list(read_path(d))
    assert [Path(r.source).name for r in recs] == [
        "acc_00001.csv",
        "acc_00002.csv",
        "acc_00003.csv",
    ]
    assert [r.elapsed_s for r in recs] == [0.0, 10.0, 20.0]
    assert any("2 FEMTO temperature files (temp_*.csv) skipped" in m for m in caplog.messages)
    assert all(r.rpm == 1650.0 for r in recs)  # condition 2


def test_temp_named_files_without_snapshots_are_read(tmp_path):
    # outside a FEMTO run folder a file named temp_*.csv is a recording like any other
    d = tmp_path / "logger"
    d.mkdir()
    (d / "temp_00001.csv").write_text("1.0,2.0\n3.0,4.0\n")
    (recs,) = list(read_path(d))
    np.testing.assert_array_equal(recs.data, [[1.0, 2.0], [3.0, 4.0]])


# ---- FEMTO: run names and conditions --------------------------------------------------------
class TestFemtoCondition:
    @pytest.mark.parametrize(
        ("name", "want"),
        [
            ("Bearing1_1", (1, 1800.0, 4000.0)),
            ("Bearing1_7", (1, 1800.0, 4000.0)),  # a test-set run: same conditions
            ("Bearing2_2", (2, 1650.0, 4200.0)),
            ("Bearing3_1", (3, 1500.0, 5000.0)),
            ("Bearing4_1", None),
            ("bearing1_1", None),
            ("Bearing1_1.npz", None),  # a run name, not a file name: see run_name
            ("2004.02.12.10.32.39", None),
        ],
    )
    def test_lookup(self, name, want):
        assert femto_condition(name) == want

    def test_run_name(self, tmp_path):
        (tmp_path / "Bearing2_1").mkdir()
        assert run_name(tmp_path / "Bearing2_1") == "Bearing2_1"
        assert run_name(tmp_path / "Bearing2_1" / "acc_00001.csv") == "Bearing2_1"
        assert run_name("/data/learning/Bearing3_2.npz") == "Bearing3_2"
        assert femto_condition(run_name("/data/learning/Bearing3_2.npz"))[1] == 1500.0

    def test_no_rpm_outside_a_run_folder(self, tmp_path):
        _femto_csv(tmp_path, "acc_00001.csv", _stamps(9, 0, 0), np.ones((256, 2), np.int32))
        r = read_file(tmp_path / "acc_00001.csv")
        assert r.rpm is None and r.data.shape == (256, 6)


# ---- FEMTO: a whole run in one .npz ---------------------------------------------------------
def _femto_npz(path, times, n=256, seed=0):
    rng = np.random.default_rng(seed)
    acc = rng.integers(-2000, 2000, size=(len(times), n, 2)).astype(np.int32)
    tod = np.stack([_stamps(*hms, n=n) for hms in times])
    names = np.array([f"acc_{i:05d}.csv" for i in range(1, len(times) + 1)])
    np.savez_compressed(path, acc_milli_g=acc, time_of_day=tod, names=names)
    return acc, tod


class TestFemtoNpz:
    def test_records(self, tmp_path):
        p = tmp_path / "Bearing2_1.npz"
        times = [(23, 59, 40), (23, 59, 50), (0, 0, 0), (9, 0, 0), (0, 0, 20)]
        acc, tod = _femto_npz(p, times)
        recs = list(read_path(p))
        assert len(recs) == 5
        assert [r.elapsed_s for r in recs] == [0.0, 10.0, 20.0, 30.0, 40.0]
        assert recs[0].source == f"{p}:acc_00001.csv" and recs[4].source.endswith(":acc_00005.csv")
        r = recs[3]
        assert r.fs_hz == 25600.0 and r.rpm == 1650.0 and r.data.shape == (256, 6)
        assert r.data.dtype == np.float64
        np.testing.assert_array_equal(r.data[:, :4], tod[3])
        np.testing.assert_array_equal(r.data[:, 4:], acc[3] / 1000.0)

    def test_equals_the_csv_folder(self, tmp_path):
        times = [(8, 0, 0), (8, 0, 10), (8, 0, 20), (8, 0, 30)]
        acc, tod = _femto_npz(tmp_path / "Bearing3_2.npz", times)
        d = tmp_path / "Bearing3_2"
        d.mkdir()
        for i in range(len(times)):
            _femto_csv(d, f"acc_{i + 1:05d}.csv", tod[i], acc[i])
        for a, b in zip(read_path(tmp_path / "Bearing3_2.npz"), read_path(d), strict=True):
            assert a.source.split(":")[-1] == b.source.split("/")[-1]
            assert (a.elapsed_s, a.rpm) == (b.elapsed_s, b.rpm) and a.rpm == 1500.0
            np.testing.assert_array_equal(a.data, b.data)

    def test_read_file_points_to_read_path(self, tmp_path):
        _femto_npz(tmp_path / "Bearing1_1.npz", [(9, 0, 0), (9, 0, 10)])
        with pytest.raises(ReaderError, match="a FEMTO run of 2 snapshots"):
            read_file(tmp_path / "Bearing1_1.npz")

    def test_other_layout_is_an_error(self, tmp_path):
        p = tmp_path / "Bearing1_1.npz"
        np.savez(p, x=np.ones(10), names=np.array(["a"]))
        with pytest.raises(ReaderError, match=r"not a FEMTO run.*found names, x") as e:
            list(read_path(p))
        assert str(p) in str(e.value)

    def test_mismatched_shapes(self, tmp_path):
        p = tmp_path / "run.npz"
        np.savez(
            p,
            acc_milli_g=np.zeros((3, 64, 2), np.int32),
            time_of_day=np.zeros((2, 64, 4), np.int32),
            names=np.array(["a", "b", "c"]),
        )
        with pytest.raises(ReaderError, match=r"time_of_day must be integers of shape \(3,"):
            list(read_path(p))

    def test_not_a_zip(self, tmp_path):
        p = tmp_path / "run.npz"
        p.write_bytes(b"not a zip at all")
        with pytest.raises(ReaderError, match=r"not a readable \.npz"):
            list(read_path(p))

    def test_time_out_of_range(self, tmp_path):
        p = tmp_path / "Bearing1_1.npz"
        _femto_npz(p, [(9, 0, 0), (25, 0, 0)])
        with pytest.raises(ReaderError, match=r"acc_00002\.csv: time of day .* out of range"):
            list(read_path(p))

    def test_cli_speed_from_the_run_and_rpm_override(self, tmp_path, capsys):
        p = tmp_path / "Bearing2_2.npz"
        _femto_npz(p, [(9, 0, 0), (9, 0, 10), (9, 0, 20)], n=2560)
        assert main(["analyze", str(p), "--machine", "femto", "--json"]) == 0
        rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
        assert len(rows) == 6  # three snapshots x two sensors
        assert {r["rpm"] for r in rows} == {1650.0}
        assert sorted({r["window_start_s"] for r in rows}) == [0.0, 10.0, 20.0]
        assert main(["analyze", str(p), "--machine", "femto", "--json", "--rpm", "1700"]) == 0
        rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
        assert {r["rpm"] for r in rows} == {1700.0}


# ---- FEMTO: the six learning runs (../shared/data/femto/learning) ---------------------------
# Data README: one snapshot every 10 s; Bearing1_1 2803 snapshots (7.8 h), Bearing1_2 871,
# Bearing2_1 911, Bearing2_2 797, Bearing3_1 515, Bearing3_2 1637.
LEARNING_RUNS = {
    "Bearing1_1": 2803,
    "Bearing1_2": 871,
    "Bearing2_1": 911,
    "Bearing2_2": 797,
    "Bearing3_1": 515,
    "Bearing3_2": 1637,
}


@pytest.mark.parametrize(("run", "snapshots"), sorted(LEARNING_RUNS.items()))
def test_learning_run_durations(shared_data, run, snapshots, caplog):
    with caplog.at_level("WARNING", logger="service.readers"):
        elapsed = [
            r.elapsed_s for r in read_path(shared_data / "femto" / "learning" / f"{run}.npz")
        ]
    assert len(elapsed) == snapshots
    assert elapsed == sorted(elapsed)
    assert elapsed[-1] == pytest.approx((snapshots - 1) * 10.0, rel=0.01)
    glitches = [m for m in caplog.messages if "clock glitch" in m]
    if run == "Bearing1_1":
        # acc_02121 and acc_02122 are both stamped 09:38:46, between 15:32:49 and 15:33:19
        assert elapsed[-1] / 3600 == pytest.approx(7.8, abs=0.05)  # not 31.8 h
        assert elapsed[2120:2122] == [21200.0, 21210.0]
        assert len(glitches) == 2 and "acc_02121.csv stamped 09:38:46" in glitches[0]
    else:
        assert glitches == []


def test_learning_npz_equals_its_csv_files(shared_data, tmp_path):
    # the first snapshots of Bearing3_1, written in the published CSV layout (as expand.py does)
    z = np.load(shared_data / "femto" / "learning" / "Bearing3_1.npz")
    acc, tod, names = z["acc_milli_g"], z["time_of_day"], z["names"]
    d = tmp_path / "Bearing3_1"
    d.mkdir()
    for i in range(4):
        _femto_csv(d, str(names[i]), tod[i], acc[i])
    npz = read_path(shared_data / "femto" / "learning" / "Bearing3_1.npz")
    for a, b in zip(npz, read_path(d), strict=False):  # the folder's four
        assert a.source.endswith(":" + b.source.split("/")[-1])
        assert (a.elapsed_s, a.rpm) == (b.elapsed_s, b.rpm) == (a.elapsed_s, 1500.0)
        np.testing.assert_array_equal(a.data, b.data)
    assert b.elapsed_s == 30.0


# ---- column layouts: machine `channels` and the IMS tests -----------------------------------
def _ims_file(path, columns, n=20480):
    """An IMS-like snapshot: column k a 1 kHz sine of amplitude 0.1 (k + 1)."""
    t = np.arange(n) / 20480
    a = np.column_stack([0.1 * (k + 1) * np.sin(2 * np.pi * 1000 * t) for k in range(columns)])
    np.savetxt(path, a, fmt="%.6f", delimiter="\t")
    return path


class TestColumnLayout:
    def test_ims_on_a_test1_file_exits_2(self, tmp_path, capsys):
        f = _ims_file(tmp_path / "2003.10.22.12.06.24", 8, n=256)
        assert main(["analyze", str(f), "--machine", "ims"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1
        assert str(f) in err[0] and "has 8 column(s) but machine ims expects 4" in err[0]

    def test_ims_test1_reads_eight_sensors(self, tmp_path, capsys):
        f = _ims_file(tmp_path / "2003.10.22.12.06.24", 8)
        assert main(["analyze", str(f), "--machine", "ims-test1", "--json"]) == 0
        rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
        assert [r["sensor"] for r in rows] == [
            "b1x",
            "b1y",
            "b2x",
            "b2y",
            "b3x",
            "b3y",
            "b4x",
            "b4y",
        ]
        for k, r in enumerate(rows):
            assert list(r["bearings"]) == [f"B{k // 2 + 1}"]
            rms = r["bearings"][f"B{k // 2 + 1}"]["rms"]
            assert rms == pytest.approx(0.1 * (k + 1) / np.sqrt(2), rel=1e-4)
        assert rows[0]["time"] == "2003-10-22T12:06:24Z" and rows[0]["rpm"] == 2000.0

    def test_ims_test1_on_a_test2_file_is_an_error(self, tmp_path):
        f = _ims_file(tmp_path / "2004.02.12.10.32.39", 4, n=256)
        with pytest.raises(ReaderError, match=r"has 4 column.* ims-test1 expects 8"):
            list(analyze_paths([str(f)], load_machine("ims-test1")))

    def test_sensor_override_skips_the_check(self, tmp_path):
        f = _ims_file(tmp_path / "2003.10.22.12.06.24", 8)
        rows = list(analyze_paths([str(f)], load_machine("ims"), sensor="b3"))
        assert [r["sensor"] for r in rows] == ["b3"]  # column 2: amplitude 0.3
        assert rows[0]["bearings"]["B3"]["rms"] == pytest.approx(0.3 / np.sqrt(2), rel=1e-4)

    def test_one_column(self, tmp_path):
        # one column is a single sensor's signal: taken only when the machine has one sensor
        np.save(tmp_path / "one.npy", np.sin(2 * np.pi * 1000 * np.arange(20480) / 20480))
        with pytest.raises(ReaderError, match=r"has 1 column.* ims expects 4"):
            list(analyze_paths([str(tmp_path / "one.npy")], load_machine("ims")))
        d = machine_dict("ims")
        d["sensors"] = d["sensors"][:1]
        rows = list(analyze_paths([str(tmp_path / "one.npy")], machine_from_dict(d)))
        assert [r["sensor"] for r in rows] == ["b1"]
        assert rows[0]["bearings"]["B1"]["rms"] == pytest.approx(1 / np.sqrt(2), rel=1e-4)

    def test_presets(self):
        assert [load_machine(n).channels for n in ("femto", "ims", "ims-test1", "cwru-de")] == [
            6,
            4,
            8,
            None,
        ]

    def test_channels_validated(self):
        d = machine_dict("ims")
        d["channels"] = 3
        with pytest.raises(ConfigError, match=r"sensor b4: channel 3 must be less than channels"):
            machine_from_dict(d, "test.toml")
        d["channels"] = 0
        with pytest.raises(ConfigError, match="channels") as e:
            machine_from_dict(d, "test.toml")
        assert "test.toml" in str(e.value)


def machine_dict(name):
    """A preset as the dict its TOML parses to."""
    return tomllib.loads(machine_to_toml(load_machine(name)))
