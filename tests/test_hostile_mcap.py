"""Crafted MCAP logs that expand far beyond their size: ``clearmon audit`` and ``clearmon replay``
refuse them within seconds, in bounded memory, naming the file and the rule; and both stop
promptly on SIGTERM.

Every hostile file starts as a genuine log (metadata, the frames channel, a few frames) whose
summary is replaced by chunks built here: zstd and lz4 chunks declaring and holding 1 GiB, chunks
declaring 1 MiB and holding 1 GiB, a chunk holding one frame message larger than the 16 MiB frame
limit. The commands run as real processes; their peak resident memory is read with
``getrusage(RUSAGE_CHILDREN)`` in a small parent process of their own.
"""

from __future__ import annotations

import json
import signal
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import lz4.frame
import numpy as np
import pytest
import zstandard
from _util import free_port

from schemas.frames import MAX_FRAME_BYTES, decode_frame, encode_frame
from schemas.machine import load_machine
from service.storage.chunks import decompress_chunk, iter_chunk_records
from service.storage.errors import CorruptLogError
from service.storage.layout import MAX_CHUNK_BYTES, MCAP_MAGIC
from service.storage.logger import McapLogger
from service.storage.scan import ScanResult, scan_file

MiB = 1 << 20
GiB = 1 << 30
#: What a refused command may take (the issue's bound).
RSS_LIMIT_MB = 300
#: What a refusal may take, start-up of the process included (s).
REFUSE_S = 15.0
T0 = 1_700_000_000 * 10**9

#: Runs a command, then prints its exit code and peak RSS (kB) as JSON on the last line.
_RUN_AND_MEASURE = """
import json, resource, subprocess, sys, time
t = time.monotonic()
p = subprocess.Popen(sys.argv[1:], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
try:
    out, err = p.communicate(timeout=float({timeout}))
except subprocess.TimeoutExpired:
    p.kill()
    out, err = p.communicate()
dt = time.monotonic() - t
sys.stdout.write(out)
sys.stderr.write(err)
ru = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({{"rc": p.returncode, "maxrss_kb": ru.ru_maxrss, "s": dt}}))
"""


def measured(*args: str, timeout: float = 40.0) -> tuple[dict, str, str]:
    """Run ``clearmon ARGS``; return (exit code, peak RSS in kB, seconds), stdout, stderr."""
    cmd = [sys.executable, "-m", "clearmon.cli", *args]
    p = subprocess.run(
        [sys.executable, "-c", _RUN_AND_MEASURE.format(timeout=timeout), *cmd],
        capture_output=True,
        text=True,
        timeout=timeout + 30,
    )
    lines = p.stdout.rstrip("\n").split("\n")
    return json.loads(lines[-1]), "\n".join(lines[:-1]), p.stderr


# ---- building files ---------------------------------------------------------------------------
def _record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


def chunk_record(compressed: bytes, compression: str, declared: int, crc: int = 0) -> bytes:
    """An MCAP chunk record (opcode 0x06) holding ``compressed`` and declaring ``declared``."""
    comp = compression.encode()
    body = (
        struct.pack("<QQQI", T0, T0 + 10**9, declared, crc)
        + struct.pack("<I", len(comp))
        + comp
        + struct.pack("<Q", len(compressed))
        + compressed
    )
    return _record(0x06, body)


def message_record(channel_id: int, data_len: int) -> bytes:
    """A message record (opcode 0x05) with ``data_len`` zero bytes of data."""
    head = struct.pack("<HIQQ", channel_id, 0, T0, T0)
    return struct.pack("<BQ", 0x05, len(head) + data_len) + head + bytes(data_len)


def zstd_zeros(n: int, step: int = 8 * MiB) -> bytes:
    """``n`` zero bytes, zstd-compressed as a stream (never held uncompressed)."""
    cobj = zstandard.ZstdCompressor(level=1).compressobj()
    block = bytes(step)
    out = [cobj.compress(block) for _ in range(n // step)]
    out.append(cobj.compress(bytes(n % step)))
    out.append(cobj.flush())
    return b"".join(out)


def lz4_zeros(n: int, step: int = 8 * MiB) -> bytes:
    """``n`` zero bytes as one lz4 frame, compressed as a stream."""
    comp = lz4.frame.LZ4FrameCompressor()
    block = bytes(step)
    out = [comp.begin()]
    out += [comp.compress(block) for _ in range(n // step)]
    out.append(comp.compress(bytes(n % step)))
    out.append(comp.flush())
    return b"".join(out)


def _walk(data: bytes):
    pos = len(MCAP_MAGIC)
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        yield pos, opcode
        pos += 9 + length


def genuine_log(d: Path, n_frames: int = 5, n: int = 2048) -> Path:
    """A small genuine log of the ``paper-spur`` machine (frames of sensor ``acc1``)."""
    machine = load_machine("paper-spur")
    rng = np.random.default_rng(3)
    fs = machine.sensors[0].sample_rate_hz
    with McapLogger(d, machine, {"p": 1}, monitor_id="hostile-test") as lg:
        for i in range(n_frames):
            raw = encode_frame(
                machine.machine,
                "acc1",
                seq=i,
                start_ns=T0 + round(i * n / fs * 1e9),
                sample_rate_hz=fs,
                samples=rng.standard_normal(n).astype(np.float32),
                unit="g",
                rpm=1500.0,
            )
            lg.write_frame(raw, decode_frame(raw), receive_ns=T0 + i * 10**8)
    return lg.files[0]


def hostile(base: Path, out: Path, *chunks: bytes) -> Path:
    """``base`` with its summary replaced by ``chunks``, then a data end and a footer."""
    data = base.read_bytes()
    end = next(pos for pos, op in _walk(data) if op == 0x0F)  # the data end record
    tail = _record(0x0F, struct.pack("<I", 0)) + _record(0x02, struct.pack("<QQI", 0, 0, 0))
    out.write_bytes(data[:end] + b"".join(chunks) + tail + MCAP_MAGIC)
    return out


def frames_channel(path: Path) -> int:
    return next(
        it.id
        for it in scan_file(path, raw_records=True)
        if getattr(it, "topic", "") == "/acc1/frames"
    )


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("hostile")
    base = genuine_log(d / "base")
    cid = frames_channel(base)
    zero_1g_zstd = zstd_zeros(GiB)
    zero_1g_lz4 = lz4_zeros(GiB)
    big_msg = message_record(cid, MAX_FRAME_BYTES + MiB)  # 17 MiB of data on /acc1/frames
    made = {
        # declared and actual size 1 GiB
        "zstd-huge": chunk_record(zero_1g_zstd, "zstd", GiB),
        "lz4-huge": chunk_record(zero_1g_lz4, "lz4", GiB),
        # declared 1 MiB, actual 1 GiB
        "zstd-lie": chunk_record(zero_1g_zstd, "zstd", MiB),
        "lz4-lie": chunk_record(zero_1g_lz4, "lz4", MiB),
        # one frame message over the frame limit, in an honest chunk
        "big-frame": chunk_record(
            zstandard.compress(big_msg, 1),
            "zstd",
            len(big_msg),
            zlib.crc32(big_msg),
        ),
    }
    out = {"base": base}
    for name, chunk in made.items():
        out[name] = hostile(base, d / f"{name}.mcap", chunk)
    return out


# ---- the library functions --------------------------------------------------------------------
class TestChunks:
    def test_declared_size_over_the_limit_is_refused_before_decompressing(self, files):
        res = ScanResult(files["zstd-huge"])
        frames = [m for m in scan_file(files["zstd-huge"], res)]
        assert len(frames) == 5  # the genuine frames before the hostile chunk
        assert res.corrupt and not res.complete
        assert (
            f"declares {GiB} bytes uncompressed, over the limit of {MAX_CHUNK_BYTES}" in res.error
        )

    def test_a_lying_chunk_stops_one_byte_past_its_declared_size(self, files):
        for name in ("zstd-lie", "lz4-lie"):
            res = ScanResult(files[name])
            list(scan_file(files[name], res))
            assert res.corrupt, name
            assert f"declares {MiB} bytes uncompressed but holds more than {MiB + 1}" in res.error

    def test_records_inside_a_chunk_stay_inside_it(self):
        from mcap.records import Chunk

        def chunk(payload: bytes) -> Chunk:
            return Chunk("", payload, T0, T0, 0, len(payload))

        ok = message_record(1, 10)
        assert [len(m.data) for m in iter_chunk_records(chunk(ok + ok))] == [10, 10]
        past = ok[:1] + struct.pack("<Q", 10**12) + ok[9:]  # claims 1 TB
        with pytest.raises(CorruptLogError, match="claims 1000000000000 bytes, past the chunk"):
            list(iter_chunk_records(chunk(past)))
        short = struct.pack("<BQ", 0x05, 3) + b"abc"  # a message shorter than its fields
        with pytest.raises(CorruptLogError, match="shorter than its 22 bytes"):
            list(iter_chunk_records(chunk(short)))
        with pytest.raises(CorruptLogError, match="holds only schema, channel and message"):
            list(iter_chunk_records(chunk(bytes(9 * 4))))  # zero-filled: opcode 0
        with pytest.raises(CorruptLogError, match="holds only 5"):
            decompress_chunk(Chunk("zstd", zstandard.compress(b"12345"), T0, T0, 0, 6))
        with pytest.raises(CorruptLogError, match="not zstd, lz4 or none"):
            decompress_chunk(Chunk("bz2", b"", T0, T0, 0, 0))


# ---- the commands -----------------------------------------------------------------------------
def _replay_args(path: Path, rate: str = "max") -> list[str]:
    """``clearmon replay`` of ``path``, listening on a free loopback port (scouting is off)."""
    port = free_port()
    return ["replay", str(path), "--rate", rate, "--wait-subscribers", "0", "--linger", "0",
            "--listen", f"tcp/127.0.0.1:{port}"]  # fmt: skip


CASES = {
    "zstd-huge": "over the limit of 67108864 bytes (MAX_CHUNK_BYTES)",
    "lz4-huge": "over the limit of 67108864 bytes (MAX_CHUNK_BYTES)",
    "zstd-lie": f"declares {MiB} bytes uncompressed but holds more than",
    "lz4-lie": f"declares {MiB} bytes uncompressed but holds more than",
    "big-frame": f"frame message of {MAX_FRAME_BYTES + MiB} bytes on /acc1/frames, over the limit",
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("command", ["audit", "replay"])
def test_refused_quickly_in_bounded_memory(files, name, command):
    path = files[name]
    assert path.stat().st_size < 6 * MiB  # small files...
    args = ["audit", str(path)] if command == "audit" else _replay_args(path)
    m, out, err = measured(*args)
    # ... refused: non-zero exit, the file and the rule named, no traceback
    assert m["rc"] == 2, (m, out, err)
    assert f"refused {path}" in err and CASES[name] in err, err
    assert "Traceback" not in err
    assert m["maxrss_kb"] < RSS_LIMIT_MB * 1024, m  # ... in bounded memory
    assert m["s"] < REFUSE_S, m  # ... promptly
    if command == "audit":
        assert "PASS" not in out and "FAIL" in out and f"REFUSED {path}" in out


@pytest.mark.slow
def test_the_genuine_log_still_passes(files):
    m, out, err = measured("audit", str(files["base"]))
    assert m["rc"] == 0 and "PASS" in out, (m, out, err)
    m, out, err = measured(*_replay_args(files["base"]))
    assert m["rc"] == 0 and "replayed 5 frames" in out, (m, out, err)


# ---- stopping ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def large_log(tmp_path_factory) -> Path:
    """A valid log of 6000 frames of 0.1 s (600 s of signal, ~50 MB)."""
    d = tmp_path_factory.mktemp("large")
    return genuine_log(d, n_frames=6000, n=2048)


def _stop_after_start(args: list[str], ready: str) -> tuple[int, float, str]:
    """Start ``clearmon ARGS``, wait for ``ready`` in its log, SIGTERM it; (rc, s to exit, log)."""
    p = subprocess.Popen(
        [sys.executable, "-m", "clearmon.cli", "--log-level", "INFO", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    assert p.stdout is not None
    for line in p.stdout:
        lines.append(line)
        if ready in line:
            break
    time.sleep(0.5)  # well into the work
    assert p.poll() is None, "".join(lines)
    t = time.monotonic()
    p.send_signal(signal.SIGTERM)
    try:
        rest, _ = p.communicate(timeout=10)
    finally:
        p.kill()
    return p.returncode, time.monotonic() - t, "".join(lines) + rest


@pytest.mark.slow
def test_sigterm_stops_a_replay_promptly(large_log):
    rc, dt, log = _stop_after_start(_replay_args(large_log, "realtime"), "replaying")
    assert rc == 130 and dt < 3.0, (rc, dt, log)


@pytest.mark.slow
def test_sigterm_stops_an_audit_promptly(large_log, tmp_path):
    # Ten names for the one large log (hard links, no extra disk), as a rotated log directory
    # would hold them: 6000 s of signal, about 6 s of auditing here, while one file alone audits
    # in 0.5-0.8 s, which a fixed wait can outlast (it did: the audit had passed before the signal).
    d = tmp_path / large_log.parent.name
    d.mkdir()
    stem = large_log.stem.rsplit("-", 1)[0]
    for i in range(10):
        (d / f"{stem}-{i}.mcap").hardlink_to(large_log)
    rc, dt, log = _stop_after_start(["audit", str(d)], "auditing")
    assert rc == 130 and dt < 3.0, (rc, dt, log)
    assert "INTERRUPTED" in log and "PASS" not in log
