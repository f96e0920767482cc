"""``clearmon audit``: recomputing logged indicators from logged frames, offline.

Logs are produced by the monitor's own core (:class:`service.monitor.MonitorCore`, no network)
writing through :class:`service.storage.logger.McapLogger`, then audited as they are, tampered, cut
or rotated.
"""

from __future__ import annotations

import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from clearmon.cli import main
from schemas.frames import encode_frame
from schemas.machine import load_machine, machine_from_dict, machine_to_toml
from service.offline.audit import audit
from service.offline.audit_report import AuditInputError
from service.storage.logger import McapLogger

T0 = 1_700_000_000 * 10**9
FS = 20480.0
N = 2048


def short_machine():
    """The paper's rig with 1 s windows every 0.5 s (quick tests)."""
    d = tomllib.loads(machine_to_toml(load_machine("paper-spur")))
    d["indicator"].update(window_s=1.0, hop_s=0.5)
    return machine_from_dict(d)


@pytest.fixture(scope="module")
def machine():
    return short_machine()


def write_log(log_dir: Path, machine, n_frames: int = 40, tamper=None, **logger_kw) -> int:
    """Run the monitor core over synthetic frames and log frames and records.

    ``tamper(kind, i, obj)`` may return a replacement for a frame's raw bytes (after the core
    saw the original) or for a record. Returns the number of records logged.
    """
    from service.monitor import MonitorCore

    core = MonitorCore(machine, "audit-test")
    rng = np.random.default_rng(42)
    n_rec = 0
    with McapLogger(log_dir, machine, core.params(), monitor_id="audit-test", **logger_kw) as lg:
        for i in range(n_frames):
            for s in machine.sensors:
                t = np.arange(N) / FS + i * N / FS
                x = np.sin(2 * np.pi * 625.0 * t) * (1 + 0.2 * np.sin(2 * np.pi * 89.4 * t))
                x = (x + 0.3 * rng.standard_normal(N)).astype(np.float32)
                raw = encode_frame(
                    machine.machine,
                    s.id,
                    seq=i,
                    start_ns=T0 + round(i * N / FS * 1e9),
                    sample_rate_hz=FS,
                    samples=x,
                    unit="g",
                    rpm=1500.0 + (i % 4) * 0.5,
                )
                frame, recs = core.handle(raw, None, now=time.monotonic())
                logged_raw = tamper("frame", i, raw) if tamper else None
                lg.write_frame(logged_raw or raw, frame)
                for r in recs:
                    logged = tamper("record", n_rec, r) if tamper else None
                    lg.write_record(logged or r)
                    n_rec += 1
    return n_rec


@pytest.fixture(scope="module")
def good_log(tmp_path_factory, machine):
    d = tmp_path_factory.mktemp("good")
    n = write_log(d, machine)
    return d, n


class TestAudit:
    def test_correct_log_passes_bit_for_bit(self, good_log):
        d, n = good_log
        rep = audit(d)
        assert rep.records_logged == n > 20
        assert rep.records_compared == n
        assert rep.mismatches == 0 and rep.unverified == 0 and rep.missing == 0
        assert rep.bit_identical and rep.records_exact == n
        assert all(st.max_rel == 0.0 for st in rep.indicators.values())
        assert rep.passed(strict=True)

    def test_tampered_record_fails(self, tmp_path, machine):
        def tamper(kind, i, obj):
            if kind == "record" and i == 7:
                ind = obj.indicators.model_copy(update={"msb_se": obj.indicators.msb_se * 1.001})
                return obj.model_copy(update={"indicators": ind})
            return None

        write_log(tmp_path, machine, tamper=tamper)
        rep = audit(tmp_path)
        assert rep.mismatches == 1 and not rep.passed()
        (m,) = rep.examples
        assert m.field == "msb_se" and m.rel == pytest.approx(0.001 / 1.001, rel=1e-6)
        assert rep.indicators["rms"].max_rel == 0.0

    def test_tampered_frame_fails(self, tmp_path, machine):
        def tamper(kind, i, obj):
            if kind == "frame" and i == 12:
                b = bytearray(obj)
                b[-4:] = np.float32(5.0).tobytes()  # the last sample of the frame
                return bytes(b)
            return None

        write_log(tmp_path, machine, tamper=tamper)
        rep = audit(tmp_path)
        assert rep.mismatches >= 2 and not rep.passed()
        assert {m.field for m in rep.examples} >= {"peak", "rms"}

    def test_tiny_difference_within_tolerance(self, tmp_path, machine):
        def tamper(kind, i, obj):
            if kind == "record" and i == 3:
                ind = obj.indicators.model_copy(update={"rms": obj.indicators.rms * (1 + 1e-12)})
                return obj.model_copy(update={"indicators": ind})
            return None

        write_log(tmp_path, machine, tamper=tamper)
        rep = audit(tmp_path)
        assert rep.passed() and not rep.bit_identical
        assert 0 < rep.indicators["rms"].max_rel < 1e-11
        assert not audit(tmp_path, tolerance=0.0).passed()

    def test_rotated_logs(self, tmp_path, machine):
        n = write_log(tmp_path, machine, rotate_bytes=120_000, chunk_size=30_000)
        files = sorted((tmp_path / machine.machine).glob("*.mcap"))
        assert len(files) >= 3
        rep = audit(tmp_path)  # the whole session: windows across rotations verify
        assert rep.records_compared == n and rep.passed(strict=True)
        one = audit(files[1])  # one file alone: windows reaching back are unverifiable
        assert one.passed() and one.mismatches == 0
        assert one.unverified + one.missing > 0 and not one.passed(strict=True)

    def test_cut_log_still_audits(self, tmp_path, machine):
        write_log(tmp_path, machine, flush_s=0.0)
        (path,) = (tmp_path / machine.machine).glob("*.mcap")
        data = path.read_bytes()
        path.write_bytes(data[: len(data) * 2 // 3])
        rep = audit(tmp_path)
        assert rep.truncated_files and rep.records_compared > 0
        assert rep.mismatches == 0 and rep.passed()

    def test_bad_input(self, tmp_path):
        with pytest.raises(AuditInputError):
            audit(tmp_path / "missing")
        with pytest.raises(AuditInputError):
            audit(tmp_path)  # no .mcap file
        (tmp_path / "x.mcap").write_bytes(b"hello")
        with pytest.raises(AuditInputError):
            audit(tmp_path)


class TestAuditCommand:
    def test_exit_codes(self, good_log, tmp_path, machine, capsys):
        d, n = good_log
        assert main(["audit", str(d)]) == 0
        out = capsys.readouterr().out
        assert f"records compared     {n}" in out and "PASS (bit for bit)" in out

        def tamper(kind, i, obj):
            if kind == "record" and i == 0:
                return obj.model_copy(update={"rpm": 1234.0})
            return None

        bad = tmp_path / "bad"
        write_log(bad, machine, tamper=tamper)
        assert main(["audit", str(bad)]) == 1
        out = capsys.readouterr().out
        assert "MISMATCH" in out and "rpm" in out and "FAIL" in out
        assert main(["audit", str(tmp_path / "nowhere")]) == 2
        (tmp_path / "junk.mcap").write_bytes(b"junk")
        assert main(["audit", str(tmp_path / "junk.mcap")]) == 2
        assert main(["audit", str(d), "--tolerance", "-1"]) == 2
