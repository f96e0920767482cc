"""End to end over real processes on loopback: ``clearmon simulate --source dataset`` ->
``clearmon monitor`` -> trend queries, compared with ``analyze_array`` on the same samples;
hostile frames on the wire; SIGTERM closes the monitor cleanly."""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from _fixtures import MACHINE, gear_signal
from _util import clearmon, free_port, wait_for

from schemas import keys
from schemas.dataset import DatasetRecord, Manifest, write_manifest
from schemas.frames import encode_frame
from schemas.machine import machine_to_toml
from schemas.records import INDICATOR_NAMES, MonitorStatus, TrendReply
from service.analysis import analyze_array
from service.zenoh_io import loopback_options, open_node

FS = 5120.0
HOUR_NS = 3600 * 10**9
T0 = 1_600_000_000 * 10**9
RPMS = [1500.0, 1490.0, 1510.0]


@pytest.fixture
def dataset(tmp_path: Path) -> tuple[Path, list[np.ndarray]]:
    """Three hourly records of 2.2 s (three 1 s windows each, hop 0.5 s)."""
    d = tmp_path / "ds"
    d.mkdir()
    recs, data = [], []
    for i, rpm in enumerate(RPMS):
        x = gear_signal(int(2.2 * FS), FS, seed=10 + i)
        np.save(d / f"r{i:03d}.npy", x[:, None])
        data.append(x)
        recs.append(DatasetRecord(file=f"r{i:03d}.npy", start_ns=T0 + i * HOUR_NS, rpm=rpm))
    write_manifest(
        d,
        Manifest(
            machine="stream-rig", sample_rate_hz=FS, channels=["acc1"], unit="g", records=recs
        ),
    )
    return d, data


def test_simulate_monitor_trend_equals_batch(tmp_path, dataset):
    ds, data = dataset
    machine_file = tmp_path / "stream-rig.toml"
    machine_file.write_text(machine_to_toml(MACHINE))
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    mon = clearmon(
        "monitor",
        "--machine",
        str(machine_file),
        "--log-dir",
        str(tmp_path / "logs"),
        "--monitor-id",
        "pipe",
        "--status-interval",
        "0.5",
        "--listen",
        ep,
        log_level="INFO",
    )
    try:
        with open_node(loopback_options(port, serve=False)) as client:
            statuses: list[MonitorStatus] = []
            client.subscribe(
                keys.status("stream-rig", "pipe"),
                lambda k, p: statuses.append(MonitorStatus.model_validate_json(p)),
            )
            assert wait_for(lambda: client.alive(keys.alive("stream-rig", "pipe")) != [], 30.0)
            sim = clearmon(
                "simulate",
                "--machine",
                str(machine_file),
                "--source",
                "dataset",
                "--dataset",
                str(ds),
                "--rate",
                "max",
                "--frame-s",
                "0.1",
                "--connect",
                ep,
                log_level="INFO",
            )
            out, _ = sim.communicate(timeout=60)
            assert sim.returncode == 0, out

            expected = {
                (r.start_ns, b): (ind, r.rpm)
                for i, x in enumerate(data)
                for r in analyze_array(
                    x, FS, MACHINE, "acc1", rpm=RPMS[i], start_ns=T0 + i * HOUR_NS
                )
                for b, ind in r.bearings.items()
            }
            assert len(expected) == 3 * 3 * 2

            def trend(bearing, indicator):
                (reply,) = client.get(keys.trend("stream-rig", bearing), {"indicator": indicator})
                assert reply.ok, reply.payload
                return TrendReply.model_validate_json(reply.payload)

            assert wait_for(lambda: trend("B1", "msb_se").total == 9), trend("B1", "msb_se")
            for bearing in ("B1", "B3"):
                for name in INDICATOR_NAMES:
                    r = trend(bearing, name)
                    assert r.total == 9  # one point per window: 3 records x 3 windows
                    for p in r.points:
                        ind, _ = expected[(p.t_ns, bearing)]
                        assert p.value == getattr(ind, name), (bearing, name, p.t_ns)
            # record start times were kept: hourly, while the replay took seconds
            starts = sorted({p.t_ns for p in trend("B1", "rms").points})
            assert starts[0] == T0 and starts[3] == T0 + HOUR_NS

            # hostile frames on the wire: counted by reason, the monitor stays up
            good = encode_frame("stream-rig", "acc1", 0, T0, FS, np.zeros(64, np.float32))
            pub = client.publisher(keys.frames("stream-rig", "acc1"))
            ghost = client.publisher(keys.frames("stream-rig", "ghost"))
            bad_version = bytearray(good)
            bad_version[4] = 7
            for raw in (
                good[:40],
                bytes(bad_version),
                good[:-4] + b"\x00\x00\xc0\x7f",
                good + b"\0\0",
            ):
                pub.put(raw)
            ghost.put(encode_frame("stream-rig", "ghost", 0, T0, FS, np.zeros(64, np.float32)))
            want = {
                "truncated_header",
                "unsupported_version",
                "non_finite_samples",
                "payload_size_mismatch",
                "unknown_sensor",
            }
            assert wait_for(lambda: statuses and want <= set(statuses[-1].frames_dropped)), (
                statuses[-1:]
            )
            last = statuses[-1]
            assert all(last.frames_dropped[r] == 1 for r in want), last.frames_dropped
            assert last.windows_computed == 9 and last.storage_ok
            assert mon.poll() is None
            assert trend("B3", "peak").total == 9
    finally:
        mon.send_signal(signal.SIGTERM)
        try:
            out, _ = mon.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            mon.kill()
            out, _ = mon.communicate()
            pytest.fail("monitor did not stop on SIGTERM:\n" + out)
    assert mon.returncode == 0, out
    assert "monitor pipe stopped" in out
    logs = list((tmp_path / "logs" / "stream-rig").glob("*.mcap"))
    assert logs, out


def test_simulate_max_without_subscriber_fails(tmp_path, dataset):
    ds, _ = dataset
    machine_file = tmp_path / "m.toml"
    machine_file.write_text(machine_to_toml(MACHINE))
    port = free_port()
    sim = clearmon(
        "simulate",
        "--machine",
        str(machine_file),
        "--dataset",
        str(ds),
        "--rate",
        "max",
        "--wait-s",
        "0.5",
        "--listen",
        f"tcp/127.0.0.1:{port}",
        log_level="INFO",
    )
    out, _ = sim.communicate(timeout=60)
    assert sim.returncode == 1 and "no subscriber" in out


# ---- pieces of the publisher and the transport config -----------------------------------------
def test_frames_of_records_keep_times_and_mark_record_ends(dataset):
    from schemas.frames import decode_frame
    from schemas.machine import machine_from_dict
    from simulator.publisher import dataset_records, frames_of_records

    ds, data = dataset
    d = MACHINE.model_dump(mode="json", exclude_none=True)
    d["sensors"].append({"id": "acc2", "sample_rate_hz": FS})
    m2 = machine_from_dict(d)
    recs = list(dataset_records(ds, m2, limit=2))
    assert [r.sensors for r in recs] == [("acc1",), ("acc1",)]  # acc2 is not in the dataset
    out = [decode_frame(f.payload) for f in frames_of_records(recs, "stream-rig", 0.1)]
    assert [f.seq for f in out] == list(range(len(out)))  # one run of numbers across records
    per_rec = -(-int(2.2 * FS) // 512)
    assert len(out) == 2 * per_rec
    assert [i for i, f in enumerate(out) if f.end_of_record] == [per_rec - 1, 2 * per_rec - 1]
    assert out[per_rec].start_ns == T0 + HOUR_NS and out[per_rec].record_index == 1
    assert out[1].start_ns == T0 + round(512 / FS * 1e9) and out[0].rpm == RPMS[0]
    np.testing.assert_array_equal(np.concatenate([f.samples[:, 0] for f in out[:per_rec]]), data[0])


def test_parse_rate():
    from service.offline.replay import parse_rate

    assert parse_rate("realtime") == 1.0 and parse_rate("max") is None
    assert parse_rate("60") == 60.0
    for bad in ("0", "-2", "fast", "nan"):
        with pytest.raises(ValueError):
            parse_rate(bad)


def test_default_config_is_loopback_only():
    import json

    from service.zenoh_io import DEFAULT_ENDPOINT, TransportOptions, build_config

    serve = build_config(TransportOptions(serve=True))
    assert json.loads(serve.get_json("listen/endpoints")) == [DEFAULT_ENDPOINT]
    assert json.loads(serve.get_json("scouting/multicast/enabled")) is False
    assert json.loads(serve.get_json("scouting/gossip/enabled")) is False
    client = build_config(TransportOptions())
    assert json.loads(client.get_json("listen/endpoints")) == []
    assert json.loads(client.get_json("connect/endpoints")) == [DEFAULT_ENDPOINT]
    with pytest.raises(ValueError, match="mode"):
        build_config(TransportOptions(mode="broker"))


def test_transport_flags():
    import argparse

    from clearmon.commands._common import add_transport_arguments
    from service.zenoh_io import transport_from_args

    p = argparse.ArgumentParser()
    add_transport_arguments(p)
    a = p.parse_args(["--connect", "tcp/127.0.0.1:1,tcp/127.0.0.1:2", "--mode", "client"])
    opts = transport_from_args(a, serve=False)
    assert opts.connect == ("tcp/127.0.0.1:1", "tcp/127.0.0.1:2") and opts.mode == "client"
    assert opts.endpoints() == ([], ["tcp/127.0.0.1:1", "tcp/127.0.0.1:2"])
