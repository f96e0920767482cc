"""``clearmon bench``: run every benchmark in ``bench/``, print a table, write results.json."""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import sys
import time
from pathlib import Path

NAME = "bench"
HELP = "run the benchmarks in bench/ and write bench/results.json"
log = logging.getLogger(__name__)


def _bench_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "bench"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags of ``clearmon bench``."""
    p.add_argument("--quick", action="store_true", help="fewer repeats, smaller loads")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--only", action="append", default=[], help="run only bench_NAME (repeatable)")
    p.add_argument("--out", type=Path, help="results file (default bench/results.json)")


def _flatten(prefix: str, d: object, rows: list[tuple[str, object]]) -> None:
    if isinstance(d, dict):
        for k, v in d.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, rows)
    else:
        rows.append((prefix, d))


def run(args: argparse.Namespace) -> int:
    """Import each bench module, call ``run(quick)``, collect and print the figures."""
    bdir = _bench_dir()
    if not bdir.is_dir():
        print(
            f"clearmon bench: no bench/ directory at {bdir} (run from a source checkout)",
            file=sys.stderr,
        )
        return 2
    sys.path.insert(0, str(bdir.parent))
    from bench._timing import machine_info

    names = sorted(p.stem for p in bdir.glob("bench_*.py"))
    if args.only:
        names = [n for n in names if n.removeprefix("bench_") in args.only or n in args.only]
    results: dict[str, object] = {"machine": machine_info(), "quick": args.quick}
    failed = 0
    for name in names:
        t0 = time.monotonic()
        log.info("running %s", name)
        try:
            mod = importlib.import_module(f"bench.{name}")
            results[name.removeprefix("bench_")] = mod.run(quick=args.quick)
        except Exception as exc:  # a failing benchmark is reported, the others still run
            log.error("%s failed: %s", name, exc)
            results[name.removeprefix("bench_")] = {"error": str(exc)}
            failed += 1
        log.info("%s took %.1f s", name, time.monotonic() - t0)
    out = args.out or bdir / "results.json"
    out.write_text(json.dumps(results, indent=1, default=str) + "\n")
    if args.json:
        print(json.dumps(results, indent=1, default=str))
    else:
        rows: list[tuple[str, object]] = []
        _flatten("", {k: v for k, v in results.items() if k != "machine"}, rows)
        width = max(len(k) for k, _ in rows)
        for k, v in rows:
            cell = f"{v:.4g}" if isinstance(v, float) else str(v)
            print(f"{k:<{width}}  {cell}")
        print(f"results written to {out}")
    return 1 if failed else 0
