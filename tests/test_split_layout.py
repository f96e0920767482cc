"""Frames logged apart from records (``McapLogger(split_frames=True)``, docs/storage.md):
every reader on the new layout, on the earlier one and on a directory holding both."""

from __future__ import annotations

import shutil

from test_audit import short_machine, write_log

from service.offline.audit import audit
from service.storage.layout import file_kind
from service.storage.reader import iter_frames, iter_records, load_history, log_files
from service.storage.scan import ScanResult

MACHINE = short_machine()


def _files(d):
    return sorted((d / MACHINE.machine).glob("*.mcap"))


def test_split_files_hold_frames_apart_and_every_reader_finds_its_part(tmp_path):
    old, new = tmp_path / "old", tmp_path / "new"
    n_old = write_log(old, MACHINE)
    n_new = write_log(new, MACHINE, split_frames=True)
    assert n_old == n_new > 0
    (mixed,) = _files(old)
    kinds = [file_kind(p.name) for p in _files(new)]
    assert kinds == ["records", "frames"]  # records opened at start, frames at the first frame
    rec_file, frm_file = _files(new)
    # the same messages, split: frames alone hold nearly all the bytes
    frames_bytes, records_bytes = frm_file.stat().st_size, rec_file.stat().st_size
    assert frames_bytes > 20 * records_bytes
    assert abs(frames_bytes + records_bytes - mixed.stat().st_size) < 0.05 * mixed.stat().st_size
    assert sum(1 for _ in iter_frames(new)) == sum(1 for _ in iter_frames(old)) == 80
    dumped = [r.model_dump() for r in iter_records(new)]
    assert dumped == [r.model_dump() for r in iter_records(old)]
    # the history at restart opens the record files only
    results: list[ScanResult] = []
    hist = load_history(new, MACHINE.machine, results)
    assert len(hist) == n_new and [r.path for r in results] == [rec_file]
    assert log_files(new, "frames") == [frm_file] and log_files(new, "records") == [rec_file]
    # the audit recomputes every window bit for bit from the frames files
    rep = audit(new)
    assert rep.records_compared == n_new and rep.bit_identical and rep.passed(strict=True)

    # a directory of both layouts (an upgrade): the old file counts as frames and records
    both = tmp_path / "both" / MACHINE.machine
    both.mkdir(parents=True)
    for p in (mixed, rec_file, frm_file):
        shutil.copy(p, both / p.name)
    assert log_files(both, "records") == sorted([both / mixed.name, both / rec_file.name])
    assert len(load_history(both.parent, MACHINE.machine)) == n_new  # same windows: deduplicated
    rep = audit(both.parent)
    assert rep.records_compared == n_old + n_new and rep.passed(strict=True)

    # the frames removed: the records stay whole, the audit says what it could not check
    frm_file.unlink()
    assert len(load_history(new, MACHINE.machine)) == n_new
    rep = audit(new)
    assert rep.records_compared == 0 and rep.unverified == n_new
    assert rep.passed() and not rep.passed(strict=True)


def test_rotated_split_logs_audit_across_rotations(tmp_path):
    n = write_log(tmp_path, MACHINE, split_frames=True, rotate_bytes=120_000, chunk_size=30_000)
    kinds = [file_kind(p.name) for p in _files(tmp_path)]
    assert kinds.count("frames") >= 3 and kinds.count("records") >= 1
    rep = audit(tmp_path)
    assert rep.records_compared == n and rep.bit_identical and rep.passed(strict=True)
