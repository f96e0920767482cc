"""Readers of recorded vibration: files and directories of snapshot files, into records.

Formats: ``.npy`` (1-D, or samples x channels), ``.wav``, ``.csv`` / ``.txt`` (numeric
columns), ``.mat`` (CWRU: ``*_DE_time``, ``*RPM``), IMS ASCII snapshots (files named
``YYYY.MM.DD.hh.mm.ss``), FEMTO ``acc_*.csv``, a whole FEMTO run packed in one ``.npz``
(arrays ``acc_milli_g``, ``time_of_day``, ``names``), and directories: a dataset with a
``manifest.json`` (:mod:`schemas.dataset`), or any directory of such files, read as one
time-ordered run with one record per file.

FEMTO snapshots carry only a time of day; :func:`run_clock` turns a run's times of day into
elapsed times that survive midnight and clock glitches. :func:`femto_condition` gives the
operating condition (speed, load) of a run from its name (:func:`run_name`), and the readers
set the records' ``rpm`` from it.

Every problem is a :class:`ReaderError` that names the file and the problem.
"""

from __future__ import annotations

import logging
import math
import re
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import IO

import numpy as np
from numpy.lib import format as npy
from numpy.typing import ArrayLike, NDArray

from schemas.dataset import MANIFEST_NAME, DatasetError, read_manifest

log = logging.getLogger(__name__)

#: Largest file read (bytes): recordings larger than this should be streamed instead.
MAX_FILE_BYTES = 2 * 1024**3
#: Default largest array of samples built from one file (bytes of float64), checked from the
#: file's header before anything is loaded: a compressed ``.mat`` or a narrow-dtype ``.npy``
#: expands far beyond its size on disk. Raised with :func:`set_max_array_bytes` (the CLI's
#: ``--max-samples-gib``).
MAX_ARRAY_BYTES = 4 * 1024**3
_limits = {"array_bytes": MAX_ARRAY_BYTES}
#: CWRU record numbers of the normal baseline (0-3 HP), published only at 48 kHz (the CWRU
#: Bearing Data Center's "Normal Baseline Data" page); the drive-end fault records the
#: ``cwru-de`` preset is for are 12 kHz, ~120 000 samples (10 s).
CWRU_NORMAL_RECORDS = frozenset({97, 98, 99, 100})
CWRU_NORMAL_FS_HZ = 48000.0
#: A CWRU record longer than this (samples) is longer than any 12 kHz record: warned about.
CWRU_12K_MAX_SAMPLES = 200_000
_CWRU_VAR = re.compile(r"^X(\d+)_(DE|FE|BA)_time$")

_IMS_NAME = re.compile(r"^(\d{4})\.(\d{2})\.(\d{2})\.(\d{2})\.(\d{2})\.(\d{2})$")
_FEMTO_NAME = re.compile(r"^acc_(\d+)\.csv$")
#: PRONOSTIA's temperature files beside the acceleration snapshots of a run (10 Hz, one file a
#: minute): not vibration, skipped in a folder of ``acc_*.csv`` snapshots.
_FEMTO_TEMP = re.compile(r"^temp_(\d+)\.csv$")
_FEMTO_RUN = re.compile(r"^Bearing(\d+)_(\d+)$")
_SUFFIXES = {".npy", ".wav", ".csv", ".txt", ".mat"}

#: Seconds in a day: the period of a time of day.
DAY_S = 86400.0
#: Sample rate of the PRONOSTIA accelerometers (Hz).
FEMTO_FS_HZ = 25600.0
#: PRONOSTIA operating conditions: condition number -> (speed in rpm, radial load in N)
#: (Nectoux et al., IEEE PHM 2012; the challenge's Table of conditions).
FEMTO_CONDITIONS: dict[int, tuple[float, float]] = {
    1: (1800.0, 4000.0),
    2: (1650.0, 4200.0),
    3: (1500.0, 5000.0),
}
_FEMTO_NPZ_KEYS = ("acc_milli_g", "time_of_day", "names")


def set_max_array_bytes(n_bytes: float) -> None:
    """Set the largest array of float64 samples a reader builds from one file.

    Parameters
    ----------
    n_bytes : float
        Bytes (> 0); :data:`MAX_ARRAY_BYTES` (4 GiB) by default.

    Raises
    ------
    ValueError
        If ``n_bytes`` is not positive and finite.
    """
    if not (n_bytes > 0 and math.isfinite(n_bytes)):
        raise ValueError(f"the sample array limit must be positive, got {n_bytes}")
    _limits["array_bytes"] = int(n_bytes)


def max_array_bytes() -> int:
    """The largest array of float64 samples a reader builds from one file (bytes)."""
    return _limits["array_bytes"]


def _check_expansion(path: Path, n_values: int, what: str) -> None:
    limit = _limits["array_bytes"]
    if n_values * 8 > limit:
        raise ReaderError(
            path,
            f"{what} declares {n_values} samples, {n_values * 8 / 1024**3:.3g} GiB as float64: "
            f"over the limit of {limit / 1024**3:.3g} GiB (raise it with --max-samples-gib)",
        )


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


# ---- FEMTO runs: names, conditions, clock ---------------------------------------------------
def run_name(path: str | Path) -> str:
    """Name of the run a path belongs to, e.g. ``Bearing1_1``.

    A directory is a run named after itself; a FEMTO snapshot ``acc_NNNNN.csv`` belongs to the
    run of its folder; any other file (a ``BearingX_Y.npz``, an IMS snapshot, ...) is named by
    its stem.

    Parameters
    ----------
    path : str or Path
        A file or directory (it need not exist).

    Returns
    -------
    str
        The run's name.

    Examples
    --------
    >>> run_name("data/femto/learning/Bearing2_1.npz")
    'Bearing2_1'
    >>> run_name("data/femto/Bearing1_1/acc_00001.csv")
    'Bearing1_1'
    """
    p = Path(path)
    if _FEMTO_NAME.match(p.name):
        return p.parent.name
    if p.is_dir():
        return p.name
    return p.stem


def femto_condition(name: str) -> tuple[int, float, float] | None:
    """Operating condition of a PRONOSTIA run named ``Bearing<C>_<N>``.

    Condition 1: 1800 rpm, 4000 N; condition 2: 1650 rpm, 4200 N; condition 3: 1500 rpm,
    5000 N (Nectoux et al., "PRONOSTIA: An experimental platform for bearings accelerated
    degradation tests", IEEE PHM 2012).

    Parameters
    ----------
    name : str
        Run name (see :func:`run_name`), e.g. ``"Bearing2_1"``.

    Returns
    -------
    tuple of (int, float, float) or None
        Condition number C, shaft speed (rpm) and radial load (N); None when ``name`` is not a
        PRONOSTIA run name or names an unknown condition.

    Examples
    --------
    >>> femto_condition("Bearing2_1")
    (2, 1650.0, 4200.0)
    >>> femto_condition("2004.02.12.10.32.39") is None
    True
    """
    m = _FEMTO_RUN.match(name)
    if m is None:
        return None
    cond = int(m.group(1))
    if cond not in FEMTO_CONDITIONS:
        return None
    rpm, load_n = FEMTO_CONDITIONS[cond]
    return cond, rpm, load_n


def _femto_rpm(name: str) -> float | None:
    c = femto_condition(name)
    return None if c is None else c[1]


@dataclass(frozen=True)
class RunClock:
    """Elapsed times of a run's snapshots, rebuilt from their times of day.

    Attributes
    ----------
    elapsed_s : ndarray, shape (n,), float64
        Start of every snapshot relative to the first one (s); never decreases.
    interval_s : float
        The run's median snapshot interval (s): the median of the positive steps between
        consecutive times of day that are at most ``max_gap_s`` (of all positive steps when
        none is; 0 when there is no positive step).
    midnights : tuple of int
        Indices of the snapshots that start a new day.
    glitches : tuple of int
        Indices of the snapshots whose time of day was rejected as a clock glitch.
    """

    elapsed_s: NDArray[np.float64]
    interval_s: float
    midnights: tuple[int, ...]
    glitches: tuple[int, ...]


def run_clock(time_of_day_s: ArrayLike, *, max_gap_s: float = 3600.0) -> RunClock:
    """Elapsed times of a run from the times of day of its snapshots, in recording order.

    The clock is followed from the first snapshot; each snapshot is compared with the last
    trusted one (time ``t_last``):

    - an earlier time of day (by ``delta``) is midnight only if the wrapped step
      ``86400 - delta`` is a plausible gap, at most ``gap = max(max_gap_s, 10 x interval_s)``
      (late evening to early morning, e.g. 23:59:50 -> 00:00:00). The day count goes up by
      one;
    - a later time of day is a forward step, taken as it is (pauses are kept), unless this
      snapshot alone jumps ahead: a step longer than ``gap`` whose next time of day falls
      back between ``t_last`` and this one is a glitch;
    - anything else (an equal time, or a backward step that is not a wrap) is a clock glitch:
      the snapshot is placed ``interval_s`` after the previous one, and the next snapshots are
      still compared with ``t_last``, so a glitch costs no time and adds no day.

    The first snapshot is trusted. A clock set back for good makes every later snapshot a
    glitch, each ``interval_s`` after the previous one: right for regularly spaced snapshots.

    Parameters
    ----------
    time_of_day_s : array_like, shape (n,)
        Time of day of each snapshot (s since midnight, 0 <= t < 86400).
    max_gap_s : float, optional
        Longest gap across midnight taken as a day wrap, and longest forward step trusted
        without a look at the next snapshot (s); ten median intervals are always allowed.
        Also the longest step counted in the median interval.

    Returns
    -------
    RunClock
        Elapsed times (s), the median interval (s), and where midnight and glitches were found.

    Raises
    ------
    ValueError
        If the times are not a 1-D finite sequence in [0, 86400) s, or ``max_gap_s`` is
        not positive.

    References
    ----------
    The glitch this rule was made for: PRONOSTIA Learning_set Bearing1_1, snapshots
    acc_02121.csv and acc_02122.csv, both stamped 09:38:46 between 15:32:49 and 15:33:19.

    Examples
    --------
    The Bearing1_1 case: two snapshots stamped at a time hours earlier than their neighbours.

    >>> c = run_clock([56000.0, 56010.0, 56020.0, 34726.0, 34726.0, 56050.0, 56060.0])
    >>> c.elapsed_s.tolist(), c.glitches
    ([0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0], (3, 4))
    >>> run_clock([86390.0, 50.0]).elapsed_s.tolist()
    [0.0, 60.0]
    """
    t = np.asarray(time_of_day_s, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"time_of_day_s must be 1-D, got shape {t.shape}")
    if t.size and not (np.all(np.isfinite(t)) and t.min() >= 0.0 and t.max() < DAY_S):
        raise ValueError("time_of_day_s must be finite seconds since midnight in [0, 86400)")
    if not max_gap_s > 0:
        raise ValueError(f"max_gap_s must be positive, got {max_gap_s}")
    n = t.size
    out = np.zeros(n)
    steps = np.diff(t)
    steps = steps[steps > 0]
    short = steps[steps <= max_gap_s]  # glitches and pauses do not set the interval
    steps = short if short.size else steps
    interval = float(np.median(steps)) if steps.size else 0.0
    gap = max(max_gap_s, 10.0 * interval)
    midnights: list[int] = []
    glitches: list[int] = []
    day = 0.0
    last = t[0] if n else 0.0  # last trusted time, unwrapped (s)
    for i in range(1, n):
        now = t[i] + day
        if now > last:
            good = not (now - last > gap and i + 1 < n and last < t[i + 1] + day < now)
        elif 0.0 < now + DAY_S - last <= gap:
            day += DAY_S
            now += DAY_S
            midnights.append(i)
            good = True
        else:
            good = False
        if good:
            last = now
            out[i] = max(now - t[0], out[i - 1])
        else:
            glitches.append(i)
            out[i] = out[i - 1] + interval
    return RunClock(out, interval, tuple(midnights), tuple(glitches))


def _tod_s(h: float, m: float, s: float, us: float) -> float:
    """Seconds since midnight of an hour, minute, second, microsecond stamp."""
    return h * 3600.0 + m * 60.0 + s + us / 1e6


def _fmt_tod(t: float) -> str:
    h, rem = divmod(t, 3600.0)
    m, sec = divmod(rem, 60.0)
    return f"{int(h):02d}:{int(m):02d}:{sec:09.6f}"


def _log_clock(run: str | Path, clock: RunClock, names: list[str], tods: list[float]) -> None:
    for i in clock.glitches:
        log.warning(
            "%s: %s stamped %s after %s at %s: clock glitch (not a midnight wrap), placed %.3g s "
            "after the previous snapshot",
            run,
            names[i],
            _fmt_tod(tods[i]),
            names[i - 1],
            _fmt_tod(tods[i - 1]),
            clock.interval_s,
        )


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
        a = np.load(path, allow_pickle=False, mmap_mode="r")  # the header only, mapped
    except (ValueError, OSError, EOFError) as exc:
        raise ReaderError(path, f"not a readable .npy file ({exc})") from None
    _check_expansion(path, int(a.size), f"the array of shape {a.shape} and dtype {a.dtype}")
    # one copy into memory, straight to float64 (no intermediate array of the file's dtype)
    return RawRecord(str(path), _as_2d(path, np.array(a, dtype=np.float64)))


def _read_wav(path: Path) -> RawRecord:
    from scipy.io import wavfile

    try:
        try:
            fs, a = wavfile.read(path, mmap=True)  # the header, and the samples mapped
        except ValueError:  # formats that cannot be mapped (24-bit): uncompressed anyway
            fs, a = wavfile.read(path)
    except (ValueError, OSError, EOFError) as exc:
        raise ReaderError(path, f"not a readable WAV file ({exc})") from None
    _check_expansion(path, int(a.size), f"the {a.dtype} samples of shape {a.shape}")
    a = np.array(a)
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


def _femto_time_of_day(path: Path) -> float | None:
    """Time of day (s) of a FEMTO snapshot's first row, or None when it is not that layout."""
    try:
        with path.open("r", encoding="utf-8", errors="strict") as fh:
            head = fh.readline()
    except (OSError, UnicodeDecodeError) as exc:
        raise ReaderError(path, f"cannot read as text ({exc})") from None
    fields = head.strip().split(",")
    if len(fields) != 6:
        return None
    try:
        h, m, s, us = (float(v) for v in fields[:4])
    except ValueError:
        return None
    if not (0 <= h < 24 and 0 <= m < 60 and 0 <= s < 61 and 0 <= us < 1e6):
        raise ReaderError(
            path, f"time of day {fields[:4]} out of range (hour < 24, minute < 60, us < 1e6)"
        )
    return min(_tod_s(h, m, s, us), math.nextafter(DAY_S, 0.0))


def _read_femto(path: Path) -> RawRecord:
    a = _load_text(path)
    if a.shape[1] != 6:
        return RawRecord(str(path), _as_2d(path, a))
    tod = _femto_time_of_day(path)
    # columns 0-3 are the time of day; keep them so that channel numbers match the file.
    # elapsed_s holds the time of day here; read_path makes it relative to the run.
    return RawRecord(str(path), _as_2d(path, a), rpm=_femto_rpm(path.parent.name), elapsed_s=tod)


def _npy_header(path: Path, fh: IO[bytes], member: str) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype of the ``.npy`` member open in ``fh`` (left at the first sample)."""
    try:
        version = npy.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = npy.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, fortran, dtype = npy.read_array_header_2_0(fh)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise ReaderError(path, f"array {member}: not a readable .npy member ({exc})") from None
    if fortran:
        raise ReaderError(path, f"array {member}: Fortran-ordered arrays are not supported")
    return tuple(int(v) for v in shape), np.dtype(dtype)


def _npz_rows(
    path: Path, zf: zipfile.ZipFile, member: str, shape: tuple[int, ...], dtype: np.dtype
) -> Iterator[NDArray]:
    """The rows (first axis) of one ``.npy`` member, decompressed one at a time."""
    row_shape = shape[1:]
    row_bytes = int(np.prod(row_shape)) * dtype.itemsize
    with zf.open(f"{member}.npy") as fh:
        _npy_header(path, fh, member)
        for i in range(shape[0]):
            try:
                buf = fh.read(row_bytes)
            except (OSError, EOFError, zipfile.BadZipFile) as exc:
                raise ReaderError(path, f"array {member}: row {i} unreadable ({exc})") from None
            if len(buf) != row_bytes:
                raise ReaderError(path, f"array {member}: truncated at row {i} of {shape[0]}")
            yield np.frombuffer(buf, dtype=dtype).reshape(row_shape)


def _femto_npz_layout(
    path: Path, zf: zipfile.ZipFile
) -> tuple[list[str], dict[str, tuple[tuple[int, ...], np.dtype]]]:
    """Check the arrays of a FEMTO run and return its snapshot names and array headers."""
    members = {n.removesuffix(".npy") for n in zf.namelist() if n.endswith(".npy")}
    missing = [k for k in _FEMTO_NPZ_KEYS if k not in members]
    if missing:
        raise ReaderError(
            path,
            "not a FEMTO run: expected arrays acc_milli_g, time_of_day and names, found "
            + (", ".join(sorted(members)) or "none"),
        )
    heads: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    for key in _FEMTO_NPZ_KEYS:
        with zf.open(f"{key}.npy") as fh:
            heads[key] = _npy_header(path, fh, key)
    (acc_shape, acc_dt), (tod_shape, tod_dt), (names_shape, names_dt) = (
        heads[k] for k in _FEMTO_NPZ_KEYS
    )
    if names_dt.kind != "U" or len(names_shape) != 1 or names_shape[0] == 0:
        raise ReaderError(
            path, f"array names must be a non-empty 1-D string array, got {names_dt} {names_shape}"
        )
    n = names_shape[0]
    for key, shape, dt, width in (
        ("acc_milli_g", acc_shape, acc_dt, 2),
        ("time_of_day", tod_shape, tod_dt, 4),
    ):
        if dt.kind not in "iu" or len(shape) != 3 or shape[0] != n or shape[2] != width:
            raise ReaderError(
                path,
                f"array {key} must be integers of shape ({n}, samples, {width}) "
                f"(one row per name), got {dt} {shape}",
            )
    if acc_shape[1] != tod_shape[1] or acc_shape[1] == 0:
        raise ReaderError(
            path,
            f"acc_milli_g and time_of_day must have the same, non-zero number of samples "
            f"per snapshot, got {acc_shape[1]} and {tod_shape[1]}",
        )
    row_bytes = acc_shape[1] * 6 * 8
    if row_bytes > MAX_FILE_BYTES:
        raise ReaderError(path, f"snapshots of {acc_shape[1]} samples exceed the size limit")
    with zf.open("names.npy") as fh:
        try:
            names = npy.read_array(fh, allow_pickle=False)
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
            raise ReaderError(path, f"array names unreadable ({exc})") from None
    return [str(v) for v in names], heads


def _read_femto_npz(path: Path) -> Iterator[RawRecord]:
    """Records of a whole FEMTO run packed in one ``.npz``, one snapshot at a time."""
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ReaderError(path, f"file of {size} bytes exceeds the {MAX_FILE_BYTES} byte limit")
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ReaderError(path, f"not a readable .npz file ({exc})") from None
    with zf:
        names, heads = _femto_npz_layout(path, zf)
        tods: list[float] = []
        for i, row in enumerate(_npz_rows(path, zf, "time_of_day", *heads["time_of_day"])):
            h, m, s, us = (float(v) for v in row[0])
            if not (0 <= h < 24 and 0 <= m < 60 and 0 <= s < 61 and 0 <= us < 1e6):
                raise ReaderError(path, f"{names[i]}: time of day {row[0].tolist()} out of range")
            tods.append(min(_tod_s(h, m, s, us), math.nextafter(DAY_S, 0.0)))
        clock = run_clock(tods)
        _log_clock(path, clock, names, tods)
        rpm = _femto_rpm(path.stem)
        acc_rows = _npz_rows(path, zf, "acc_milli_g", *heads["acc_milli_g"])
        tod_rows = _npz_rows(path, zf, "time_of_day", *heads["time_of_day"])
        for i, (acc, tod) in enumerate(zip(acc_rows, tod_rows, strict=True)):
            data = np.empty((acc.shape[0], 6))
            data[:, :4] = tod
            data[:, 4:] = acc / 1000.0
            yield RawRecord(
                f"{path}:{names[i]}",
                data,
                fs_hz=FEMTO_FS_HZ,
                rpm=rpm,
                elapsed_s=float(clock.elapsed_s[i]),
            )


def _read_ims(path: Path) -> RawRecord:
    g = [int(v) for v in _IMS_NAME.match(path.name).groups()]  # type: ignore[union-attr]
    t = datetime(g[0], g[1], g[2], g[3], g[4], g[5], tzinfo=UTC)
    a = _load_text(path)
    return RawRecord(str(path), _as_2d(path, a), start_ns=int(t.timestamp()) * 10**9)


#: MAT-file v5 data types and array classes (MathWorks, "MAT-File Format", R2024a, Tables 1-2).
_MI_INT8, _MI_INT32, _MI_UINT32, _MI_MATRIX, _MI_COMPRESSED = 1, 5, 6, 14, 15
_MX_NUMERIC = {6: "double", 7: "single", 8: "int8", 9: "uint8", 10: "int16", 11: "uint16",
               12: "int32", 13: "uint32", 14: "int64", 15: "uint64"}  # fmt: skip
_MAT_COMPLEX = 0x0800


@dataclass(frozen=True)
class _MatVar:
    name: str
    mx_class: int
    dims: tuple[int, ...]
    complex: bool
    data_bytes: int  # bytes of the real part's data element as declared

    @property
    def numeric(self) -> bool:
        return self.mx_class in _MX_NUMERIC

    @property
    def size(self) -> int:
        return math.prod(self.dims)


def _mat_tag(buf: bytes, pos: int, order: str) -> tuple[int, int, int]:
    """(type, bytes, offset of the data) of the data element tag at ``pos``."""
    (first,) = np.frombuffer(buf, dtype=f"{order}u4", count=1, offset=pos)
    if int(first) >> 16:  # small data element: type and size in one word, data in the next
        return int(first) & 0xFFFF, int(first) >> 16, pos + 4
    mtype, nbytes = (int(v) for v in np.frombuffer(buf, dtype=f"{order}u4", count=2, offset=pos))
    return mtype, nbytes, pos + 8


def _mat_matrix_header(buf: bytes, order: str) -> _MatVar | None:
    """Name, class, dimensions and declared data size of a miMATRIX element's content."""
    mtype, nbytes, pos = _mat_tag(buf, 0, order)  # array flags
    if mtype != _MI_UINT32 or nbytes != 8:
        return None
    flags = int(np.frombuffer(buf, dtype=f"{order}u4", count=1, offset=pos)[0])
    pos += 8
    mtype, nbytes, pos = _mat_tag(buf, pos, order)  # dimensions
    if mtype != _MI_INT32 or nbytes % 4 or nbytes == 0:
        return None
    dims = tuple(
        int(v) for v in np.frombuffer(buf, dtype=f"{order}i4", count=nbytes // 4, offset=pos)
    )
    pos += (nbytes + 7) // 8 * 8
    head = pos
    mtype, nbytes, pos = _mat_tag(buf, pos, order)  # array name
    if mtype != _MI_INT8:
        return None
    name = buf[pos : pos + nbytes].decode("ascii", errors="replace")
    pos = pos + max(nbytes, 4) if pos - head == 4 else pos + (nbytes + 7) // 8 * 8
    data_bytes = -1
    if flags & 0xFF in _MX_NUMERIC and pos + 8 <= len(buf):
        data_bytes = _mat_tag(buf, pos, order)[1]
    return _MatVar(name, flags & 0xFF, dims, bool(flags & _MAT_COMPLEX), data_bytes)


def _mat_variables(path: Path) -> list[_MatVar] | None:
    """The top-level variables of a MAT v5 file, from their headers only (None: not v5).

    A compressed variable is inflated only as far as its header (a few hundred bytes), so the
    sizes are known before anything is loaded (``scipy.io.whosmat`` inflates whole variables).
    """
    import zlib

    out: list[_MatVar] = []
    with path.open("rb") as fh:
        head = fh.read(128)
        if len(head) < 128 or head[126:128] not in (b"IM", b"MI"):
            return None  # v4 (uncompressed) or not MATLAB: loadmat decides
        order = "<" if head[126:128] == b"IM" else ">"
        size = path.stat().st_size
        pos = 128
        while pos + 8 <= size:
            fh.seek(pos)
            tag = fh.read(8)
            mtype, nbytes, _ = _mat_tag(tag, 0, order)
            if mtype == _MI_MATRIX:
                body = fh.read(min(nbytes, 4096))
            elif mtype == _MI_COMPRESSED:
                try:
                    body = zlib.decompressobj().decompress(fh.read(min(nbytes, 65536)), 4096)
                except zlib.error as exc:
                    raise ReaderError(
                        path, f"a compressed variable does not inflate ({exc})"
                    ) from None
                inner, _, start = _mat_tag(body, 0, order) if len(body) >= 8 else (0, 0, 0)
                body = body[start:] if inner == _MI_MATRIX else b""
            else:
                body = b""
            var = _mat_matrix_header(body, order) if len(body) >= 16 else None
            if var is not None:
                out.append(var)
            # compressed elements are not padded to 8 bytes; the others are
            pos += 8 + (nbytes if mtype == _MI_COMPRESSED else (nbytes + 7) // 8 * 8)
    return out


def _cwru_rate(path: Path, chans: list[str], n: int) -> float | None:
    """The sample rate of a CWRU record when its number or length gives it away (Hz)."""
    m = _CWRU_VAR.match(chans[0]) if chans else None
    if m is None:
        return None
    number = int(m.group(1))
    if number in CWRU_NORMAL_RECORDS:
        log.info(
            "%s: CWRU record %d is a normal baseline record, published only at %g Hz: read at "
            "that rate (the file states none; --fs overrides)",
            path,
            number,
            CWRU_NORMAL_FS_HZ,
        )
        return CWRU_NORMAL_FS_HZ
    if n > CWRU_12K_MAX_SAMPLES:
        log.warning(
            "%s: CWRU record %d holds %d samples, more than any 12 kHz record (~120 000, 10 s): "
            "it is probably a 48 kHz record; pass --fs 48000 if so",
            path,
            number,
            n,
        )
    return None


def _read_mat_v4(path: Path) -> RawRecord:
    """A file without a v5 header: loaded whole (v4 is never compressed), then checked."""
    from scipy.io import loadmat
    from scipy.io.matlab import MatReadError

    try:
        d = loadmat(path)
    except (MatReadError, ValueError, OSError, NotImplementedError, TypeError) as exc:
        raise ReaderError(path, f"not a readable MATLAB file ({exc})") from None
    num = [k for k, v in d.items() if isinstance(v, np.ndarray) and v.dtype.kind in "fiu"]
    num = [k for k in num if not k.startswith("__") and d[k].size > 16]
    if not num:
        raise ReaderError(path, "no signal variable (expected *_DE_time or a numeric array)")
    _check_expansion(path, int(d[num[0]].size), f"variable {num[0]} of shape {d[num[0]].shape}")
    data = np.asarray(d[num[0]], dtype=np.float64).ravel()[:, None]
    return RawRecord(str(path), _as_2d(path, data))


def _read_mat(path: Path) -> RawRecord:
    from scipy.io import loadmat
    from scipy.io.matlab import MatReadError

    try:
        variables = _mat_variables(path)
    except (OSError, ValueError) as exc:
        if isinstance(exc, ReaderError):
            raise
        raise ReaderError(path, f"not a readable MATLAB file ({exc})") from None
    if variables is None:
        return _read_mat_v4(path)
    by_name = {v.name: v for v in variables}
    keys = list(by_name)
    chans = sorted(k for k in keys if re.search(r"_(DE|FE|BA)_time$", k))
    order = {"DE": 0, "FE": 1, "BA": 2}
    chans.sort(key=lambda k: order[k.rsplit("_", 2)[-2]])
    if not chans:
        num = [k for k in keys if by_name[k].numeric and by_name[k].size > 16]
        if not num:
            raise ReaderError(path, "no signal variable (expected *_DE_time or a numeric array)")
        chans = num[:1]
    rpm_keys = [k for k in keys if k.endswith("RPM") and by_name[k].numeric]
    for k in chans:
        v = by_name[k]
        if not v.numeric or v.complex:
            raise ReaderError(path, f"variable {k} is not a real numeric array")
        _check_expansion(path, v.size, f"variable {k} of shape {v.dims}")
        if v.data_bytes > 8 * v.size:
            raise ReaderError(
                path, f"variable {k} of shape {v.dims} declares {v.data_bytes} bytes of data"
            )
    rpm_keys = [k for k in rpm_keys if by_name[k].size <= 16]
    try:
        d = loadmat(path, variable_names=chans + rpm_keys)
    except (MatReadError, ValueError, OSError, NotImplementedError, TypeError) as exc:
        raise ReaderError(path, f"not a readable MATLAB file ({exc})") from None
    missing = [k for k in chans if k not in d]
    if missing:
        raise ReaderError(path, f"variables {missing} could not be read")
    cols = [np.asarray(d[k], dtype=np.float64).ravel() for k in chans]
    n = min(c.size for c in cols)
    data = np.stack([c[:n] for c in cols], axis=1)
    rpm = None
    for k in rpm_keys:
        try:
            rpm = float(np.asarray(d[k]).ravel()[0])
        except (IndexError, ValueError, TypeError, KeyError):
            rpm = None
    fs = _cwru_rate(path, chans, n)
    return RawRecord(str(path), _as_2d(path, data), fs_hz=fs, rpm=rpm)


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
    if suffix == ".npz":
        try:
            with zipfile.ZipFile(p) as zf:
                names, _ = _femto_npz_layout(p, zf)
        except (zipfile.BadZipFile, OSError) as exc:
            raise ReaderError(p, f"not a readable .npz file ({exc})") from None
        raise ReaderError(p, f"a FEMTO run of {len(names)} snapshots: read it as a run (read_path)")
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
        yield from _read_femto_npz(p)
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
    snaps = [f for f in files if _FEMTO_NAME.match(f.name)]
    if snaps:
        temps = [f for f in files if _FEMTO_TEMP.match(f.name)]
        if temps:
            log.info("%s: %d FEMTO temperature files (temp_*.csv) skipped", p, len(temps))
            files = [f for f in files if not _FEMTO_TEMP.match(f.name)]
    tods = [_femto_time_of_day(f) for f in snaps]
    timed = [(f, t) for f, t in zip(snaps, tods, strict=True) if t is not None]
    elapsed: dict[Path, float] = {}
    if timed:
        clock = run_clock([t for _, t in timed])
        _log_clock(p, clock, [f.name for f, _ in timed], [t for _, t in timed])
        elapsed = {f: float(e) for (f, _), e in zip(timed, clock.elapsed_s, strict=True)}
    for f in files:
        r = read_file(f)
        if r.elapsed_s is not None and f in elapsed:
            r = RawRecord(r.source, r.data, r.fs_hz, r.start_ns, r.rpm, elapsed[f])
        yield r
