"""Readers: every format into records, and clear errors for unreadable input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.io import savemat, wavfile

from schemas.dataset import DatasetRecord, Manifest, write_manifest
from service.readers import ReaderError, read_file, read_path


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
