"""The retention policy of a machine's logs (``[retention]``, docs/storage.md "Retention").

Only whole, closed ``.frames.mcap`` files are deleted (and, when ``records_max_age_d`` is
set, whole closed ``.records.mcap`` files); never a file of the earlier layout (it holds
records), never an open one (the logger's current file, or any file without its footer). A
frames file is kept when it overlaps a bearing's state change (the window +- the margin) or
holds the first frame of a snapshot interval (and the next file when that window runs into
it). Every removal is written to :data:`~service.storage.layout.REMOVAL_LOG` (fsynced) before
the file is unlinked, and logged at INFO.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from schemas.machine import RetentionConfig
from schemas.records import IndicatorRecord
from service.storage.errors import LogReadError
from service.storage.layout import META_SPANS, REMOVAL_LOG, file_kind, holds_records
from service.storage.reader import iter_frames, iter_records, read_metadata
from service.storage.scan import is_clean
from service.storage.spans import parse_span

logger = logging.getLogger(__name__)

#: The states whose changes keep frames (into or out of them: the evidence windows); the end
#: of ``learning`` is not one.
_ALARMING = frozenset({"watch", "alarm"})


@dataclass(frozen=True)
class RetentionPolicy:
    """A machine's retention, in seconds and bytes (from :class:`RetentionConfig` and flags)."""

    raw_max_age_s: float | None = None
    raw_max_bytes: int | None = None
    keep_around_changes_s: float = 600.0
    snapshot_every_s: float = 3600.0
    records_max_age_s: float | None = None

    @classmethod
    def from_config(
        cls,
        cfg: RetentionConfig,
        raw_max_age_h: float | None = None,
        raw_max_bytes: int | None = None,
        keep_raw: bool = False,
    ) -> RetentionPolicy:
        """The policy of the ``[retention]`` section, the flags given overriding it.

        Parameters
        ----------
        cfg : RetentionConfig
            The machine's ``[retention]`` section.
        raw_max_age_h : float, optional
            Overrides ``cfg.raw_max_age_h`` (hours; 0: no age limit).
        raw_max_bytes : int, optional
            Overrides ``cfg.raw_max_bytes`` (bytes).
        keep_raw : bool
            Keep every raw frame whatever the limits (``clearmon monitor --keep-raw``).
        """
        age_h = raw_max_age_h if raw_max_age_h is not None else cfg.raw_max_age_h
        size = raw_max_bytes if raw_max_bytes is not None else cfg.raw_max_bytes
        if keep_raw:
            age_h, size = 0.0, None
        return cls(
            raw_max_age_s=None if not age_h else age_h * 3600.0,
            raw_max_bytes=size,
            keep_around_changes_s=cfg.keep_around_changes_s,
            snapshot_every_s=cfg.snapshot_every_h * 3600.0,
            records_max_age_s=(
                None if cfg.records_max_age_d is None else cfg.records_max_age_d * 86400.0
            ),
        )

    @property
    def limits_raw(self) -> bool:
        """Whether frames may be deleted (the logger must then split them from records)."""
        return self.raw_max_age_s is not None or self.raw_max_bytes is not None


@dataclass
class LogFile:
    """A closed log file: its size and, per sensor (or ``records``), first and end times."""

    path: Path
    bytes: int
    spans: dict[str, tuple[int, int]]
    session_ns: str = ""

    @property
    def first_ns(self) -> int:
        return min(a for a, _ in self.spans.values())

    @property
    def end_ns(self) -> int:
        return max(b for _, b in self.spans.values())


def read_spans(path: Path) -> tuple[dict[str, tuple[int, int]], str]:
    """Per sensor (or ``records``) first and end times of a closed file, and its session:
    from its ``clearmon.spans`` metadata, else (a recovered file) from its frames."""
    meta = read_metadata(path)
    session = meta.get("clearmon.software", {}).get("session_ns", "")
    spans: dict[str, tuple[int, int]] = {}
    for key, text in meta.get(META_SPANS, {}).items():
        span = parse_span(text)
        spans[key] = (span.first_ns, span.end_ns)
    if not spans and file_kind(path.name) == "frames":
        for f in iter_frames(path):
            end = int(f.start_ns) + round(f.samples.shape[0] / f.sample_rate_hz * 1e9)
            lo, hi = spans.get(f.sensor, (int(f.start_ns), end))
            spans[f.sensor] = (min(lo, int(f.start_ns)), max(hi, end))
    return spans, session


@dataclass
class Removal:
    """One file the policy removed."""

    path: Path
    bytes: int
    reason: str


@dataclass
class Retention:
    """Applies a :class:`RetentionPolicy` to one machine directory.

    Call :meth:`observe` with every indicator record (the state changes it keeps frames
    around), :meth:`apply` when a frames file closes and periodically.
    """

    machine_dir: Path
    policy: RetentionPolicy
    #: (first, end) of every state change's window (ns), any bearing.
    changes: list[tuple[int, int]] = field(default_factory=list)
    #: Length of a window (ns): a snapshot's first window that runs past its file keeps
    #: the next file too.
    window_ns: int = 0
    removed_files: int = 0
    removed_bytes: int = 0
    _state: dict[str, str] = field(default_factory=dict)
    _cache: dict[Path, LogFile] = field(default_factory=dict)

    def observe(self, records: Iterable[IndicatorRecord], unknown_before: bool = False) -> None:
        """Note the bearing state changes into or out of ``watch``/``alarm`` among these
        records (in window order). ``unknown_before``: the states before them are unknown
        (records of a file read after one that was skipped), so a bearing's first record in
        ``watch``/``alarm`` counts as a change (keeping more, never less)."""
        if unknown_before:
            self._state.clear()
        for r in records:
            if r.health is None:
                continue
            prev = self._state.get(r.bearing)
            new = r.health.state
            self._state[r.bearing] = new
            if prev is None and unknown_before and new in _ALARMING:
                prev = "unknown"
            if prev is not None and prev != new and _ALARMING & {prev, new}:
                start = int(r.window_start_ns)
                self.changes.append((start, start + round(r.window_s * 1e9)))

    def observe_changes(self, changes: Iterable[tuple[int, str | None, str]]) -> None:
        """Note state changes given as ``(window start in ns, from state, to state)`` (the
        historian's ``state_changes``): those into or out of ``watch``/``alarm``."""
        for t, prev, new in changes:
            if prev is not None and prev != new and _ALARMING & {prev, new}:
                self.changes.append((int(t), int(t) + self.window_ns))

    def observe_logs(self, covered_until_ns: int | None = None) -> tuple[int, int]:
        """Note the logged state changes that can still keep a frames file: those in the
        record files whose time overlaps (+- the margin and a window) a closed frames file
        that no snapshot keeps, or that are newer than every closed frames file; files
        without spans (recovered, open) and of the earlier layout are always read.

        So a restart reads the last day's record files and those around old kept changes,
        not every record ever logged. ``covered_until_ns``: the changes up to this log time
        are known already (:meth:`observe_changes` from the historian): the record files that
        end by then are skipped too. Returns (record files read, skipped).
        """
        frames = self._closed("frames", set())
        step = round(self.policy.snapshot_every_s * 1e9)
        cands = [
            f for i, f in enumerate(frames) if step <= 0 or not self._snapshot(frames, i, step)
        ]
        margin = round(self.policy.keep_around_changes_s * 1e9)
        newest = max((f.end_ns for f in frames), default=None)
        skipped = 0
        # in time order: the earlier layout's files, the record files by their first record,
        # then those without spans (recovered or open: the newest), by name
        keyed: list[tuple[int, int, str, Path, LogFile | None]] = []
        covered = False  # with covered_until_ns: the files named before this one end by then
        # newest name first: once a record file ends by covered_until_ns, the older ones (by
        # name: by opening time) are covered too, and their spans are not read
        for p in sorted(self.machine_dir.glob("*.mcap"), reverse=True):
            if not holds_records(p.name):
                continue
            kind = file_kind(p.name)
            if kind == "records" and covered:
                skipped += 1
                continue
            f = self._file(p) if kind == "records" and is_clean(p) else None
            if f is not None and covered_until_ns is not None and f.end_ns <= covered_until_ns:
                covered = True
            group = 0 if kind == "mixed" else 1 if f is not None else 2
            keyed.append((group, f.first_ns if f is not None else 0, p.name, p, f))
        read = 0
        after_skip = skipped > 0
        for _, _, _, p, f in sorted(keyed, key=lambda k: k[:3]):
            # a record's log time is its window's end: the file's change windows lie in
            # [first - window, end]; they keep a frames file within the margin of them
            if f is not None and covered_until_ns is not None and f.end_ns <= covered_until_ns:
                skipped += 1
                after_skip = True
                continue
            if f is not None and newest is not None and f.end_ns + margin < newest:
                lo, hi = f.first_ns - self.window_ns - margin, f.end_ns + margin
                if not any(c.first_ns <= hi and c.end_ns >= lo for c in cands):
                    skipped += 1
                    after_skip = True
                    continue
            self.observe(iter_records(p), unknown_before=after_skip)
            after_skip = False
            read += 1
        return read, skipped

    def _file(self, path: Path) -> LogFile | None:
        got = self._cache.get(path)
        if got is None:
            try:
                spans, session = read_spans(path)
                size = path.stat().st_size
            except (LogReadError, OSError, ValueError, KeyError) as exc:
                logger.warning("retention: %s not considered: %s", path, exc)
                return None
            if not spans:
                return None
            got = self._cache[path] = LogFile(path, size, spans, session)
        return got

    def _closed(self, kind: str, open_paths: set[Path]) -> list[LogFile]:
        if not self.machine_dir.is_dir():
            return []
        out = []
        for p in sorted(self.machine_dir.glob(f"*.{kind}.mcap")):
            if p in open_paths or not is_clean(p):  # open, or being written by someone
                continue
            f = self._file(p)
            if f is not None:
                out.append(f)
        return sorted(out, key=lambda f: (f.first_ns, f.path.name))  # time order

    @staticmethod
    def _starts_interval(files: list[LogFile], i: int, step: int) -> bool:
        """Whether ``files[i]`` holds the first frame of a snapshot interval (time order)."""
        return i == 0 or (files[i].end_ns - 1) // step != (files[i - 1].end_ns - 1) // step

    def kept_reason(self, files: list[LogFile], i: int) -> str | None:
        """Why frames file ``files[i]`` (time order) must stay, or None."""
        f = files[i]
        margin = round(self.policy.keep_around_changes_s * 1e9)
        for lo, hi in self.changes:
            if lo - margin <= f.end_ns and hi + margin >= f.first_ns:
                return "state change"
        step = round(self.policy.snapshot_every_s * 1e9)
        if step > 0 and self._snapshot(files, i, step):
            return "snapshot"
        return None

    def _snapshot(self, files: list[LogFile], i: int, step: int) -> bool:
        """Whether ``files[i]`` (time order) holds a snapshot interval's first window."""
        if self._starts_interval(files, i, step):
            return True
        # the interval's first window begins in the previous file and runs into this one
        prev = files[i - 1]
        last_boundary = ((prev.end_ns - 1) // step) * step
        return self._starts_interval(files, i - 1, step) and (
            max(prev.first_ns, last_boundary) + self.window_ns > prev.end_ns
        )

    def apply(
        self, open_paths: Iterable[Path | None] = (), now_ns: int | None = None
    ) -> list[Removal]:
        """Remove the closed files no rule keeps; return what was removed."""
        now = time.time_ns() if now_ns is None else now_ns
        opened = {Path(p) for p in open_paths if p is not None}
        out: list[Removal] = []
        pol = self.policy
        if pol.limits_raw or pol.records_max_age_s is not None:
            files = self._closed("frames", opened)
            total = sum(f.bytes for f in files)
            for i, f in enumerate(files):
                reason = None
                if (
                    pol.records_max_age_s is not None
                    and now - f.end_ns > pol.records_max_age_s * 1e9
                ):
                    # snapshots and changes are kept as long as the records, not longer
                    reason = f"older than records_max_age_d ({pol.records_max_age_s / 86400:g} d)"
                    if self._remove(f, reason):
                        total -= f.bytes
                        out.append(Removal(f.path, f.bytes, reason))
                    continue
                if pol.raw_max_age_s is not None and now - f.end_ns > pol.raw_max_age_s * 1e9:
                    reason = f"older than raw_max_age_h ({pol.raw_max_age_s / 3600:g} h)"
                elif pol.raw_max_bytes is not None and total > pol.raw_max_bytes:
                    reason = f"frames beyond raw_max_bytes ({pol.raw_max_bytes} bytes)"
                if reason is None or self.kept_reason(files, i) is not None:
                    continue
                if self._remove(f, reason):
                    total -= f.bytes
                    out.append(Removal(f.path, f.bytes, reason))
        if pol.records_max_age_s is not None:
            for f in self._closed("records", opened):
                if now - f.end_ns > pol.records_max_age_s * 1e9:
                    reason = f"older than records_max_age_d ({pol.records_max_age_s / 86400:g} d)"
                    if self._remove(f, reason):
                        out.append(Removal(f.path, f.bytes, reason))
        return out

    def _remove(self, f: LogFile, reason: str) -> bool:
        entry: dict[str, Any] = {
            "path": f.path.name,
            "kind": file_kind(f.path.name),
            "removed_ns": time.time_ns(),
            "session_ns": f.session_ns,
            "bytes": f.bytes,
            "reason": reason,
            "spans": {k: list(v) for k, v in f.spans.items()},
        }
        try:  # logged (and fsynced) first: a removal is never unexplained
            with open(self.machine_dir / REMOVAL_LOG, "a", encoding="utf-8") as fh:
                fh.write(json.dumps(entry, sort_keys=True) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
            f.path.unlink()
        except OSError as exc:
            logger.error("retention: cannot remove %s: %s", f.path, exc)
            return False
        self._cache.pop(f.path, None)
        self.removed_files += 1
        self.removed_bytes += f.bytes
        logger.info("retention removed %s (%d bytes): %s", f.path, f.bytes, reason)
        return True


def read_removals(machine_dir: Path) -> list[dict[str, Any]]:
    """The entries of a machine directory's removal log (none if it has none)."""
    p = Path(machine_dir) / REMOVAL_LOG
    out: list[dict[str, Any]] = []
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        return out
    for i, line in enumerate(lines, 1):
        try:
            out.append(json.loads(line))
        except ValueError:
            logger.warning("%s:%d: not a removal entry", p, i)
    return out
