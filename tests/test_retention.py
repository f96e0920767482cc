"""Retention (docs/storage.md, "Retention"): the ``[retention]`` section, whole frames files
removed by the policy from real logs, the removal log, the audit of what is kept, and a real
monitor on loopback Zenoh applying it at rotation."""

from __future__ import annotations

import json
import time
import tomllib

import pytest
from _fixtures import MACHINE as STREAM_RIG
from _fixtures import gear_signal
from _util import wait_for
from test_audit import FS as AUDIT_FS
from test_audit import T0, N, short_machine, write_log
from test_monitor import FS, frames_of

from schemas import keys
from schemas.errors import ConfigError
from schemas.machine import load_machine, machine_from_dict, machine_to_toml
from service.historian.url import open_historian
from service.monitor import Monitor, MonitorSettings
from service.monitor.persistence import historian_changes
from service.offline.audit import audit
from service.storage.layout import META_SPANS, REMOVAL_LOG, file_kind
from service.storage.reader import iter_records, log_files, read_metadata
from service.storage.retention import Retention, RetentionPolicy, read_removals, read_spans
from service.zenoh_io import loopback_options, open_node

MACHINE = short_machine()
FAR_FUTURE = 4_000_000_000 * 10**9


def _with(section: dict) -> dict:
    d = tomllib.loads(machine_to_toml(load_machine("paper-spur")))
    d["retention"] = section
    return d


def test_section_validated_with_file_field_and_rule():
    cfg = machine_from_dict(_with({"raw_max_age_h": 24, "snapshot_every_h": 0.5}), "m.toml")
    assert cfg.retention.limits_raw and cfg.retention.keep_around_changes_s == 600.0
    default = load_machine("paper-spur").retention  # default: raw 24 h, snapshots, changes
    assert default.limits_raw and default.raw_max_age_h == 24.0
    assert default.snapshot_every_h == 1.0 and default.records_max_age_d is None
    keep = machine_from_dict(_with({"raw_max_age_h": 0}), "m.toml").retention
    assert not keep.limits_raw  # raw_max_age_h = 0: nothing deleted
    assert RetentionPolicy.from_config(keep).raw_max_age_s is None
    assert not RetentionPolicy.from_config(default, keep_raw=True).limits_raw  # --keep-raw
    # the section survives the TOML written into every log file
    again = machine_from_dict(tomllib.loads(machine_to_toml(cfg)))
    assert again.retention == cfg.retention
    with pytest.raises(ConfigError) as e:
        machine_from_dict(_with({"raw_max_age_h": -1, "raw_max_bytez": 5}), "m.toml")
    msg = str(e.value)
    assert "m.toml: retention.raw_max_age_h: Input should be greater than or equal to 0" in msg
    assert "m.toml: retention.raw_max_bytez: Extra inputs are not permitted" in msg
    pol = RetentionPolicy.from_config(cfg.retention, raw_max_bytes=10)
    assert pol.raw_max_age_s == 24 * 3600 and pol.raw_max_bytes == 10  # flags override


def test_policy_removes_whole_frames_files_and_the_audit_checks_what_is_kept(tmp_path):
    n = write_log(
        tmp_path,
        MACHINE,
        n_frames=160,
        split_frames=True,
        rotate_bytes=400_000,
        chunk_size=30_000,
    )
    mdir = tmp_path / MACHINE.machine
    frames = sorted(log_files(tmp_path, "frames"), key=lambda p: read_spans(p)[0]["acc1"][0])
    records = log_files(tmp_path, "records")
    assert len(frames) >= 5
    spans = [read_spans(p)[0] for p in frames]
    # every file says where its sensors' runs began: the first one at its own start
    a0, a1 = (json.loads(read_metadata(p)[META_SPANS]["acc1"]) for p in frames[:2])
    assert a0["offset_samples"] == 0 and a1["anchor_ns"] == a0["anchor_ns"] == a0["first_ns"]
    assert a1["offset_samples"] == a0["frames"] * 2048  # the samples of the run before it
    # keep a middle file (a state change inside it) and the open file
    keep = frames[3]
    lo, _ = spans[3]["acc1"]
    ret = Retention(
        mdir, RetentionPolicy(raw_max_age_s=3600.0, keep_around_changes_s=0.0, snapshot_every_s=0.0)
    )
    ret.changes.append((lo + 1, lo + 2))
    opened = frames[-1]
    sizes = {p: p.stat().st_size for p in frames}
    removed = ret.apply([opened], now_ns=FAR_FUTURE)
    gone = [r.path for r in removed]
    assert keep not in gone and opened not in gone and all(p.exists() for p in records)
    assert sorted(gone) == sorted(set(frames) - {keep, opened})
    assert ret.removed_files == len(gone) and ret.removed_bytes == sum(sizes[p] for p in gone)
    log = read_removals(mdir)
    assert [e["path"] for e in log] == [p.name for p in gone]
    assert all(
        e["bytes"] == sizes[mdir / e["path"]] and "raw_max_age_h" in e["reason"] for e in log
    )
    assert set(log[0]["spans"]) == {s.id for s in MACHINE.sensors}
    assert (mdir / REMOVAL_LOG).is_file()
    # the records are whole
    assert sum(1 for _ in iter_records(tmp_path)) == n
    # the audit: the windows of the kept files (one after a removed file: its run anchor)
    # recomputed bit for bit, the others not checked because retention removed their frames
    rep = audit(tmp_path)
    assert rep.mismatches == 0 and rep.unverified == 0 and rep.missing == 0
    assert rep.records_compared > 0 and rep.records_exact == rep.records_compared
    assert rep.records_compared + rep.removed_by_retention == n
    assert rep.files_removed == len(gone)
    assert "windows not checked: frames removed by retention" in rep.summary()
    assert rep.passed() and not rep.passed(strict=True)
    # the windows checked: only those whose frames are wholly in the kept files
    kept_spans = [read_spans(p)[0] for p in (keep, opened)]
    print(
        "records",
        n,
        "compared",
        rep.records_compared,
        "removed",
        rep.removed_by_retention,
        "files removed",
        len(gone),
        "bytes removed",
        ret.removed_bytes,
        "kept spans",
        kept_spans,
    )
    # nothing more to remove; a second pass finds the kept files kept
    assert ret.apply([opened], now_ns=FAR_FUTURE) == []


def test_snapshot_and_size_rules(tmp_path):
    write_log(
        tmp_path, MACHINE, n_frames=120, split_frames=True, rotate_bytes=120_000, chunk_size=30_000
    )
    mdir = tmp_path / MACHINE.machine
    frames = log_files(tmp_path, "frames")
    spans = {p: read_spans(p)[0]["acc1"] for p in frames}
    total = sum(p.stat().st_size for p in frames)
    # a 1-byte budget, snapshots every 4 s of signal: only the file holding each interval's
    # first frame (and the next one when that frame's 1 s window runs into it) is kept
    step = round(4.0 * 1e9)
    ret = Retention(
        mdir, RetentionPolicy(raw_max_bytes=1, keep_around_changes_s=0.0, snapshot_every_s=4.0)
    )
    ret.window_ns = round(MACHINE.indicator.window_s * 1e9)
    first = min(lo for lo, _ in spans.values())
    removed = ret.apply(now_ns=first)
    kept = [p for p in frames if p.exists()]
    starts = [T0 + round(i * N / AUDIT_FS * 1e9) for i in range(120)]
    last = max(hi for _, hi in spans.values())
    for k in range(first // step, last // step + 1):
        t = min((x for x in starts if x >= k * step), default=None)
        if t is None:
            continue
        (holder,) = [p for p, (lo, hi) in spans.items() if lo <= t < hi]
        assert holder in kept, (k, holder)
    assert removed and len(kept) < len(frames) / 2
    assert len(removed) + len(kept) == len(frames)
    assert sum(p.stat().st_size for p in kept) + ret.removed_bytes == total
    assert all("raw_max_bytes" in r.reason for r in removed)
    # no raw limit: nothing is ever removed
    assert Retention(mdir, RetentionPolicy()).apply(now_ns=FAR_FUTURE) == []


def test_records_max_age_removes_record_files_and_frames_kept_as_long_as_them(tmp_path):
    """records_max_age_d: whole closed record files whose last record is older go, and the
    frames files older than it too, snapshots and state changes included (they are kept as
    long as the records, not longer); the records left are exactly those of the kept files."""
    n = write_log(
        tmp_path, MACHINE, n_frames=120, split_frames=True, rotate_bytes=12_000, chunk_size=3000
    )
    mdir = tmp_path / MACHINE.machine
    rec_files = sorted(log_files(tmp_path, "records"), key=lambda p: read_spans(p)[0]["records"])
    frames = log_files(tmp_path, "frames")
    assert len(rec_files) >= 3 and len(frames) >= 10
    per_file = [sum(1 for _ in iter_records(p)) for p in rec_files]
    assert sum(per_file) == n
    ends = [read_spans(p)[0]["records"][1] for p in rec_files]
    age_s = 86400.0
    k = len(rec_files) // 2  # files 0..k-1 end before the cutoff
    now = ends[k - 1] + round(age_s * 1e9) + 1
    ret = Retention(
        mdir,
        RetentionPolicy(raw_max_age_s=None, snapshot_every_s=3600.0, records_max_age_s=age_s),
    )
    ret.changes.append((T0, T0 + 1))  # a state change at the start: kept by the raw rules only
    f_ends = {p: max(hi for _, hi in read_spans(p)[0].values()) for p in frames}
    removed = ret.apply(now_ns=now)
    gone = {r.path for r in removed}
    cutoff = now - round(age_s * 1e9)
    assert gone == set(rec_files[:k]) | {p for p, e in f_ends.items() if e < cutoff}
    assert all("records_max_age_d (1 d)" in r.reason for r in removed)
    left = sum(1 for _ in iter_records(tmp_path))
    assert left == n - sum(per_file[:k]) == sum(per_file[k:])
    log = read_removals(mdir)
    assert sorted(e["path"] for e in log) == sorted(p.name for p in gone)
    assert {e["kind"] for e in log} == {"records", "frames"}
    assert ret.apply(now_ns=now) == []  # nothing more
    print("records", n, "per file", per_file, "removed", k, "record files,", len(gone) - k,
          "frames files; left", left)  # fmt: skip


def test_restart_reads_only_the_record_files_that_can_keep_frames(tmp_path):
    """``Retention.observe_logs`` (a monitor's start): the record files that overlap no
    removable frames file are skipped, and the changes read keep exactly what reading every
    record keeps; without them the kept files would go."""

    def alarm(kind, i, obj):  # records 40..45 (the second record file) in alarm
        if kind == "record" and 40 <= i < 46:
            return obj.model_copy(
                update={"health": obj.health.model_copy(update={"state": "alarm"})}
            )
        return None

    write_log(
        tmp_path, MACHINE, n_frames=120, split_frames=True, rotate_bytes=12_000, chunk_size=3000,
        tamper=alarm,
    )  # fmt: skip
    mdir = tmp_path / MACHINE.machine
    pol = RetentionPolicy(raw_max_age_s=3600.0, keep_around_changes_s=0.0)
    window_ns = round(MACHINE.indicator.window_s * 1e9)
    full = Retention(mdir, pol, window_ns=window_ns)
    full.observe(iter_records(tmp_path))
    assert full.changes
    removed = full.apply(now_ns=FAR_FUTURE)
    kept = sorted(log_files(tmp_path, "frames"))
    assert removed and len(kept) >= 2  # the snapshot and the files around the alarm
    again = Retention(mdir, pol, window_ns=window_ns)
    read, skipped = again.observe_logs()
    assert (read, skipped) == (3, 1)  # the first record file overlaps only the snapshot
    assert again.apply(now_ns=FAR_FUTURE) == []
    # with a historian holding the records: its state changes, and no record file read
    url = f"sqlite:///{tmp_path / 'h.db'}"
    with open_historian(url) as h:
        h.write(iter_records(tmp_path))
    known = historian_changes(url, MACHINE)
    assert known is not None
    hist = Retention(mdir, pol, window_ns=window_ns)
    hist.observe_changes(known[0])
    assert sorted(set(hist.changes)) == sorted(set(full.changes))
    assert hist.observe_logs(known[1]) == (0, 4)
    assert hist.apply(now_ns=FAR_FUTURE) == []
    blind = Retention(mdir, pol, window_ns=window_ns)  # no changes known: they would go
    gone = blind.apply(now_ns=FAR_FUTURE)
    assert gone and len(log_files(tmp_path, "frames")) == len(kept) - len(gone)


def test_monitor_applies_retention_at_rotation(tmp_path, port):
    x = gear_signal(int(12 * FS), FS)
    settings = MonitorSettings(
        monitor_id="r1",
        log_dir=tmp_path,
        status_interval_s=0.3,
        rotate_bytes=30_000,
        flush_s=0.1,
        raw_max_age_h=1.0,  # the frames are from 2023: every closed file is old
    )
    with open_node(loopback_options(port, serve=False)) as client:
        with Monitor(STREAM_RIG, loopback_options(port, serve=True), settings) as mon:
            pub = client.publisher(keys.frames("stream-rig", "acc1"))
            assert wait_for(lambda: pub.matching)
            for raw in frames_of(x):  # over ~2.4 s: the logger flushes, files rotate
                pub.put(raw)
                time.sleep(0.02)
            assert wait_for(lambda: mon.core.counters.windows_computed == 23)
            assert wait_for(lambda: (mon.status().retention_removed_files or 0) > 0)
            assert mon.status().retention_removed_bytes > 0
        ret = mon.retention
        assert ret is not None
        n_rec = sum(1 for _ in iter_records(tmp_path))
    mdir = tmp_path / "stream-rig"
    log = read_removals(mdir)
    assert len(log) == ret.removed_files > 0
    assert sum(e["bytes"] for e in log) == ret.removed_bytes
    kept = log_files(tmp_path, "frames")
    assert kept and log_files(tmp_path, "records")  # the snapshot's file stays, records whole
    rep = audit(tmp_path)
    assert rep.mismatches == 0 and rep.unverified == 0
    assert rep.records_compared > 0 and rep.records_exact == rep.records_compared
    assert (
        rep.records_compared + rep.removed_by_retention
        == n_rec
        == 23 * len(STREAM_RIG.sensor_bearings("acc1"))
    )
    assert rep.passed() and not rep.passed(strict=True)
    print(
        "monitor: removed",
        ret.removed_files,
        "files,",
        ret.removed_bytes,
        "bytes; kept",
        len(kept),
        "frames files; compared",
        rep.records_compared,
        "not checked",
        rep.removed_by_retention,
    )


def test_monitor_default_policy_splits_and_keep_raw_keeps_one_file(tmp_path, port):
    """A monitor that logs applies the default policy (raw 24 h: frames apart from records);
    keep_raw logs frames and records in one file and deletes nothing."""
    x = gear_signal(int(4 * FS), FS)
    kinds = {}
    for keep in (False, True):
        d = tmp_path / ("keep" if keep else "default")
        settings = MonitorSettings(
            monitor_id="d1", log_dir=d, status_interval_s=0.3, flush_s=0.1, keep_raw=keep
        )
        with open_node(loopback_options(port, serve=False)) as client:
            with Monitor(STREAM_RIG, loopback_options(port, serve=True), settings) as mon:
                pub = client.publisher(keys.frames("stream-rig", "acc1"))
                assert wait_for(lambda pub=pub: pub.matching)
                for raw in frames_of(x):
                    pub.put(raw)
                assert wait_for(lambda mon=mon: mon.core.counters.windows_computed == 7)
                assert (mon.retention is None) == keep
                assert (mon.status().retention_removed_files is None) == keep
        kinds[keep] = sorted(file_kind(p.name) for p in (d / "stream-rig").glob("*.mcap"))
        n_rec = sum(1 for _ in iter_records(d))
        assert n_rec == 7 * len(STREAM_RIG.sensor_bearings("acc1"))
        assert audit(d).records_exact == n_rec  # nothing removed: every window checked
    assert kinds == {False: ["frames", "records"], True: ["mixed"]}


@pytest.fixture
def port():
    from _util import free_port

    return free_port()
