"""``clearmon audit``: recompute every logged indicator from the logged frames and compare."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import Any

NAME = "audit"
HELP = "recompute the indicators of an MCAP log from its raw frames and compare (offline)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the flags of ``clearmon audit``."""
    parser.add_argument("path", type=Path, metavar="PATH", help="MCAP file or log directory")
    parser.add_argument(
        "--tolerance",
        type=float,
        default=None,
        metavar="REL",
        help="relative tolerance per value (default 1e-9)",
    )
    parser.add_argument(
        "--strict",
        action="store_true",
        help="also fail when a logged record cannot be recomputed (its frames are not in "
        "PATH) or a recomputed window has no logged record",
    )


def run(args: argparse.Namespace) -> int:
    """Audit and print a summary.

    Exit 0 if it matches, 1 on a mismatch, 2 on bad input or when a file is refused (its
    reading stopped on a record that breaks a rule of the readers), 130 when interrupted
    (SIGINT or SIGTERM: the audit stops before its next record).
    """
    from service.offline.audit import audit
    from service.offline.audit_report import DEFAULT_TOLERANCE, AuditInputError

    tol = DEFAULT_TOLERANCE if args.tolerance is None else args.tolerance
    if not tol >= 0:
        print(f"clearmon audit: --tolerance must be >= 0, got {tol}", file=sys.stderr)
        return 2
    stop = threading.Event()
    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda *_: stop.set())
    try:
        report = audit(args.path, tolerance=tol, stop=stop)
    except AuditInputError as exc:
        print(f"clearmon audit: {exc}", file=sys.stderr)
        return 2
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print(report.summary())
    for refused in report.refused_files:
        print(f"clearmon audit: refused {refused}", file=sys.stderr)
    if report.interrupted:
        print("clearmon audit: interrupted before the end of the input", file=sys.stderr)
        print("INTERRUPTED")
        return 130
    ok = report.passed(strict=args.strict)
    if report.records_compared == 0 and report.records_logged:
        print("no logged record could be recomputed from the frames in this input")
    verdict = "PASS" if ok else "FAIL"
    exact = " (bit for bit)" if report.bit_identical else ""
    print(f"{verdict}{exact}")
    if report.refused_files:
        return 2
    return 0 if ok else 1
