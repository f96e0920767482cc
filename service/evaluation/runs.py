"""A run to failure as the evaluation holds it: its windows' indicators, faults and health
(:class:`RunData`, read by :func:`read_run` through
:func:`service.offline.batch.analyze_paths`, the monitor's
:class:`~service.pipeline.records.RecordPipeline`), its
health again with other settings or priors (:func:`health_of`), a bearing's tracker history
(:func:`history`) and that of the index its RUL follows (:func:`rul_history`), and the
actual-RUL file of truncated runs (:func:`read_actual_rul`)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from schemas.machine import MachineConfig
from schemas.records import HEALTH_STATES, BearingIndicators
from service.dsp.trend import PAPER_INSTANTS
from service.health import MachineHealth
from service.offline.batch import analyze_paths
from service.prognostics.fit import RunHistory
from service.prognostics.life import equivalent_ages
from service.prognostics.params import Priors
from service.readers import femto_condition, run_name

#: State to level: -1 learning, 0 ok, 1 watch, 2 alarm.
LEVEL = {s: i - 1 for i, s in enumerate(HEALTH_STATES)}
N_INSTANTS = PAPER_INSTANTS


@dataclass
class RunData:
    """One run's windows: indicators per sensor, faults and health per bearing."""

    name: str
    condition: int | None
    run_time_s: list[float] = field(default_factory=list)
    #: per window: the reference-shaft speed used (rpm)
    rpm: list[float | None] = field(default_factory=list)
    #: per window: bearing -> sensor -> indicators
    indicators: list[dict[str, dict[str, BearingIndicators]]] = field(default_factory=list)
    faults: list[dict[str, dict[str, str | None]]] = field(default_factory=list)
    health: list[dict[str, dict[str, Any]]] = field(default_factory=list)

    @property
    def hours(self) -> float:
        """Duration monitored (h)."""
        return (self.run_time_s[-1] - self.run_time_s[0]) / 3600.0 if self.run_time_s else 0.0


def read_run(
    path: str,
    machine: MachineConfig,
    *,
    rpm: float | None = None,
    progress: Callable[[int], None] | None = None,
) -> RunData:
    """Analyse one run (with the machine's priors) and keep what the evaluation needs."""
    name = run_name(path)
    cond = femto_condition(name)
    run = RunData(name, cond[0] if cond else None)
    last_t: float | None = None
    for row in analyze_paths([path], machine, rpm=rpm):
        t = row["run_time_s"]
        if t != last_t:
            run.run_time_s.append(t)
            run.rpm.append(row["rpm"])
            run.indicators.append({})
            run.faults.append({})
            run.health.append({})
            last_t = t
            if progress is not None:
                progress(1)
        for b, vals in row["bearings"].items():
            h = vals.pop("health", None)
            run.indicators[-1].setdefault(b, {})[row["sensor"]] = BearingIndicators(**vals)
            if h is not None:
                run.health[-1][b] = h
                run.faults[-1].setdefault(b, {})[row["sensor"]] = h["sensor_faults"].get(
                    row["sensor"]
                )
    return run


def health_of(
    run: RunData,
    machine: MachineConfig,
    priors: Priors | None,
    resets: dict[str, int] | None = None,
) -> list[dict[str, dict[str, Any]]]:
    """The run's health again (per window, per bearing), from its stored indicators, with
    other settings or priors; the run itself is not changed.

    ``resets`` maps a bearing to the window index before which it is reset (a replacement,
    as the engineer's reset call would do it in the running system). Only the pipeline's last
    part runs again (:meth:`service.health.MachineHealth.update`): the windows are already
    analysed and joined, each holds every sensor of its bearing.
    """
    mh = MachineHealth(machine, priors)
    out = []
    for i, (t, rpm, inds, faults) in enumerate(
        zip(run.run_time_s, run.rpm, run.indicators, run.faults, strict=True)
    ):
        for b, at in (resets or {}).items():
            if at == i and b in mh.trackers:
                mh.reset(b)
        out.append(
            {b: mh.update(b, t, s, faults.get(b), rpm).model_dump() for b, s in inds.items()}
        )
    return out


def history(
    run: RunData,
    bearing: str,
    health: list[dict[str, dict[str, Any]]] | None = None,
    machine: MachineConfig | None = None,
) -> RunHistory:
    """The tracker's history of one bearing over a run (its own health, or ``health``), with
    equivalent ages where the ``machine`` has operating points."""
    windows = run.health if health is None else health
    hs = [h[bearing] for h in windows]
    age = np.array([h["age_s"] for h in hs])
    eq = None
    if machine is not None and machine.health.operating_points:
        rpm = [r for r, h in zip(run.rpm, windows, strict=True) if bearing in h]
        eq = equivalent_ages(
            age,
            rpm,
            [(float(n), float(p)) for n, p in machine.health.operating_points],
            machine.health.load_life_exponent,
        )
    return RunHistory(
        run.name,
        age,
        np.array([np.nan if h["health_index"] is None else h["health_index"] for h in hs]),
        np.array([LEVEL[h["state"]] for h in hs]),
        np.array([np.nan if h["onset_s"] is None else h["onset_s"] for h in hs]),
        eq,
    )


def rul_history(run: RunData, bearing: str, machine: MachineConfig) -> RunHistory:
    """The history of the index the RUL follows, which priors are fitted on: the bearing's
    own (:func:`history`), or, where ``[health] rul_indicators`` differs from ``indicators``,
    that of a tracker fusing ``rul_indicators`` over the same windows (its index, states and
    onset: what the RUL side of the machine's tracker computes)."""
    if not machine.health.rul_decoupled:
        return history(run, bearing, machine=machine)
    cfg = machine.health.model_copy(
        update={"indicators": machine.health.rul_index_indicators, "rul_indicators": None}
    )
    m = machine.model_copy(update={"health": cfg})
    return history(run, bearing, health_of(run, m, None), machine)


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


def ground_truth_path(path: Path) -> Path | None:
    """The ground-truth sidecar a synthesized dataset's manifest names, if any."""
    man = path / "manifest.json"
    if not man.is_file():
        return None
    try:
        name = json.loads(man.read_text()).get("generator", {}).get("ground_truth")
    except (OSError, ValueError):
        return None
    return path / name if isinstance(name, str) and (path / name).is_file() else None
