"""``clearmon historian import LOGDIR... --db URL``: rebuild or backfill the historian from
MCAP logs (the ground truth), idempotently; ``clearmon historian prune --db URL
--older-than-d D``: delete what is older than a records age."""

from __future__ import annotations

import argparse
import logging
import sys
from dataclasses import dataclass, field
from pathlib import Path

NAME = "historian"
HELP = "the historian database: import (rebuild or backfill) from MCAP logs, prune by age"
log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare ``clearmon historian import``."""
    sub = parser.add_subparsers(dest="historian_command", metavar="ACTION")
    sub.required = True
    imp = sub.add_parser(
        "import",
        help="write every indicator record of MCAP logs to the historian (records already "
        "stored are skipped: safe to repeat)",
    )
    imp.add_argument("paths", nargs="+", type=Path, metavar="LOGDIR", help="log dir or file")
    imp.add_argument(
        "--db",
        required=True,
        metavar="URL",
        help="historian URL: sqlite:///PATH (relative), sqlite:////ABS/PATH, or "
        "postgresql://user@host:port/db",
    )
    imp.add_argument(
        "--batch", type=int, default=5000, metavar="N", help="records per transaction (5000)"
    )
    pr = sub.add_parser(
        "prune",
        help="delete the windows older than an age, and the rollup buckets that end by then "
        "(what a monitor with [retention] records_max_age_d does every hour)",
    )
    pr.add_argument("--db", required=True, metavar="URL", help="historian URL")
    pr.add_argument(
        "--older-than-d", type=float, required=True, metavar="D", help="age in days (> 0)"
    )
    pr.add_argument("--machine", default=None, help="only this machine (default: all)")


@dataclass
class ImportReport:
    """What an import read and stored, per file."""

    files: int = 0
    read: int = 0
    stored: int = 0
    refused: list[str] = field(default_factory=list)


def import_logs(paths: list[Path], url: str, batch: int = 5000) -> ImportReport:
    """Write every record of the MCAP files under ``paths`` to the historian at ``url``.

    Parameters
    ----------
    paths : list of Path
        Log directories (searched recursively) or files.
    url : str
        Historian URL (:func:`service.historian.url.open_historian`).
    batch : int
        Records per transaction.

    Returns
    -------
    ImportReport

    Raises
    ------
    FileNotFoundError
        A path does not exist.
    HistorianConfigError, HistorianUnavailable
        A bad URL or option; the database failed.
    """
    from clearmon.progress import progress
    from service.historian.backfill import import_records
    from service.historian.errors import HistorianConfigError
    from service.historian.url import open_historian
    from service.storage.reader import iter_records, log_files
    from service.storage.scan import ScanResult

    if batch < 1:
        raise HistorianConfigError("batch", "must be >= 1", batch)
    with open_historian(url) as historian:
        files = sorted({f for p in paths for f in log_files(p)})
        report = ImportReport(files=len(files))
        for f in progress(files, desc="historian import"):
            results: list[ScanResult] = []
            counts = import_records(historian, iter_records(f, results), batch=batch)
            report.read += counts.read
            report.stored += counts.stored
            for res in results:
                if not res.complete and res.error:
                    report.refused.append(f"{res.path}: {res.error}")
        historian.flush()
    return report


def prune(url: str, older_than_d: float, machine: str | None = None) -> dict[str, int]:
    """Delete the historian's windows older than ``older_than_d`` days (from now).

    Parameters
    ----------
    url : str
        Historian URL.
    older_than_d : float
        Age (days, > 0).
    machine : str, optional
        Only this machine.

    Returns
    -------
    dict of str to int
        Rows deleted per table (:meth:`SqlHistorian.prune`).
    """
    import time

    from service.historian.errors import HistorianConfigError
    from service.historian.url import open_historian

    if not older_than_d > 0:
        raise HistorianConfigError("--older-than-d", "must be > 0 (days)", older_than_d)
    with open_historian(url) as historian:
        return historian.prune(time.time_ns() - round(older_than_d * 86400e9), machine)


def run(args: argparse.Namespace) -> int:
    """Exit 0 when every file was read (or the prune done), 1 when the database failed, 2 on
    bad input."""
    from service.historian.errors import HistorianConfigError, HistorianUnavailable

    if args.historian_command == "prune":
        try:
            out = prune(args.db, args.older_than_d, args.machine)
        except HistorianConfigError as exc:
            print(f"clearmon historian: {exc}", file=sys.stderr)
            return 2
        except HistorianUnavailable as exc:
            print(f"clearmon historian: database unavailable: {exc}", file=sys.stderr)
            return 1
        print("deleted: " + ", ".join(f"{k} {v}" for k, v in out.items()))
        return 0

    try:
        report = import_logs(args.paths, args.db, batch=args.batch)
    except (FileNotFoundError, HistorianConfigError) as exc:
        print(f"clearmon historian: {exc}", file=sys.stderr)
        return 2
    except HistorianUnavailable as exc:
        print(f"clearmon historian: database unavailable: {exc}", file=sys.stderr)
        return 1
    print(
        f"{report.files} file(s), {report.read} record(s) read, {report.stored} new "
        f"(already stored: {report.read - report.stored})"
    )
    for r in report.refused:
        print(f"clearmon historian: stopped reading {r}", file=sys.stderr)
    return 0
