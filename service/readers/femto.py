"""FEMTO (PRONOSTIA) runs: run names, operating conditions, and ``acc_*.csv`` snapshots."""

from __future__ import annotations

import math
import re
from pathlib import Path

from service.readers.clock import DAY_S, tod_s
from service.readers.common import RawRecord, ReaderError, as_2d
from service.readers.text import delimiter_of, load_text

FEMTO_NAME = re.compile(r"^acc_(\d+)\.csv$")
#: PRONOSTIA's temperature files beside the acceleration snapshots of a run (10 Hz, one file a
#: minute): not vibration, skipped in a folder of ``acc_*.csv`` snapshots.
FEMTO_TEMP = re.compile(r"^temp_(\d+)\.csv$")
_FEMTO_RUN = re.compile(r"^Bearing(\d+)_(\d+)$")

#: Sample rate of the PRONOSTIA accelerometers (Hz).
FEMTO_FS_HZ = 25600.0
#: PRONOSTIA operating conditions: condition number -> (speed in rpm, radial load in N)
#: (Nectoux et al., IEEE PHM 2012; the challenge's Table of conditions).
FEMTO_CONDITIONS: dict[int, tuple[float, float]] = {
    1: (1800.0, 4000.0),
    2: (1650.0, 4200.0),
    3: (1500.0, 5000.0),
}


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
    if FEMTO_NAME.match(p.name):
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


def femto_rpm(name: str) -> float | None:
    c = femto_condition(name)
    return None if c is None else c[1]


def femto_time_of_day(path: Path) -> float | None:
    """Time of day (s) of a FEMTO snapshot's first row, or None when it is not that layout."""
    try:
        with path.open("r", encoding="utf-8", errors="strict") as fh:
            head = fh.readline()
    except (OSError, UnicodeDecodeError) as exc:
        raise ReaderError(path, f"cannot read as text ({exc})") from None
    # the columns' separator by the loader's own rule: a comma, or a semicolon (the published
    # Bearing1_4 test run's snapshots); read otherwise it gave no time of day, and a run of
    # snapshots 10 s apart was taken as 0.1 s records back to back
    fields = head.strip().split(delimiter_of(head) or ",")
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
    return min(tod_s(h, m, s, us), math.nextafter(DAY_S, 0.0))


def read_femto(path: Path) -> RawRecord:
    a = load_text(path)
    if a.shape[1] != 6:
        return RawRecord(str(path), as_2d(path, a))
    tod = femto_time_of_day(path)
    # columns 0-3 are the time of day; keep them so that channel numbers match the file.
    # elapsed_s holds the time of day here; read_path makes it relative to the run.
    return RawRecord(str(path), as_2d(path, a), rpm=femto_rpm(path.parent.name), elapsed_s=tod)
