"""Readers of recorded vibration: files and directories of snapshot files, into records.

Formats: ``.npy`` (1-D, or samples x channels), ``.wav``, ``.csv`` / ``.txt`` (numeric
columns), ``.mat`` (CWRU: ``*_DE_time``, ``*RPM``), IMS ASCII snapshots (files named
``YYYY.MM.DD.hh.mm.ss``), FEMTO ``acc_*.csv``, and directories: a dataset with a
``manifest.json`` (:mod:`schemas.dataset`), or any directory of such files, read as one
time-ordered run with one record per file.

Every problem is a :class:`ReaderError` that names the file and the problem.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from schemas.dataset import MANIFEST_NAME, DatasetError, read_manifest

log = logging.getLogger(__name__)

#: Largest file read (bytes): recordings larger than this should be streamed instead.
MAX_FILE_BYTES = 2 * 1024**3

_IMS_NAME = re.compile(r"^(\d{4})\.(\d{2})\.(\d{2})\.(\d{2})\.(\d{2})\.(\d{2})$")
_FEMTO_NAME = re.compile(r"^acc_(\d+)\.csv$")
_SUFFIXES = {".npy", ".wav", ".csv", ".txt", ".mat"}


class ReaderError(ValueError):
    """A recording cannot be read: the message names the file and the problem."""

    def __init__(self, path: str | Path, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{path}: {problem}")


@dataclass(frozen=True)
class RawRecord:
    """One record as read from disk, all channels.

    Attributes
    ----------
    source : str
        The file it came from.
    data : ndarray, shape (n, n_channels), float64
        Samples (the file's unit).
    fs_hz : float or None
        Sample rate when the file states it (Hz).
    start_ns : int or None
        Absolute start (ns since the epoch) when the format has a timestamp.
    rpm : float or None
        Shaft speed when the file states it (rpm).
    elapsed_s : float or None
        Start relative to the first record of the run (s), when only a time of day is known.
    """

    source: str
    data: NDArray[np.float64]
    fs_hz: float | None = None
    start_ns: int | None = None
    rpm: float | None = None
    elapsed_s: float | None = None


def _as_2d(path: Path, a: NDArray) -> NDArray[np.float64]:
    a = np.asarray(a)
    if a.dtype.kind not in "fiu":
        raise ReaderError(path, f"expected numeric samples, got dtype {a.dtype}")
    if a.ndim == 1:
        a = a[:, None]
    elif a.ndim != 2:
        raise ReaderError(path, f"expected 1-D or samples x channels, got shape {a.shape}")
    if a.shape[0] < a.shape[1]:
        raise ReaderError(path, f"more channels than samples in shape {a.shape}: transposed?")
    if a.shape[0] == 0:
        raise ReaderError(path, "no samples")
    return a.astype(np.float64, copy=False)


def _read_npy(path: Path) -> RawRecord:
    try:
        a = np.load(path, allow_pickle=False, mmap_mode="r")
    except (ValueError, OSError, EOFError) as exc:
        raise ReaderError(path, f"not a readable .npy file ({exc})") from None
    return RawRecord(str(path), _as_2d(path, np.array(a)))


def _read_wav(path: Path) -> RawRecord:
    from scipy.io import wavfile

    try:
        fs, a = wavfile.read(path)
    except (ValueError, OSError, EOFError) as exc:
        raise ReaderError(path, f"not a readable WAV file ({exc})") from None
    if a.dtype.kind in "iu":
        info = np.iinfo(a.dtype)
        a = (a.astype(np.float64) - (info.max + 1 + info.min) / 2) / (info.max + 1)
    return RawRecord(str(path), _as_2d(path, a), fs_hz=float(fs))


def _load_text(path: Path) -> NDArray[np.float64]:
    try:
        with path.open("r", encoding="utf-8", errors="strict") as fh:
            head = fh.readline()
    except (OSError, UnicodeDecodeError) as exc:
        raise ReaderError(path, f"cannot read as text ({exc})") from None
    delim = "," if "," in head else (";" if ";" in head else None)
    try:
        a = np.loadtxt(path, delimiter=delim, ndmin=2)
    except ValueError:
        try:  # one header line
            a = np.loadtxt(path, delimiter=delim, ndmin=2, skiprows=1)
        except ValueError as exc:
            raise ReaderError(path, f"not numeric columns ({exc})") from None
    return a


def _read_text(path: Path) -> RawRecord:
    return RawRecord(str(path), _as_2d(path, _load_text(path)))


def _read_femto(path: Path) -> RawRecord:
    a = _load_text(path)
    if a.shape[1] != 6:
        return RawRecord(str(path), _as_2d(path, a))
    h, m, s, us = a[0, 0], a[0, 1], a[0, 2], a[0, 3]
    tod = h * 3600 + m * 60 + s + us * 1e-6
    # columns 0-3 are the time of day; keep them so that channel numbers match the file
    return RawRecord(str(path), _as_2d(path, a), elapsed_s=float(tod))


def _read_ims(path: Path) -> RawRecord:
    g = [int(v) for v in _IMS_NAME.match(path.name).groups()]  # type: ignore[union-attr]
    t = datetime(g[0], g[1], g[2], g[3], g[4], g[5], tzinfo=UTC)
    a = _load_text(path)
    return RawRecord(str(path), _as_2d(path, a), start_ns=int(t.timestamp()) * 10**9)


def _read_mat(path: Path) -> RawRecord:
    from scipy.io import loadmat
    from scipy.io.matlab import MatReadError

    try:
        d = loadmat(path)
    except (MatReadError, ValueError, OSError, NotImplementedError, TypeError) as exc:
        raise ReaderError(path, f"not a readable MATLAB file ({exc})") from None
    keys = [k for k in d if not k.startswith("__")]
    chans = sorted(k for k in keys if re.search(r"_(DE|FE|BA)_time$", k))
    order = {"DE": 0, "FE": 1, "BA": 2}
    chans.sort(key=lambda k: order[k.rsplit("_", 2)[-2]])
    if not chans:
        num = [k for k in keys if isinstance(d[k], np.ndarray) and d[k].dtype.kind in "fiu"]
        num = [k for k in num if d[k].size > 16]
        if not num:
            raise ReaderError(path, "no signal variable (expected *_DE_time or a numeric array)")
        chans = num[:1]
    cols = [np.asarray(d[k], dtype=np.float64).ravel() for k in chans]
    n = min(c.size for c in cols)
    data = np.stack([c[:n] for c in cols], axis=1)
    rpm = None
    for k in keys:
        if k.endswith("RPM"):
            try:
                rpm = float(np.asarray(d[k]).ravel()[0])
            except (IndexError, ValueError, TypeError):
                rpm = None
    return RawRecord(str(path), _as_2d(path, data), rpm=rpm)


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
    if _IMS_NAME.match(p.name):
        return _read_ims(p)
    if _FEMTO_NAME.match(p.name):
        return _read_femto(p)
    suffix = p.suffix.lower()
    if suffix == ".npy":
        return _read_npy(p)
    if suffix == ".wav":
        return _read_wav(p)
    if suffix in (".csv", ".txt"):
        return _read_text(p)
    if suffix == ".mat":
        return _read_mat(p)
    raise ReaderError(p, f"unknown format {suffix or '(no suffix)'!r}")


def _dir_files(d: Path) -> list[Path]:
    files = [
        f
        for f in d.iterdir()
        if f.is_file()
        and (f.suffix.lower() in _SUFFIXES or _IMS_NAME.match(f.name))
        and f.name != MANIFEST_NAME
    ]
    if not files:
        raise ReaderError(d, "directory holds no readable recording")
    return sorted(files, key=lambda f: f.name)


def read_path(path: str | Path) -> Iterator[RawRecord]:
    """Records of a file (one) or a directory (one per file, in time order).

    A directory with ``manifest.json`` is a dataset: its records, sample rate, start times
    and speeds come from the manifest.

    Raises
    ------
    ReaderError
        On the first unreadable file or an invalid manifest.
    """
    p = Path(path)
    if p.is_dir():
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
        first_tod: float | None = None
        day = 0.0
        last_tod = None
        for f in _dir_files(p):
            r = read_file(f)
            if r.elapsed_s is not None:  # time of day only: make it relative, handle midnight
                if first_tod is None:
                    first_tod = r.elapsed_s
                if last_tod is not None and r.elapsed_s < last_tod:
                    day += 86400.0
                last_tod = r.elapsed_s
                r = RawRecord(
                    r.source, r.data, r.fs_hz, r.start_ns, r.rpm, r.elapsed_s + day - first_tod
                )
            yield r
        return
    yield read_file(p)
