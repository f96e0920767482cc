"""Readers check what a file expands to from its header, before loading it; CWRU normal
baseline records are read at their published 48 kHz."""

from __future__ import annotations

import json
import logging
import tracemalloc

import numpy as np
import pytest
import scipy.io

from clearmon.cli import main
from service.readers import MAX_ARRAY_BYTES, max_array_bytes, read_file, set_max_array_bytes

MiB = 1 << 20
#: The limit of these tests: 16 MiB of float64 (2 Mi samples), as a --max-samples-gib value.
LIMIT_GIB = 16 / 1024


@pytest.fixture(autouse=True)
def default_limit():
    yield
    set_max_array_bytes(MAX_ARRAY_BYTES)


def analyze(path, *flags: str) -> int:
    return main(["analyze", str(path), "--machine", "paper-spur", *flags])


def peak_while(fn) -> tuple[object, int]:
    """``fn()``'s result (or exception) and the peak of memory traced while it ran (bytes)."""
    tracemalloc.start()
    try:
        try:
            out: object = fn()
        except Exception as exc:  # returned to the caller to assert on
            out = exc
        return out, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


class TestExpansion:
    def test_an_int8_npy_declaring_more_than_the_limit_is_refused_unloaded(self, tmp_path, capsys):
        path = tmp_path / "narrow.npy"
        np.save(path, np.ones(4 * MiB, dtype=np.int8))  # 4 MiB on disk, 32 MiB as float64
        assert analyze(path, "--max-samples-gib", str(LIMIT_GIB)) == 2
        err = capsys.readouterr().err
        assert f"{path}: the array of shape ({4 * MiB},) and dtype int8 declares" in err
        assert "0.0312 GiB as float64: over the limit of 0.0156 GiB" in err
        assert "--max-samples-gib" in err
        exc, peak = peak_while(lambda: read_file(path))
        assert "over the limit" in str(exc)
        assert peak < 1 * MiB, peak  # neither the int8 data nor a float64 copy was made

    def test_a_compressed_mat_declaring_more_than_the_limit_is_refused_uninflated(
        self, tmp_path, capsys
    ):
        path = tmp_path / "X097_zeros.mat"
        scipy.io.savemat(
            path,
            {"X999_DE_time": np.zeros((4 * MiB, 1)), "X999RPM": np.array([[1797.0]])},
            do_compression=True,
        )
        assert path.stat().st_size < 100_000  # 32 MiB of doubles in a few kB
        assert analyze(path, "--max-samples-gib", str(LIMIT_GIB)) == 2
        err = capsys.readouterr().err
        assert f"{path}: variable X999_DE_time of shape ({4 * MiB}, 1) declares" in err
        assert "over the limit of 0.0156 GiB (raise it with --max-samples-gib)" in err
        set_max_array_bytes(LIMIT_GIB * 1024**3)
        exc, peak = peak_while(lambda: read_file(path))
        assert "over the limit" in str(exc)
        assert peak < 1 * MiB, peak  # the variable was not inflated

    def test_under_the_limit_the_same_files_read_as_before(self, tmp_path):
        set_max_array_bytes(64 * MiB)
        x = np.arange(-100, 100, dtype=np.int8).repeat(1000)
        np.save(tmp_path / "a.npy", x)
        r = read_file(tmp_path / "a.npy")
        assert r.data.dtype == np.float64 and np.array_equal(r.data[:, 0], x)
        de, fe = np.linspace(0, 1, 50_000), np.linspace(1, 2, 50_000)
        for compress in (True, False):
            p = tmp_path / f"m{compress}.mat"
            scipy.io.savemat(
                p,
                {"X130_FE_time": fe[:, None], "X130_DE_time": de[:, None], "X130RPM": [[1796.0]]},
                do_compression=compress,
            )
            r = read_file(p)
            assert np.array_equal(r.data, np.stack([de, fe], axis=1)) and r.rpm == 1796.0
            assert r.fs_hz is None  # a fault record: the machine's rate applies

    def test_the_flag_is_checked_and_the_default_restored(self, tmp_path, capsys):
        np.save(tmp_path / "a.npy", np.zeros(1000))
        assert analyze(tmp_path / "a.npy", "--max-samples-gib", "0") == 2
        assert "--max-samples-gib must be positive, got 0.0" in capsys.readouterr().err
        analyze(tmp_path / "a.npy", "--max-samples-gib", "1")
        assert max_array_bytes() == 1024**3
        analyze(tmp_path / "a.npy")
        assert max_array_bytes() == MAX_ARRAY_BYTES == 4 * 1024**3


# ---- CWRU: the normal baseline is a 48 kHz record -------------------------------------------
def velocity(path, capsys, *flags: str) -> float:
    assert main(["analyze", str(path), "--machine", "cwru-de", "--json", *flags]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    return rows[0]["bearings"]["DE"]["velocity_rms"]  # the first window


@pytest.mark.data
class TestCwruRate:
    def test_normal_baseline_is_read_at_48_khz(self, shared_data, capsys, caplog):
        path = shared_data / "cwru" / "normal_0.mat"
        with caplog.at_level(logging.INFO, logger="service.readers"):
            v = velocity(path, capsys)
        # 0.587 mm/s at the preset's 12 kHz; 0.147 at 48 kHz, as an independent band-limited
        # integration over 10-1000 Hz gives
        assert v == pytest.approx(0.147, abs=0.01)
        assert f"{path}: CWRU record 97 is a normal baseline record" in caplog.text
        assert "48000 Hz" in caplog.text and "--fs overrides" in caplog.text
        assert read_file(path).fs_hz == 48000.0

    def test_fs_still_overrides(self, shared_data, capsys):
        v = velocity(shared_data / "cwru" / "normal_0.mat", capsys, "--fs", "12000")
        assert v == pytest.approx(0.586, abs=0.01)  # the first of two 10 s windows

    def test_fault_records_keep_the_preset_rate(self, shared_data, capsys, caplog):
        with caplog.at_level(logging.INFO, logger="service.readers"):
            v = velocity(shared_data / "cwru" / "OR007@6_0.mat", capsys)
        assert v == pytest.approx(0.187, abs=0.01)
        assert "CWRU record" not in caplog.text
        assert read_file(shared_data / "cwru" / "OR007@6_0.mat").fs_hz is None

    def test_a_long_record_of_another_number_is_warned_about(self, tmp_path, caplog):
        p = tmp_path / "long.mat"
        scipy.io.savemat(p, {"X109_DE_time": np.zeros((480_000, 1)), "X109RPM": [[1797.0]]})
        with caplog.at_level(logging.WARNING, logger="service.readers"):
            r = read_file(p)
        assert r.fs_hz is None
        assert "CWRU record 109 holds 480000 samples" in caplog.text
        assert "pass --fs 48000" in caplog.text
