"""Validation of the health answer on runs to failure: what ``clearmon evaluate`` computes.

Rooms:

- :mod:`~service.evaluation.runs`: :class:`RunData` (a run's windows: indicators, faults and
  health per bearing), :func:`read_run` (through :func:`service.batch.analyze_paths`, the path of
  ``clearmon analyze`` and of the monitor), :func:`health_of` (the run's health again with other
  settings or priors), :func:`history` (a bearing's tracker history), :func:`rul_history`
  (that of the index its RUL follows), :func:`read_actual_rul` (the truncated runs' file) and
  :func:`ground_truth_path` (a synthesized dataset's sidecar).
- :mod:`~service.evaluation.scores`: :func:`evaluate_runs` (monotonicity, trendability,
  prognosability, alarm leads, nuisance episodes, leave-one-run-out RUL with the IEEE PHM 2012
  score), :func:`fold_priors` (each leave-one-out fold's priors), :func:`score_truncated` (the
  challenge's own scoring), :func:`fit_machine_priors` and :func:`priors_toml` (priors fitted
  on all runs, for a machine's ``[health]``).
- :mod:`~service.evaluation.clearance`: :func:`clearance_report`, a synthesized run's health
  against its true clearances.
- :mod:`~service.evaluation.tuning`: :func:`tune_states`, the leave-one-run-out choice of the
  state settings over :data:`TUNING_GRID`.
- :mod:`~service.evaluation.report`: the reports for people (``print_*``), written by the CLI.
- :mod:`~service.evaluation.table11`: a synthesized dataset's Table 11 (``clearmon synth
  --evaluate``): monotonicity and correlation with the true clearance per indicator and bearing
  (:func:`~service.evaluation.table11.evaluate_dataset`, re-exported by
  :mod:`simulator.evaluate`).
"""

from service.evaluation.clearance import clearance_report
from service.evaluation.report import print_clearance, print_table, print_truncated, print_tuning
from service.evaluation.runs import (
    LEVEL,
    RunData,
    ground_truth_path,
    health_of,
    history,
    read_actual_rul,
    read_run,
    rul_history,
)
from service.evaluation.scores import (
    CHALLENGE_FRACTIONS,
    EXTRA_FRACTIONS,
    N_INSTANTS,
    evaluate_runs,
    fit_machine_priors,
    fold_priors,
    priors_toml,
    score_truncated,
)
from service.evaluation.tuning import (
    LEAD_TIE_PCT,
    MAX_NUISANCE_PER_10H,
    TUNING_GRID,
    select_states,
    tune_states,
)

__all__ = [
    "CHALLENGE_FRACTIONS",
    "EXTRA_FRACTIONS",
    "LEAD_TIE_PCT",
    "LEVEL",
    "MAX_NUISANCE_PER_10H",
    "N_INSTANTS",
    "TUNING_GRID",
    "RunData",
    "clearance_report",
    "evaluate_runs",
    "fit_machine_priors",
    "fold_priors",
    "ground_truth_path",
    "health_of",
    "history",
    "print_clearance",
    "print_table",
    "print_truncated",
    "print_tuning",
    "priors_toml",
    "read_actual_rul",
    "read_run",
    "rul_history",
    "score_truncated",
    "select_states",
    "tune_states",
]
