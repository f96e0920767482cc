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
    priors_toml,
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


def read_actual_rul(path: Path) -> dict[str, float]:
    """Run name to actual RUL (s) from a JSON object or a ``name,seconds`` CSV.

    Raises
    ------
    ValueError
        Naming the file, the line or key, and the rule broken.
    """
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read ({exc.strerror or exc})") from None
    out: dict[str, float] = {}
    if text.lstrip().startswith("{"):
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
        items = [(str(k), v, f"key {k!r}") for k, v in data.items()]
    else:
        items = []
        for i, line in enumerate(text.splitlines(), 1):
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            parts = [x.strip() for x in line.replace(";", ",").split(",")]
            if len(parts) != 2:
                raise ValueError(f"{path}: line {i}: expected 'run,actual_rul_s', got {line!r}")
            items.append((parts[0], parts[1], f"line {i}"))
    for name, v, where in items:
        try:
            x = float(v)
        except (TypeError, ValueError):
            if where == "line 1" and not out:
                continue  # a header row
            raise ValueError(f"{path}: {where}: actual RUL {v!r} is not a number") from None
        if not (x >= 0 and x != float("inf")):
            raise ValueError(f"{path}: {where}: actual RUL {v!r} must be finite and >= 0 s")
        if name in out:
            raise ValueError(f"{path}: {where}: run {name!r} given twice")
        out[name] = x
    if not out:
        raise ValueError(f"{path}: no run given")
    return out


def print_truncated(t: dict[str, Any], out: Any) -> None:
    """Truncated runs scored the challenge's way."""
    out.write(f"\ntruncated runs ({t['protocol']})\n")
    out.write(f"{'run':<14}{'monitored s':>12}{'actual s':>10}{'RUL s':>10}{'10-90 % s':>18}"
              f"{'src':>7}{'state':>9}{'Er %':>9}{'score':>7}\n")  # fmt: skip
    for x in t["estimates"]:
        band = "-" if x["rul_low_s"] is None else f"{x['rul_low_s']:.0f}-{x['rul_high_s']:.0f}"
        out.write(
            f"{x['run']:<14}{x['monitored_s']:>12.0f}{x['actual_rul_s']:>10.0f}"
            f"{_fmt(x['rul_s'], '.0f'):>10}{band:>18}{x['rul_source'] or '-':>7}{x['state']:>9}"
            f"{_fmt(x['percent_error']):>9}{x['score']:>7.3f}\n"
        )
    out.write(
        f"\nmean PHM 2012 score: {_fmt(t['mean_score'], '.3f')}; by condition "
        + ", ".join(f"{k}: {v:.3f}" for k, v in t["mean_score_by_condition"].items())
        + f"; actual RUL inside the 10-90 % band: {_fmt(t['band_coverage'], '.2f')}\n"
    )


def _fmt(v: Any, spec: str = ".1f") -> str:
    return "-" if v is None else format(v, spec)


def print_table(rep: dict[str, Any], out: Any) -> None:
    """The report for people."""
    s = rep["summary"]
    out.write(
        f"{s['runs']} runs to failure, {s['hours']:.1f} h monitored "
        f"(the failing bearing's id: {rep['bearing']})\n\n"
    )
    out.write(f"{'run':<14}{'hours':>7}{'alarm lead %':>14}{'lead h':>8}{'watch lead %':>14}"
              f"{'nuis. alarm':>12}{'nuis. watch':>12}  HI monot. (all / 15)\n")  # fmt: skip
    for e in rep["runs"]:
        hi = e["indicators"].get("health_index", {})
        out.write(
            f"{e['run']:<14}{e['hours']:>7.2f}{_fmt(e['alarm']['lead_pct']):>14}"
            f"{_fmt(e['alarm']['lead_h'], '.2f'):>8}{_fmt(e['watch']['lead_pct']):>14}"
            f"{e['alarm']['nuisance_episodes']:>12}{e['watch']['nuisance_episodes']:>12}"
            f"  {_fmt(hi.get('monotonicity'), '.3f')} / {_fmt(hi.get('monotonicity_15'), '.3f')}\n"
        )
    out.write(
        f"\nalarm on every run: {s['alarm_on_every_run']}; median alarm lead "
        f"{s['median_alarm_lead_pct']:.1f} % of life (watch {s['median_watch_lead_pct']:.1f} %); "
        f"nuisance per 10 h: alarm {_fmt(s['nuisance_alarm_per_10h'], '.2f')}, "
        f"watch {_fmt(s['nuisance_watch_per_10h'], '.2f')}\n"
    )
    if rep["across_runs"]:
        out.write(f"\n{'indicator':<24}{'trendability':>14}{'prognosability':>16}\n")
        for k, v in rep["across_runs"].items():
            out.write(f"{k:<24}{v['trendability']:>14.3f}{v['prognosability']:>16.3f}\n")
    rul = rep["rul"]
    if rul:
        out.write(f"\nRUL ({rul['protocol']})\n")
        out.write(f"{'run':<14}{'frac':>6}{'actual s':>10}{'RUL s':>10}{'10-90 % s':>18}"
                  f"{'src':>7}{'Er %':>9}{'score':>7}\n")  # fmt: skip
        for x in rul["estimates"]:
            band = f"{x['rul_low_s']:.0f}-{x['rul_high_s']:.0f}"
            out.write(
                f"{x['run']:<14}{x['fraction']:>6.3f}{x['actual_rul_s']:>10.0f}{x['rul_s']:>10.0f}"
                f"{band:>18}{x['rul_source']:>7}{x['percent_error']:>9.1f}{x['score']:>7.3f}"
                f"{'' if x['challenge'] else '  (extra)'}\n"
            )
        out.write(
            f"\nmean PHM 2012 score at the challenge's fractions: "
            f"{_fmt(rul['mean_score_challenge_fractions'], '.3f')}; by condition "
            + ", ".join(f"{k}: {v:.3f}" for k, v in rul["mean_score_by_condition"].items())
            + f"; actual RUL inside the 10-90 % band: {_fmt(rul['band_coverage'], '.2f')}\n"
        )


def print_tuning(t: dict[str, Any], out: Any) -> None:
    """The leave-one-run-out choice of the state settings."""
    out.write(f"\nstate settings, {t['protocol']}\n")
    for x in t["held_out"]:
        s = x["selected"]
        out.write(
            f"{x['run']:<14} selected {'+'.join(s.get('indicators', []))} watch "
            f"{s.get('watch')} alarm {s.get('alarm')} confirm {s.get('confirm')}: lead "
            f"{_fmt(x['lead_pct'])} %, {x['nuisance_episodes']} nuisance\n"
        )
    out.write(
        f"held out: median alarm lead {t['held_out_median_lead_pct']:.1f} %, alarm on every run "
        f"{t['held_out_alarm_on_every_run']}, nuisance {t['held_out_nuisance_per_10h']:.2f} per "
        f"10 h; selected on all runs: {t['selected_on_all_runs']}\n"
    )


def _ground_truth(path: Path) -> Path | None:
    """The ground-truth sidecar a synthesized dataset's manifest names, if any."""
    man = path / "manifest.json"
    if not man.is_file():
        return None
    try:
        name = json.loads(man.read_text()).get("generator", {}).get("ground_truth")
    except (OSError, ValueError):
        return None
    return path / name if isinstance(name, str) and (path / name).is_file() else None


def print_clearance(name: str, per: dict[str, Any], out: Any) -> None:
    """A synthesized run's health against its true clearances."""
    out.write(f"\n{name}: health against the true clearance (ground truth)\n")
    out.write(
        f"{'bearing':<8}{'role':<10}{'growth um':>10}{'at watch':>10}{'at alarm':>10}"
        f"{'watch ep.':>10}{'alarm ep.':>10}{'final':>10}  Spearman HI / MSB-SE / env\n"
    )
    for b, e in per.items():
        c = e["spearman_with_clearance"]
        out.write(
            f"{b:<8}{e['role']:<10}{e['clearance_growth_um']:>10.1f}"
            f"{_fmt(e['growth_at_first_watch_um']):>10}{_fmt(e['growth_at_first_alarm_um']):>10}"
            f"{e['watch_episodes']:>10}{e['alarm_episodes']:>10}{e['final_state']:>10}  "
            + " / ".join(_fmt(c[k], ".2f") for k in ("health_index", "msb_se", "bpfo_envelope"))
            + "\n"
        )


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
        gt = _ground_truth(Path(p))
        if gt is not None:
            try:
                clearance[r.name] = clearance_report(r, machine, json.loads(gt.read_text()))
            except (ValueError, KeyError) as exc:
                print(f"clearmon evaluate: {gt}: {exc}", file=sys.stderr)
                return 2
    if clearance:
        rep["clearance"] = clearance
    if args.tune and full:
        rep["tuning"] = tune_states(full, machine, bearing)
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
