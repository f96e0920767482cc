"""The evaluation's reports for people: the runs to failure, the truncated runs, a synthesized
run's clearances and the state tuning, each written to a text stream."""

from __future__ import annotations

from typing import Any


def print_truncated(t: dict[str, Any], out: Any) -> None:
    """Truncated runs scored the challenge's way."""
    out.write(f"\ntruncated runs ({t['protocol']})\n")
    out.write(f"{'run':<14}{'monitored s':>12}{'actual s':>10}{'RUL s':>10}{'10-90 % s':>18}"
              f"{'src':>7}{'state':>9}{'Er %':>9}{'score':>7}\n")  # fmt: skip
    for x in t["estimates"]:
        band = "-" if x["rul_low_s"] is None else f"{x['rul_low_s']:.0f}-{x['rul_high_s']:.0f}"
        out.write(
            f"{x['run']:<14}{x['monitored_s']:>12.0f}{x['actual_rul_s']:>10.0f}"
            f"{fmt(x['rul_s'], '.0f'):>10}{band:>18}{x['rul_source'] or '-':>7}{x['state']:>9}"
            f"{fmt(x['percent_error']):>9}{x['score']:>7.3f}\n"
        )
    out.write(
        f"\nmean PHM 2012 score: {fmt(t['mean_score'], '.3f')}; by condition "
        + ", ".join(f"{k}: {v:.3f}" for k, v in t["mean_score_by_condition"].items())
        + f"; actual RUL inside the 10-90 % band: {fmt(t['band_coverage'], '.2f')}\n"
    )


def fmt(v: Any, spec: str = ".1f") -> str:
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
            f"{e['run']:<14}{e['hours']:>7.2f}{fmt(e['alarm']['lead_pct']):>14}"
            f"{fmt(e['alarm']['lead_h'], '.2f'):>8}{fmt(e['watch']['lead_pct']):>14}"
            f"{e['alarm']['nuisance_episodes']:>12}{e['watch']['nuisance_episodes']:>12}"
            f"  {fmt(hi.get('monotonicity'), '.3f')} / {fmt(hi.get('monotonicity_15'), '.3f')}\n"
        )
    out.write(
        f"\nalarm on every run: {s['alarm_on_every_run']}; median alarm lead "
        f"{s['median_alarm_lead_pct']:.1f} % of life (watch {s['median_watch_lead_pct']:.1f} %); "
        f"nuisance per 10 h: alarm {fmt(s['nuisance_alarm_per_10h'], '.2f')}, "
        f"watch {fmt(s['nuisance_watch_per_10h'], '.2f')}\n"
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
            f"{fmt(rul['mean_score_challenge_fractions'], '.3f')}; by condition "
            + ", ".join(f"{k}: {v:.3f}" for k, v in rul["mean_score_by_condition"].items())
            + f"; actual RUL inside the 10-90 % band: {fmt(rul['band_coverage'], '.2f')}\n"
        )


def print_tuning(t: dict[str, Any], out: Any) -> None:
    """The leave-one-run-out choice of the state settings."""
    out.write(f"\nstate settings, {t['protocol']}\n")
    for x in t["held_out"]:
        s = x["selected"]
        out.write(
            f"{x['run']:<14} selected {'+'.join(s.get('indicators', []))} watch "
            f"{s.get('watch')} alarm {s.get('alarm')} confirm {s.get('confirm')}: lead "
            f"{fmt(x['lead_pct'])} %, {x['nuisance_episodes']} nuisance\n"
        )
    out.write(
        f"held out: median alarm lead {t['held_out_median_lead_pct']:.1f} % "
        f"(lower quartile {t['held_out_q25_lead_pct']:.1f} %), alarm on every run "
        f"{t['held_out_alarm_on_every_run']}, nuisance {t['held_out_nuisance_per_10h']:.2f} per "
        f"10 h; selected on all runs: {t['selected_on_all_runs']}\n"
    )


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
            f"{fmt(e['growth_at_first_watch_um']):>10}{fmt(e['growth_at_first_alarm_um']):>10}"
            f"{e['watch_episodes']:>10}{e['alarm_episodes']:>10}{e['final_state']:>10}  "
            + " / ".join(fmt(c[k], ".2f") for k in ("health_index", "msb_se", "bpfo_envelope"))
            + "\n"
        )
