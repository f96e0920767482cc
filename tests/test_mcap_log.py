"""MCAP logs: round trip, rotation, metadata, crash and disk-full recovery, independent reader.

No mocks of MCAP: every test writes real files with :class:`service.storage.logger.McapLogger` and
reads them back with the ``mcap`` library (and once with the TypeScript ``@mcap/core``).
"""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from _ci import require, tmpfs
from mcap.reader import make_reader

from schemas.frames import decode_frame, encode_frame
from schemas.machine import load_machine
from schemas.records import BearingIndicators, IndicatorRecord
from service.storage.frame_codec import (
    decode_frame_message,
    encode_frame_message,
)
from service.storage.logger import McapLogger
from service.storage.reader import (
    iter_frames,
    iter_records,
    load_history,
    read_log_config,
    read_metadata,
)
from service.storage.record_codec import record_json_schema
from service.storage.recovery import recover_dir, recover_file
from service.storage.scan import ScanResult, is_clean, scan_file

REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000 * 10**9
FS = 20480.0
N = 2048


@pytest.fixture(scope="module")
def machine():
    return load_machine("paper-spur")


def make_frame(machine, sensor: str, seq: int, rng, n: int = N, rpm: float | None = 1500.0):
    raw = encode_frame(
        machine.machine,
        sensor,
        seq=seq,
        start_ns=T0 + round(seq * n / FS * 1e9),
        sample_rate_hz=FS,
        samples=rng.standard_normal(n).astype(np.float32),
        unit="g",
        rpm=rpm,
    )
    return raw, decode_frame(raw)


def make_record(machine, sensor: str, bearing: str, k: int, value: float = 1.0):
    ind = BearingIndicators(
        msb_se=value * k,
        msb_coherence=0.5,
        bpfo_envelope=0.25,
        rms=1.0,
        kurtosis=3.0,
        crest_factor=4.0,
        peak=4.0,
    )
    return IndicatorRecord(
        machine=machine.machine,
        sensor=sensor,
        bearing=bearing,
        window_start_ns=T0 + k * 10**9,
        window_s=1.0,
        rpm=1500.0,
        first_seq=k * 10,
        last_seq=k * 10 + 9,
        monitor="test",
        indicators=ind,
    )


# ---- round trip ------------------------------------------------------------------------------
class TestRoundTrip:
    def test_frames_and_records(self, tmp_path, machine):
        rng = np.random.default_rng(0)
        raws = []
        with McapLogger(tmp_path, machine, {"window_s": 1.0}, monitor_id="m1") as lg:
            for i in range(30):
                raw, fr = make_frame(machine, "acc1", i, rng, rpm=None if i % 2 else 1500.0)
                raws.append(raw)
                assert lg.write_frame(raw, fr, receive_ns=T0 + i)
                if i % 10 == 9:
                    assert lg.write_record(make_record(machine, "acc1", "B1", i // 10))
        assert lg.ok and lg.error is None
        (path,) = lg.files
        assert path.parent == tmp_path / machine.machine
        assert path.name.startswith(f"{machine.machine}-") and path.suffix == ".mcap"
        assert is_clean(path)
        frames = list(iter_frames(path))
        assert [f.raw for f in frames] == raws  # the frames as received, byte for byte
        assert [f.seq for f in frames] == list(range(30))
        assert frames[0].rpm == 1500.0 and frames[1].rpm is None
        assert frames[3].publish_time_ns == T0 + 3
        np.testing.assert_array_equal(frames[5].samples, decode_frame(raws[5]).samples)
        recs = list(iter_records(path))
        assert recs == [make_record(machine, "acc1", "B1", k) for k in range(3)]

    def test_mcap_library_sees_channels_schemas_times(self, tmp_path, machine):
        rng = np.random.default_rng(1)
        with McapLogger(tmp_path, machine, {}) as lg:
            raw, fr = make_frame(machine, "acc2", 7, rng)
            lg.write_frame(raw, fr, receive_ns=T0 + 123)
            lg.write_record(make_record(machine, "acc2", "B3", 2), receive_ns=T0 + 456)
        with open(lg.files[0], "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            msgs = list(reader.iter_messages())
        topics = {ch.topic: ch for ch in summary.channels.values()}
        assert set(topics) == {"/acc2/frames", "/B3/indicators"}
        assert topics["/acc2/frames"].message_encoding == "protobuf"
        assert topics["/B3/indicators"].message_encoding == "json"
        enc = {summary.schemas[ch.schema_id].encoding for ch in topics.values()}
        assert enc == {"protobuf", "jsonschema"}
        by_topic = {ch.topic: m for _s, ch, m in msgs}
        f = by_topic["/acc2/frames"]
        assert (f.log_time, f.publish_time, f.sequence) == (fr.start_ns, T0 + 123, 7)
        r = by_topic["/B3/indicators"]
        assert r.log_time == T0 + 2 * 10**9 + 10**9  # window end
        assert r.publish_time == T0 + 456
        assert json.loads(r.data)["indicators"]["msb_se"] == 2.0

    def test_json_schema_is_self_contained_and_numeric(self):
        schema = json.loads(record_json_schema())
        assert "$defs" not in json.dumps(schema) and "$ref" not in json.dumps(schema)
        props = schema["properties"]["indicators"]["properties"]
        vel = props.pop("velocity_rms")
        hf = props.pop("hf_energy")
        assert all(p["type"] == "number" for p in props.values())
        assert len(props) == 7
        assert {t["type"] for t in vel["anyOf"]} == {"number", "null"}  # absent: no accelerometer
        assert {t["type"] for t in hf["anyOf"]} == {"number", "null"}  # absent: band above fs/2

    def test_frame_with_samples_not_at_the_end_keeps_raw(self, tmp_path, machine):
        rng = np.random.default_rng(2)
        raw, fr = make_frame(machine, "acc1", 0, rng)
        odd = raw + b"trailer"  # not the wire format's layout: kept whole
        lf = decode_frame_message(encode_frame_message(odd, fr))
        assert lf.raw == odd
        lf2 = decode_frame_message(encode_frame_message(raw, fr))
        assert lf2.raw == raw and len(encode_frame_message(raw, fr)) < len(raw) + 200

    def test_non_finite_indicators_cannot_be_logged(self, machine):
        # Records are validated on construction: no NaN reaches the log or the wire.
        good = make_record(machine, "acc1", "B1", 1)
        with pytest.raises(ValueError, match="finite"):
            type(good.indicators)(**{**good.indicators.model_dump(), "msb_se": math.nan})


class TestMetadata:
    def test_machine_version_parameters(self, tmp_path, machine):
        import clearmon

        params = {"window_s": 10.0, "bearings": {"B1": {"nperseg": 4096}}}
        with McapLogger(tmp_path, machine, params, monitor_id="mon-7") as lg:
            pass
        meta = read_metadata(lg.files[0])
        assert meta["clearmon.machine"]["machine"] == machine.machine
        assert meta["clearmon.software"]["clearmon"] == clearmon.__version__
        assert meta["clearmon.software"]["monitor"] == "mon-7"
        cfg, back = read_log_config(lg.files[0])
        assert cfg == machine
        assert back == params

    def test_metadata_readable_in_a_cut_file(self, tmp_path, machine):
        rng = np.random.default_rng(3)
        lg = McapLogger(tmp_path, machine, {"x": 1}, flush_s=0.0)
        for i in range(5):
            lg.write_frame(*make_frame(machine, "acc1", i, rng))
        path = lg.files[0]
        cut = tmp_path / "cut.mcap"
        data = path.read_bytes()
        cut.write_bytes(data[: len(data) - 100])
        lg.close()
        assert read_log_config(cut)[0] == machine


# ---- rotation --------------------------------------------------------------------------------
class TestRotation:
    def test_by_size(self, tmp_path, machine):
        rng = np.random.default_rng(4)
        with McapLogger(
            tmp_path, machine, {}, rotate_bytes=200_000, chunk_size=50_000, flush_s=60
        ) as lg:
            for i in range(120):  # 120 x ~8 KiB of noise
                lg.write_frame(*make_frame(machine, "acc1", i, rng))
        assert len(lg.files) >= 3
        assert len(set(lg.files)) == len(lg.files)
        assert all(is_clean(p) for p in lg.files)
        assert all(p.stat().st_size < 200_000 + 120_000 for p in lg.files)
        seqs = [f.seq for f in iter_frames(tmp_path)]
        assert seqs == list(range(120))  # nothing lost or doubled; names sort in time order
        for p in lg.files:  # every file is self-contained: metadata and schemas
            assert read_log_config(p)[0] == machine

    def test_by_age(self, tmp_path, machine):
        rng = np.random.default_rng(5)
        with McapLogger(tmp_path, machine, {}, rotate_s=0.3, flush_s=60) as lg:
            for i in range(6):
                lg.write_frame(*make_frame(machine, "acc1", i, rng))
                time.sleep(0.2)
                lg.maybe_flush()
        assert len(lg.files) >= 3
        assert [f.seq for f in iter_frames(tmp_path)] == list(range(6))


# ---- history ---------------------------------------------------------------------------------
class TestHistory:
    def test_deduplicated_sorted_across_files(self, tmp_path, machine):
        for keys in ([3, 1, 2], [2, 4]):  # a replayed or re-logged window appears twice
            with McapLogger(tmp_path, machine, {}) as lg:
                for k in keys:
                    lg.write_record(make_record(machine, "acc1", "B1", k))
                    lg.write_record(make_record(machine, "acc1", "B2", k))
        hist = load_history(tmp_path, machine.machine)
        got = [(r.window_start_ns, r.bearing) for r in hist]
        assert got == sorted({(T0 + k * 10**9, b) for k in (1, 2, 3, 4) for b in ("B1", "B2")})
        assert load_history(tmp_path, "other-machine") == []
        assert load_history(tmp_path / "nowhere", machine.machine) == []


# ---- truncation and recovery -----------------------------------------------------------------
def _write_log(tmp_path, machine, n_frames=40, flush_every=5):
    rng = np.random.default_rng(6)
    lg = McapLogger(tmp_path, machine, {"p": 1}, flush_s=3600, chunk_size=10**9)
    for i in range(n_frames):
        lg.write_frame(*make_frame(machine, "acc1", i, rng, n=256))
        if i % flush_every == flush_every - 1:
            lg.write_record(make_record(machine, "acc1", "B1", i))
            lg.flush()  # one chunk per flush
    path = lg.files[0]
    lg.close()
    return path


class TestRecovery:
    def test_every_cut_reads_up_to_last_complete_chunk(self, tmp_path, machine):
        path = _write_log(tmp_path / "src", machine)
        data = path.read_bytes()
        full = [f.seq for f in iter_frames(path)]
        prev = -1
        for cut in range(0, len(data), 97):
            p = tmp_path / "cut.mcap"
            p.write_bytes(data[:cut])
            results: list[ScanResult] = []
            try:
                seqs = [f.seq for f in iter_frames(p, results)]
            except Exception as exc:  # only an unreadable header may raise
                assert cut < 30, (cut, exc)
                continue
            assert seqs == full[: len(seqs)]  # a prefix, never garbage
            assert len(seqs) >= prev  # monotone in the cut position
            prev = len(seqs)
            assert not results[0].complete and results[0].error
        assert prev >= 35  # the last cuts lose at most the final chunk

    def test_recover_file_makes_a_clean_indexed_file(self, tmp_path, machine):
        path = _write_log(tmp_path, machine)
        data = path.read_bytes()
        before = [f.raw for f in iter_frames(path)]
        path.write_bytes(data[: len(data) * 3 // 4])
        assert not is_clean(path)
        kept = [f.raw for f in iter_frames(path)]
        assert 0 < len(kept) < len(before) and kept == before[: len(kept)]
        out = recover_file(path)
        assert out == path and is_clean(path)
        assert [f.raw for f in iter_frames(path)] == kept
        meta = read_metadata(path)
        assert meta["clearmon.recovery"]["messages"] == str(len(kept) + len(kept) // 5)
        assert read_log_config(path)[0] == machine
        with open(path, "rb") as fh:  # the seeking reader works again
            assert len(list(make_reader(fh).iter_messages())) > 0

    def test_recover_keep_original_and_garbage(self, tmp_path, machine):
        path = _write_log(tmp_path, machine)
        path.write_bytes(path.read_bytes()[:-500])
        recover_file(path, keep_original=True)
        assert path.with_name(path.name + ".corrupt").exists() and is_clean(path)
        junk = tmp_path / machine.machine / f"{machine.machine}-junk.mcap"
        junk.write_bytes(b"not an mcap file")
        assert recover_dir(tmp_path, machine.machine) == [junk.with_name(junk.name + ".corrupt")]
        assert not junk.exists()


# ---- crash: SIGKILL mid-write ----------------------------------------------------------------
CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    sys.path.insert(0, {repo!r})
    from schemas.frames import encode_frame, decode_frame
    from schemas.machine import load_machine
    from schemas.records import BearingIndicators, IndicatorRecord
    from service.storage.logger import McapLogger
    m = load_machine("paper-spur")
    lg = McapLogger({log_dir!r}, m, {{}}, flush_s={flush_s})
    rng = np.random.default_rng(0)
    out = sys.stdout
    t0 = 1_700_000_000 * 10**9
    i = 0
    while True:
        raw = encode_frame(m.machine, "acc1", seq=i, start_ns=t0 + i * 10**8,
                           sample_rate_hz=20480.0,
                           samples=rng.standard_normal(2048).astype(np.float32), unit="g")
        lg.write_frame(raw, decode_frame(raw))
        out.write(f"F {{i}} {{time.time_ns()}}\\n")
        if i % 5 == 4:
            ind = BearingIndicators(msb_se=float(i), msb_coherence=0.5, bpfo_envelope=0.1,
                                    rms=1.0, kurtosis=3.0, crest_factor=4.0, peak=4.0)
            lg.write_record(IndicatorRecord(machine=m.machine, sensor="acc1", bearing="B1",
                            window_start_ns=t0 + (i - 4) * 10**8, window_s=0.5,
                            first_seq=i - 4, last_seq=i, indicators=ind))
            out.write(f"R {{i - 4}} {{time.time_ns()}}\\n")
        out.flush()
        lg.maybe_flush()
        i += 1
        time.sleep(0.005)
    """
)


def _run_and_kill(log_dir: Path, flush_s: float, run_s: float) -> tuple[list[tuple], int]:
    code = CHILD.format(repo=str(REPO), log_dir=str(log_dir), flush_s=flush_s)
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
    )
    lines: list[tuple] = []
    deadline = time.monotonic() + run_s
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            kind, n, t = line.split()
            lines.append((kind, int(n), int(t)))
            if time.monotonic() > deadline:
                break
        kill_ns = time.time_ns()
        proc.send_signal(signal.SIGKILL)
        rest = proc.stdout.read()  # lines already written before the kill
        for line in rest.splitlines():
            if line.count(" ") == 2:
                kind, n, t = line.split()
                lines.append((kind, int(n), int(t)))
    finally:
        proc.kill()
        proc.wait(10)
    return lines, kill_ns


@pytest.mark.slow
class TestCrash:
    FLUSH_S = 0.5

    def test_sigkill_loses_at_most_the_flush_interval(self, tmp_path, machine):
        lines, kill_ns = _run_and_kill(tmp_path, self.FLUSH_S, run_s=3.0)
        written_f = {n: t for k, n, t in lines if k == "F"}
        written_r = {n: t for k, n, t in lines if k == "R"}
        assert len(written_f) > 100
        (path,) = sorted((tmp_path / machine.machine).glob("*.mcap"))
        assert not is_clean(path)
        got_f = [f.seq for f in iter_frames(path)]
        hist = load_history(tmp_path, machine.machine)
        got_r = [(r.window_start_ns - T0) // 10**8 for r in hist]
        # what survived is a prefix of what was written, without duplicates
        assert got_f == sorted(written_f)[: len(got_f)]
        assert got_r == sorted(written_r)[: len(got_r)]
        lost_f = [t for n, t in written_f.items() if n not in set(got_f)]
        loss_s = (kill_ns - min(lost_f)) / 1e9 if lost_f else 0.0
        print(
            f"\ncrash loss: {len(lost_f)} frames, oldest lost written {loss_s:.3f} s before "
            f"the kill (flush_s {self.FLUSH_S})"
        )
        # slack for a loaded 2-core machine: the flush runs on the writer's own loop
        assert loss_s <= self.FLUSH_S + 0.5
        # restart: a new logger recovers the cut file; history has no duplicate
        with McapLogger(tmp_path, machine, {}) as lg:
            for r in hist[-3:]:  # a restarted monitor might re-log its last windows
                lg.write_record(r)
        assert is_clean(path)
        assert [f.seq for f in iter_frames(path)] == got_f
        hist2 = load_history(tmp_path, machine.machine)
        assert [(r.bearing, r.window_start_ns) for r in hist2] == [
            (r.bearing, r.window_start_ns) for r in hist
        ]


# ---- storage errors --------------------------------------------------------------------------
class _FailingFile:
    """A real file whose writes fail with ENOSPC once a byte budget is spent."""

    budget = 10**9

    def __init__(self, path: Path):
        self._f = open(path, "xb")

    def write(self, b):
        if _FailingFile.budget < len(b):
            raise OSError(errno.ENOSPC, "No space left on device (injected)")
        _FailingFile.budget -= len(b)
        return self._f.write(b)

    def __getattr__(self, name):
        return getattr(self._f, name)


class TestStorageErrors:
    def test_write_error_reported_then_resumed(self, tmp_path, machine):
        rng = np.random.default_rng(7)
        _FailingFile.budget = 60_000
        lg = McapLogger(tmp_path, machine, {}, flush_s=0.0, retry_s=0.05, opener=_FailingFile)
        results = [lg.write_frame(*make_frame(machine, "acc1", i, rng)) for i in range(20)]
        assert not lg.ok and "No space left" in lg.error
        assert results[0] and not all(results)
        lg.maybe_flush()  # still failing: no exception
        _FailingFile.budget = 10**9  # space returns
        time.sleep(0.06)
        lg.maybe_flush()
        assert lg.ok and lg.error is None
        assert lg.write_frame(*make_frame(machine, "acc1", 100, rng))
        lg.close()
        assert lg.messages_dropped > 0
        seqs = [f.seq for f in iter_frames(tmp_path)]
        assert 100 in seqs and seqs == sorted(set(seqs))

    def test_permission_denied_never_raises(self, tmp_path, machine):
        if os.geteuid() == 0:
            bad = tmp_path / "file-not-dir"
            bad.write_text("x")  # a file where the machine directory should go
            log_dir = bad
        else:
            log_dir = tmp_path / "ro"
            log_dir.mkdir()
            log_dir.chmod(0o500)
        lg = McapLogger(log_dir, machine, {}, retry_s=0.01)
        assert not lg.ok and lg.error
        rng = np.random.default_rng(8)
        assert not lg.write_frame(*make_frame(machine, "acc1", 0, rng))
        lg.maybe_flush()
        lg.close()

    def test_full_tmpfs(self, tmp_path, machine):
        mnt = tmp_path / "small"
        mnt.mkdir()
        with tmpfs(mnt):
            filler = mnt / "filler"
            filler.write_bytes(b"\0" * 600_000)
            rng = np.random.default_rng(9)
            lg = McapLogger(mnt, machine, {}, flush_s=0.0, retry_s=0.05, fsync=False)
            i = 0
            while lg.ok and i < 200:
                lg.write_frame(*make_frame(machine, "acc1", i, rng))
                i += 1
            assert not lg.ok and "No space left" in lg.error, lg.error
            first_error_at = i
            for _ in range(5):  # keeps failing quietly while the disk is full
                time.sleep(0.06)
                lg.write_frame(*make_frame(machine, "acc1", i, rng))
                i += 1
            assert not lg.ok
            filler.unlink()  # space returns
            time.sleep(0.06)
            lg.maybe_flush()
            assert lg.ok, lg.error
            for _ in range(3):
                assert lg.write_frame(*make_frame(machine, "acc1", i, rng))
                i += 1
            lg.close()
            assert lg.ok
            seqs = [f.seq for f in iter_frames(mnt)]
            assert seqs and seqs[-1] == i - 1 and seqs == sorted(set(seqs))
            assert first_error_at > 5
            # at the next start the cut file is recovered in place (space allowing)
            assert len(recover_dir(mnt, machine.machine)) == 1
            assert all(is_clean(p) for p in (mnt / machine.machine).glob("*.mcap"))


# ---- independent reader: TypeScript @mcap/core -----------------------------------------------
JS_DIR = REPO / "tests" / "js"
# Installed by .ci/run (`npm ci --prefix tests/js`), or here at first use; git-ignored.
NODE_MODULES = JS_DIR / "node_modules"


@pytest.fixture(scope="module")
def node() -> str:
    """``node`` with ``@mcap/core`` in tests/js/node_modules (skips without node/npm)."""
    exe, npm = shutil.which("node"), shutil.which("npm")
    require(exe and npm, "node/npm not installed")
    lock, installed = JS_DIR / "package-lock.json", NODE_MODULES / ".package-lock.json"
    fresh = installed.exists() and installed.stat().st_mtime >= lock.stat().st_mtime
    if not (fresh and (NODE_MODULES / "@mcap" / "core").is_dir()):
        r = subprocess.run(
            [npm, "ci", "--no-audit", "--no-fund", "--ignore-scripts"],
            cwd=JS_DIR,
            capture_output=True,
            text=True,
            timeout=300,
        )
        require(r.returncode == 0, f"npm ci in tests/js failed: {r.stderr[-500:]}")
    return exe


def _node_read(node: str, path: Path, mode: str) -> dict:
    r = subprocess.run(
        [node, str(JS_DIR / "read_mcap.cjs"), str(path), mode],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


class TestIndependentReader:
    def test_typescript_reader_counts_and_decodes(self, tmp_path, machine, node):
        rng = np.random.default_rng(10)
        with McapLogger(tmp_path, machine, {"a": 1}) as lg:
            for i in range(25):
                for s in ("acc1", "acc2"):
                    lg.write_frame(*make_frame(machine, s, i, rng, rpm=1490.0))
                if i % 5 == 0:
                    lg.write_record(make_record(machine, "acc1", "B1", i, value=0.5))
        path = lg.files[0]
        for mode in ("indexed", "stream"):
            out = _node_read(node, path, mode)
            assert out["counts"] == {"/acc1/frames": 25, "/acc2/frames": 25, "/B1/indicators": 5}
            assert out["encodings"]["/acc1/frames"] == "protobuf/protobuf"
            assert out["encodings"]["/B1/indicators"] == "json/jsonschema"
            first = out["decoded"]["/acc1/frames"]  # protobufjs, from the file's own schema
            want = decode_frame_message(
                next(m.data for c, m in scan_file(path) if c.topic == "/acc1/frames")
            )
            assert first["samples"] == first["n_samples"] == N
            assert first["first"] == pytest.approx(float(want.samples[0, 0]), rel=1e-7)
            assert first["start_ns"] == str(T0) and first["sample_rate_hz"] == FS
            assert first["rpm"] == 1490.0
            assert out["decoded"]["/B1/indicators"]["msb_se"] == 0.0
            assert out["metadata"][:3] == [
                "clearmon.machine",
                "clearmon.software",
                "clearmon.parameters",
            ]

    def test_typescript_reader_on_cut_and_recovered_file(self, tmp_path, machine, node):
        path = _write_log(tmp_path, machine)
        path.write_bytes(path.read_bytes()[:-2000])
        n_py = len(list(iter_frames(path)))
        out = _node_read(node, path, "stream")
        assert out["counts"]["/acc1/frames"] == n_py and not out["done"]
        recover_file(path)
        out = _node_read(node, path, "indexed")
        assert out["counts"]["/acc1/frames"] == n_py


# ---- the frame schema, read by google.protobuf -----------------------------------------------
class TestFrameSchemaWithGoogleProtobuf:
    """The logged FileDescriptorSet builds a message class that decodes the logged frames."""

    def _frames(self, machine):
        rng = np.random.default_rng(11)
        out = []
        for i, (rpm, eor, ridx, ch) in enumerate(
            [(1500.0, False, None, 1), (None, True, 7, 1), (1490.5, False, 0, 3)]
        ):
            x = rng.standard_normal((N, ch)).astype(np.float32)
            raw = encode_frame(
                machine.machine,
                "acc1",
                seq=2**40 + i,
                start_ns=T0 + i * 10**8,
                sample_rate_hz=FS,
                samples=x if ch > 1 else x[:, 0],
                unit="g",
                rpm=rpm,
                end_of_record=eor,
                record_index=ridx,
            )
            out.append((raw, decode_frame(raw)))
        raw, fr = out[0]
        out.append((raw + b"trailer", fr))  # does not split: kept whole in frame_raw
        return out

    def test_logged_frames_decode_through_the_logged_descriptor(self, tmp_path, machine):
        from google.protobuf import descriptor_pb2, descriptor_pool, message_factory, unknown_fields

        frames = self._frames(machine)
        with McapLogger(tmp_path, machine, {}) as lg:
            for raw, fr in frames:
                assert lg.write_frame(raw, fr)
        with open(lg.files[0], "rb") as fh:
            reader = make_reader(fh, validate_crcs=True)
            (schema,) = reader.get_summary().schemas.values()
            msgs = [m.data for _s, _c, m in reader.iter_messages(log_time_order=False)]
        assert (schema.name, schema.encoding) == ("clearmon.Frame", "protobuf")
        fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
        pool = descriptor_pool.DescriptorPool()
        for f in fds.file:
            pool.Add(f)
        desc = pool.FindMessageTypeByName("clearmon.Frame")
        assert desc.file.name == "clearmon/frame.proto"
        (proto,) = fds.file[0].message_type
        assert [(r.start, r.end) for r in proto.reserved_range] == [(14, 15)]
        assert 14 not in desc.fields_by_number
        assert {f.name: f.number for f in desc.fields} == {
            "machine": 1, "sensor": 2, "seq": 3, "start_ns": 4, "sample_rate_hz": 5,
            "n_samples": 6, "n_channels": 7, "rpm": 8, "end_of_record": 9,
            "record_index": 10, "unit": 11, "samples": 12, "frame_head": 13, "frame_raw": 15,
        }  # fmt: skip
        cls = message_factory.GetMessageClass(desc)
        assert len(msgs) == len(frames)
        for data, (raw, fr) in zip(msgs, frames, strict=True):
            m = cls.FromString(data)
            assert len(unknown_fields.UnknownFieldSet(m)) == 0  # every field is declared
            assert (m.machine, m.sensor, m.unit) == (fr.machine, fr.sensor, "g")
            assert (m.seq, m.start_ns, m.sample_rate_hz) == (fr.seq, fr.start_ns, FS)
            samples = np.asarray(fr.samples, dtype=np.float32).reshape(N, -1)
            assert (m.n_samples, m.n_channels) == samples.shape
            assert m.rpm == fr.rpm if fr.rpm is not None else math.isnan(m.rpm)
            assert m.end_of_record == fr.end_of_record
            assert m.record_index == (-1 if fr.record_index is None else fr.record_index)
            got = np.asarray(m.samples, dtype=np.float32)
            np.testing.assert_array_equal(got, samples.ravel())
            rebuilt = m.frame_raw or m.frame_head + got.astype("<f4").tobytes()
            assert rebuilt == raw  # the frame as received, byte for byte
            assert bool(m.frame_raw) == raw.endswith(b"trailer")


# ---- limits and errors -------------------------------------------------------------------------
class TestLimitsAndErrors:
    def test_a_record_longer_than_the_limit_is_not_read_by_any_reader(
        self, tmp_path, machine, caplog
    ):
        import logging
        import struct
        import tracemalloc

        from service.storage.layout import MAX_RECORD_BYTES

        with McapLogger(tmp_path, machine, {"p": 1}) as lg:
            lg.write_record(make_record(machine, "acc1", "B1", 1))
        path = lg.files[0]
        with open(path, "rb") as fh:
            index = {m.name: m for m in make_reader(fh).get_summary().metadata_indexes}
        data = bytearray(path.read_bytes())
        off = index["clearmon.software"].offset  # the second metadata record
        huge = 1 << 30  # 1 GiB: over our limit, under the library's default (4 GiB)
        assert MAX_RECORD_BYTES < huge < 4 << 30
        data[off + 1 : off + 9] = struct.pack("<Q", huge)
        path.write_bytes(bytes(data))
        assert is_clean(path)  # footer intact: read_metadata takes the seeking reader
        tracemalloc.start()
        try:
            with caplog.at_level(logging.DEBUG, logger="service.storage.reader"):
                meta = read_metadata(path)
            res = ScanResult(path)
            assert list(scan_file(path, res)) == []
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert peak < 64 << 20, peak  # nothing near the record's claimed length was allocated
        assert set(meta) == {"clearmon.machine"}  # what precedes the oversized record
        assert "metadata index unusable (RecordLengthLimitExceeded" in caplog.text
        assert res.error and res.error.startswith("RecordLengthLimitExceeded")

    def test_one_exception_tree_of_our_own(self, tmp_path):
        from mcap.exceptions import McapError

        from service.offline.audit_report import AuditInputError
        from service.storage.errors import FrameMessageError, LogReadError, StorageError

        assert issubclass(LogReadError, StorageError) and issubclass(AuditInputError, StorageError)
        assert not issubclass(StorageError, McapError)
        junk = tmp_path / "junk.mcap"
        junk.write_bytes(b"not an mcap file")
        with pytest.raises(LogReadError, match="not an MCAP file"):
            list(scan_file(junk))
        with pytest.raises(LogReadError, match="not an MCAP file"):
            read_metadata(junk)
        with pytest.raises(LogReadError, match=r"no clearmon\.machine"):
            read_log_config(junk, {})
        for bad, why in [
            (b"\x0a\xff", "truncated varint"),
            (b"\x62\x05abc", "run past the message"),
            (b"\x0b", "unsupported wire type 3"),
            (b"\x35\x01\x00\x00\x00", "0 sample bytes, expected 1 x 1 x 4"),
        ]:
            with pytest.raises(FrameMessageError, match=why):
                decode_frame_message(bad)
        with pytest.raises(ValueError, match="not ASCII"):  # a FrameMessageError is one too
            decode_frame_message(b"\x0a\x01\xff")


# ---- the package: one home per name ------------------------------------------------------------
def _defined_at_top(path: Path) -> set[str]:
    import ast

    names: set[str] = set()
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names |= {t.id for t in node.targets if isinstance(t, ast.Name)}
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names


def test_every_storage_name_is_imported_from_its_own_module():
    import ast

    homes = {
        f"service.storage.{f.stem}": _defined_at_top(f)
        for f in (REPO / "service" / "storage").glob("*.py")
        if f.stem != "__init__"
    }
    seen = 0
    for top in ("schemas", "service", "simulator", "dashboard_api", "clearmon", "bench", "tests"):
        for f in sorted((REPO / top).rglob("*.py")):
            if "node_modules" in f.parts:
                continue
            for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
                if not isinstance(node, ast.ImportFrom) or not (node.module or "").startswith(
                    "service.storage"
                ):
                    continue
                where = f"{f.relative_to(REPO)}:{node.lineno}"
                assert node.module in homes, f"{where}: import from {node.module}"
                for alias in node.names:
                    assert alias.name in homes[node.module], (
                        f"{where}: {alias.name} is not defined in {node.module}"
                    )
                    seen += 1
    assert seen > 50  # the walk found the importers
    for gone in ("service/mcap_log.py", "service/mcap_read.py", "service/mcap_writer.py"):
        assert not (REPO / gone).exists()
