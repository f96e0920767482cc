"""``clearmon evaluate``: the health answer on runs to failure (leads, nuisance, RUL scores)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from schemas.errors import ConfigError
from schemas.machine import MachineConfig, load_machine
from service.analysis import AnalysisError
from service.evaluation import (
    RunData,
    clearance_report,
    evaluate_runs,
    fit_machine_priors,
    ground_truth_path,
    print_clearance,
    print_table,
    print_truncated,
    print_tuning,
    priors_toml,
    read_actual_rul,
    read_run,
    score_truncated,
    tune_states,
)
from service.readers import ReaderError, run_name

NAME = "evaluate"
HELP = "evaluate health, alarms and RUL on runs to failure (leave one run out)"
log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags of ``clearmon evaluate``."""
    p.add_argument(
        "paths",
        nargs="+",
        metavar="PATH",
        help="runs, one per PATH: to failure, or truncated (--actual-rul)",
    )
    p.add_argument("--machine", default="femto", help="preset name or machine TOML (femto)")
    p.add_argument("--rpm", type=float, help="reference shaft speed in rpm (default: per run)")
    p.add_argument("--bearing", help="the bearing that failed (default: the first)")
    p.add_argument("--json", action="store_true", help="the report as one JSON object")
    p.add_argument(
        "--fit-priors",
        action="store_true",
        help="also print the [health] prior keys fitted on all the runs (to freeze in a TOML)",
    )
    p.add_argument(
        "--tune",
        action="store_true",
        help="also choose the state settings by leave one run out over the documented grid "
        "(docs/health.md; about 2 min for the six FEMTO runs)",
    )
    p.add_argument(
        "--tune-rule",
        choices=("median", "q25"),
        default="median",
        help="the statistic of the training runs' alarm leads --tune maximises: median (the "
        "first defaults' rule) or q25, the lower quartile (the femto preset's indicator)",
    )
    p.add_argument("--jobs", type=int, default=2, help="runs analysed in parallel (default 2)")
    p.add_argument(
        "--actual-rul",
        metavar="FILE",
        help="truncated runs, scored the challenge's way: a JSON object or a CSV of run name "
        "and actual RUL in s after the run's last window; those PATHs get one estimate each "
        "(priors fitted on the other PATHs, runs to failure, when there are two or more; "
        "else the machine's)",
    )


def _read(args: tuple[str, MachineConfig, float | None]) -> RunData:
    path, machine, rpm = args
    try:
        return read_run(path, machine, rpm=rpm)
    except ReaderError as exc:
        # ReaderError does not unpickle (two-argument __init__): from a worker process it would
        # break the pool; a plain AnalysisError carries the same message across
        raise AnalysisError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    """Evaluate and print; exit 2 with one line on unreadable input."""
    if args.rpm is not None and not args.rpm > 0:
        print(f"clearmon evaluate: --rpm must be positive, got {args.rpm}", file=sys.stderr)
        return 2
    try:
        machine = load_machine(args.machine)
        if args.bearing is not None:
            machine.bearing(args.bearing)
    except ConfigError as exc:
        print(f"clearmon evaluate: {exc}", file=sys.stderr)
        return 2
    except KeyError:
        print(f"clearmon evaluate: unknown bearing {args.bearing!r}", file=sys.stderr)
        return 2
    actual: dict[str, float] = {}
    if args.actual_rul is not None:
        try:
            actual = read_actual_rul(Path(args.actual_rul))
        except ValueError as exc:
            print(f"clearmon evaluate: --actual-rul {exc}", file=sys.stderr)
            return 2
        if not any(run_name(p) in actual for p in args.paths):
            print(
                f"clearmon evaluate: --actual-rul {args.actual_rul}: none of its runs "
                f"({', '.join(sorted(actual))}) is among the PATHs",
                file=sys.stderr,
            )
            return 2
    work = [(p, machine, args.rpm) for p in args.paths]
    try:
        if args.jobs > 1 and len(work) > 1:
            with ProcessPoolExecutor(max_workers=min(args.jobs, len(work))) as ex:
                runs = list(ex.map(_read, work))
        else:
            runs = [_read(w) for w in work]
    except (ReaderError, AnalysisError) as exc:
        print(f"clearmon evaluate: {exc}", file=sys.stderr)
        return 2
    for r, p in zip(runs, args.paths, strict=True):
        if len(r.run_time_s) < 2:
            print(f"clearmon evaluate: {p}: fewer than two windows", file=sys.stderr)
            return 2
    bearing = args.bearing or machine.bearings[0].id
    truncated = [r for r in runs if r.name in actual]
    full = [r for r in runs if r.name not in actual]
    rep: dict[str, Any] = (
        evaluate_runs(full, machine, bearing=bearing) if full else {"bearing": bearing}
    )
    if truncated:
        priors, src = None, "the machine's [health] section"
        if len(full) >= 2:
            try:
                priors = fit_machine_priors(full, machine, bearing)
            except ValueError as exc:
                print(f"clearmon evaluate: priors for the truncated runs: {exc}", file=sys.stderr)
                return 2
            src = "fitted on " + ", ".join(r.name for r in full)
        rep["truncated"] = score_truncated(truncated, actual, machine, bearing, priors, src)
    clearance: dict[str, Any] = {}
    for r, p in zip(runs, args.paths, strict=True):
        if r.name in actual:
            continue
        gt = ground_truth_path(Path(p))
        if gt is not None:
            try:
                clearance[r.name] = clearance_report(r, machine, json.loads(gt.read_text()))
            except (ValueError, KeyError) as exc:
                print(f"clearmon evaluate: {gt}: {exc}", file=sys.stderr)
                return 2
    if clearance:
        rep["clearance"] = clearance
    if args.tune and full:
        rep["tuning"] = tune_states(full, machine, bearing, args.tune_rule)
    if args.fit_priors and full:
        rep["fitted_priors_toml"] = priors_toml(fit_machine_priors(full, machine, bearing))
    if args.json:
        sys.stdout.write(json.dumps(rep) + "\n")
    else:
        if full:
            print_table(rep, sys.stdout)
        if "truncated" in rep:
            print_truncated(rep["truncated"], sys.stdout)
        for name, per in rep.get("clearance", {}).items():
            print_clearance(name, per, sys.stdout)
        if "tuning" in rep:
            print_tuning(rep["tuning"], sys.stdout)
        if "fitted_priors_toml" in rep:
            sys.stdout.write("\n[health] priors fitted on all runs:\n" + rep["fitted_priors_toml"])
    return 0
