"""Table 11 of the synthesized run (``clearmon synth --evaluate``): moved to
:mod:`service.evaluation.table11` (pure service code: it reads a dataset and analyses it with
the monitor's path); its names stay importable from here."""

from service.evaluation.table11 import (
    INSTANTS,
    envelope_blocked_harmonics,
    evaluate_dataset,
    format_table,
    with_tolerance,
)

__all__ = [
    "INSTANTS",
    "envelope_blocked_harmonics",
    "evaluate_dataset",
    "format_table",
    "with_tolerance",
]
