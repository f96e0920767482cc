"""Which reader reads a path: :func:`read_file` by name and suffix, :func:`read_path` for a
file, a FEMTO ``.npz`` run, a dataset directory with a manifest, or a directory of files."""

from __future__ import annotations

import logging
import zipfile
from collections.abc import Iterator
from pathlib import Path

from schemas.dataset import MANIFEST_NAME, DatasetError, read_manifest
from service.readers.clock import log_clock, run_clock
from service.readers.common import MAX_FILE_BYTES, RawRecord, ReaderError
from service.readers.femto import FEMTO_NAME, FEMTO_TEMP, femto_time_of_day, read_femto
from service.readers.femto_npz import femto_npz_layout, read_femto_npz
from service.readers.ims import IMS_NAME, read_ims
from service.readers.mat import read_mat
from service.readers.npy import read_npy
from service.readers.text import read_text
from service.readers.wav import read_wav

log = logging.getLogger(__name__)

_SUFFIXES = {".npy", ".wav", ".csv", ".txt", ".mat"}


def read_file(path: str | Path) -> RawRecord:
    """Read one recording file (any supported format).

    Raises
    ------
    ReaderError
        If the file is missing, too large, of an unknown format, or unreadable.
    """
    p = Path(path)
    if not p.is_file():
        raise ReaderError(p, "no such file")
    size = p.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ReaderError(p, f"file of {size} bytes exceeds the {MAX_FILE_BYTES} byte limit")
    if size == 0:
        raise ReaderError(p, "empty file")
    if IMS_NAME.match(p.name):
        return read_ims(p)
    if FEMTO_NAME.match(p.name):
        return read_femto(p)
    suffix = p.suffix.lower()
    if suffix == ".npy":
        return read_npy(p)
    if suffix == ".wav":
        return read_wav(p)
    if suffix in (".csv", ".txt"):
        return read_text(p)
    if suffix == ".mat":
        return read_mat(p)
    if suffix == ".npz":
        try:
            with zipfile.ZipFile(p) as zf:
                names, _ = femto_npz_layout(p, zf)
        except (zipfile.BadZipFile, OSError) as exc:
            raise ReaderError(p, f"not a readable .npz file ({exc})") from None
        raise ReaderError(p, f"a FEMTO run of {len(names)} snapshots: read it as a run (read_path)")
    raise ReaderError(p, f"unknown format {suffix or '(no suffix)'!r}")


def _dir_files(d: Path) -> list[Path]:
    files = [
        f
        for f in d.iterdir()
        if f.is_file()
        and (f.suffix.lower() in _SUFFIXES or IMS_NAME.match(f.name))
        and f.name != MANIFEST_NAME
    ]
    if not files:
        raise ReaderError(d, "directory holds no readable recording")
    return sorted(files, key=lambda f: f.name)


def read_path(path: str | Path) -> Iterator[RawRecord]:
    """Records of a file (one), a FEMTO ``.npz`` run, or a directory (one per file, in order).

    A directory with ``manifest.json`` is a dataset: its records, sample rate, start times
    and speeds come from the manifest. In any other directory, FEMTO snapshots (``acc_*.csv``
    of six columns) get ``elapsed_s`` from their times of day by :func:`run_clock` (midnight
    counted, clock glitches repaired and logged as warnings); the run's temperature files
    (``temp_*.csv``) beside them are skipped.

    A ``.npz`` holding the arrays ``acc_milli_g`` (snapshots x samples x 2, thousandths of g),
    ``time_of_day`` (snapshots x samples x 4: hour, minute, second, microsecond) and ``names``
    is a whole FEMTO run: one record per snapshot, read one at a time, with the six columns of
    the CSV files (the four time columns, then horizontal and vertical acceleration in g),
    ``fs_hz`` 25600, ``elapsed_s`` by :func:`run_clock` and ``source``
    ``"<path>:acc_NNNNN.csv"``.

    FEMTO records of a run named ``Bearing<C>_<N>`` (the ``.npz`` stem, or the snapshots'
    folder) carry the condition's speed as ``rpm`` (:func:`femto_condition`).

    Parameters
    ----------
    path : str or Path
        A recording file, a FEMTO ``.npz`` run, or a directory.

    Yields
    ------
    RawRecord
        In time order.

    Raises
    ------
    ReaderError
        On the first unreadable file, an ``.npz`` of another layout, or an invalid manifest.
    """
    p = Path(path)
    if p.is_file() and p.suffix.lower() == ".npz":
        yield from read_femto_npz(p)
        return
    if not p.is_dir():
        yield read_file(p)
        return
    if (p / MANIFEST_NAME).is_file():
        try:
            man = read_manifest(p)
        except DatasetError as exc:
            raise ReaderError(p / MANIFEST_NAME, str(exc).split(": ", 1)[-1]) from None
        for rec in man.records:
            r = read_file(p / rec.file)
            yield RawRecord(
                r.source, r.data, fs_hz=man.sample_rate_hz, start_ns=rec.start_ns, rpm=rec.rpm
            )
        return
    files = _dir_files(p)
    # FEMTO snapshots: the whole run's times of day first (one line per file), then the clock
    snaps = [f for f in files if FEMTO_NAME.match(f.name)]
    if snaps:
        temps = [f for f in files if FEMTO_TEMP.match(f.name)]
        if temps:
            log.info("%s: %d FEMTO temperature files (temp_*.csv) skipped", p, len(temps))
            files = [f for f in files if not FEMTO_TEMP.match(f.name)]
    tods = [femto_time_of_day(f) for f in snaps]
    timed = [(f, t) for f, t in zip(snaps, tods, strict=True) if t is not None]
    elapsed: dict[Path, float] = {}
    if timed:
        clock = run_clock([t for _, t in timed])
        log_clock(p, clock, [f.name for f, _ in timed], [t for _, t in timed])
        elapsed = {f: float(e) for (f, _), e in zip(timed, clock.elapsed_s, strict=True)}
    for f in files:
        r = read_file(f)
        if r.elapsed_s is not None and f in elapsed:
            r = RawRecord(r.source, r.data, r.fs_hz, r.start_ns, r.rpm, elapsed[f])
        yield r
