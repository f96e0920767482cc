"""What an audit found: the report, its mismatches and per-indicator statistics.

:class:`AuditReport` is filled by :mod:`service.offline.audit_session` and returned by
:func:`service.offline.audit.audit`; its counters are flat attributes (``health_*``,
``evidence_*``) because the CLI, the benchmarks and the tests read them by name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from schemas.records import INDICATOR_NAMES
from service.storage.errors import LogReadError

#: Default relative tolerance of the comparison.
DEFAULT_TOLERANCE = 1e-9
#: Mismatches kept in the report (all are counted).
MAX_REPORTED = 50


class AuditInputError(LogReadError):
    """The input cannot be audited (no file, not MCAP, no machine metadata)."""


@dataclass
class Mismatch:
    """One logged value that differs from the recomputed one."""

    machine: str
    sensor: str
    bearing: str
    window_start_ns: int
    field: str
    logged: Any
    recomputed: Any
    rel: float

    def __str__(self) -> str:
        return (
            f"{self.machine}/{self.sensor}/{self.bearing} @ {self.window_start_ns}: "
            f"{self.field} logged {self.logged!r} recomputed {self.recomputed!r} "
            f"(rel {self.rel:.3g})"
        )


@dataclass
class IndicatorStat:
    """Comparison statistics of one indicator over every compared record."""

    compared: int = 0
    exact: int = 0
    max_rel: float = 0.0


@dataclass
class AuditReport:
    """What an audit found.

    Attributes
    ----------
    files : int
        Files read.
    truncated_files : list of str
        Files read only up to a cut (crash, full disk) with the reason.
    refused_files : list of str
        Files whose reading stopped on a record that breaks a rule of the readers (a limit,
        a chunk that does not decompress to its declared size, a malformed record, too many
        invalid messages), with the reason: the audit fails.
    interrupted : bool
        The audit was stopped (SIGINT/SIGTERM) before it read everything: it fails.
    frames, frames_invalid : int
        Logged frames read, and those that did not decode.
    records_logged : int
        Logged indicator records (duplicates included).
    records_compared : int
        Logged records matched with a recomputed one.
    records_exact : int
        Compared records equal bit for bit in every field.
    unverified : int
        Logged records without a recomputed window.
    missing : int
        Recomputed records absent from the log.
    duplicates : int
        Logged records seen more than once (same key).
    mismatches : int
        Compared records with at least one field beyond the tolerance.
    indicators : dict
        :class:`IndicatorStat` per indicator name.
    examples : list of Mismatch
        The first mismatches.
    tolerance : float
        Relative tolerance used.
    signal_s : float
        Seconds of signal recomputed (windows x window length, per sensor summed).
    elapsed_s : float
        Wall time of the audit.
    """

    files: int = 0
    truncated_files: list[str] = field(default_factory=list)
    refused_files: list[str] = field(default_factory=list)
    interrupted: bool = False
    frames: int = 0
    frames_invalid: int = 0
    records_logged: int = 0
    records_compared: int = 0
    records_exact: int = 0
    unverified: int = 0
    missing: int = 0
    duplicates: int = 0
    mismatches: int = 0
    windows: int = 0
    indicators: dict[str, IndicatorStat] = field(
        default_factory=lambda: {n: IndicatorStat() for n in INDICATOR_NAMES}
    )
    examples: list[Mismatch] = field(default_factory=list)
    unverified_examples: list[str] = field(default_factory=list)
    tolerance: float = DEFAULT_TOLERANCE
    signal_s: float = 0.0
    frame_signal_s: float = 0.0
    elapsed_s: float = 0.0
    #: Logged health answers recomputed from each file's starting state and its records.
    health_compared: int = 0
    health_exact: int = 0
    health_mismatches: int = 0
    health_examples: list[str] = field(default_factory=list)
    #: Logged evidence snapshots, recomputed from their window's frames and compared.
    evidence_logged: int = 0
    evidence_compared: int = 0
    evidence_exact: int = 0
    evidence_mismatches: int = 0
    evidence_unverified: int = 0
    evidence_examples: list[str] = field(default_factory=list)
    #: Logged records (and evidence snapshots) whose window's frames the retention policy
    #: removed (its removal log): not checked, a pass unless ``strict``.
    removed_by_retention: int = 0
    evidence_removed_by_retention: int = 0
    #: Frames files removed by retention (the removal log's entries).
    files_removed: int = 0

    def passed(self, strict: bool = False) -> bool:
        """True when no value mismatches, no file was refused and the audit ran to its end
        (and, if ``strict``, nothing is unverified/missing)."""
        if (
            self.mismatches
            or self.health_mismatches
            or self.evidence_mismatches
            or self.refused_files
            or self.interrupted
        ):
            return False
        return not strict or (
            self.unverified == 0
            and self.missing == 0
            and self.evidence_unverified == 0
            and self.removed_by_retention == 0
            and self.evidence_removed_by_retention == 0
        )

    @property
    def bit_identical(self) -> bool:
        """Every compared record reproduced exactly."""
        return self.records_compared > 0 and self.records_exact == self.records_compared

    def summary(self) -> str:
        """A human-readable multi-line summary."""
        lines = [
            f"files read           {self.files}"
            + (f" ({len(self.truncated_files)} cut short)" if self.truncated_files else "")
            + (f" ({len(self.refused_files)} refused)" if self.refused_files else ""),
            f"frames               {self.frames}"
            + (f" ({self.frames_invalid} invalid)" if self.frames_invalid else ""),
            f"windows recomputed   {self.windows}",
            f"records logged       {self.records_logged}"
            + (f" ({self.duplicates} duplicates)" if self.duplicates else ""),
            f"records compared     {self.records_compared}",
            f"bit-for-bit equal    {self.records_exact}",
            f"mismatches           {self.mismatches} (tolerance {self.tolerance:g} relative)",
            f"unverified (no frames for the window)  {self.unverified}",
            f"{self.removed_by_retention} windows not checked: frames removed by retention "
            f"({self.files_removed} files in the removal log; "
            f"{self.evidence_removed_by_retention} evidence snapshots)",
            f"missing (recomputed, not logged)       {self.missing}",
            f"health recomputed     {self.health_compared} "
            f"({self.health_exact} bit-for-bit equal, {self.health_mismatches} mismatches)",
            f"evidence recomputed   {self.evidence_compared} of {self.evidence_logged} "
            f"({self.evidence_exact} bit-for-bit equal, {self.evidence_mismatches} mismatches, "
            f"{self.evidence_unverified} unverified)",
            "max relative difference per indicator:",
        ]
        for name, st in self.indicators.items():
            lines.append(f"  {name:<14} {st.max_rel:.3g}  ({st.exact}/{st.compared} exact)")
        if self.signal_s and self.elapsed_s:
            lines.append(
                f"speed                {self.frame_signal_s / self.elapsed_s:.0f}x real time "
                f"({self.frame_signal_s:.1f} s of signal in {self.elapsed_s:.2f} s)"
            )
        for path in self.truncated_files:
            lines.append(f"cut short: {path}")
        for path in self.refused_files:
            lines.append(f"REFUSED {path}")
        if self.interrupted:
            lines.append("INTERRUPTED before the end of the input")
        for m in self.examples:
            lines.append(f"MISMATCH {m}")
        for u in self.unverified_examples:
            lines.append(f"unverified {u}")
        for h in self.health_examples:
            lines.append(f"HEALTH MISMATCH {h}")
        for e in self.evidence_examples:
            lines.append(f"EVIDENCE {e}")
        return "\n".join(lines)
