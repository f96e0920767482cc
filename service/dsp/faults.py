"""The fault families of a rolling bearing and the answer types of a diagnosis.

What each family predicts at one speed (:func:`family_lines`), the lines found in a
squared-envelope spectrum (:class:`Line`), a family's score (:class:`FamilyScore`) and the
answer for one window (:class:`Diagnosis`), each with a JSON-ready ``to_dict``. The scoring is
:mod:`service.dsp.harmonic_sums`, the decision :mod:`service.dsp.diagnosis`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Protocol

__all__ = [
    "FAULTS",
    "LINE_SNR",
    "NONE",
    "Diagnosis",
    "FamilyLines",
    "FamilyScore",
    "FaultFrequencies",
    "Line",
    "RoundedRecord",
    "family_lines",
    "round6",
    "rounded_fields",
]

#: Fault families, in the order they are reported.
FAULTS = ("outer_race", "inner_race", "rolling_element", "cage")
#: The answer when no family is detected.
NONE = "none"
#: Normalised power a harmonic needs to count on its own: ``ln 100`` (1 % false alarm per line
#: under noise, 6.6 dB above the mean floor).
LINE_SNR = math.log(100.0)


class FaultFrequencies(Protocol):
    """Fault frequencies of one bearing at one speed (Hz), as
    :class:`schemas.kinematics.BearingFrequencies` holds them."""

    @property
    def shaft_hz(self) -> float: ...
    @property
    def bpfo_hz(self) -> float: ...
    @property
    def bpfi_hz(self) -> float: ...
    @property
    def bsf_hz(self) -> float: ...
    @property
    def ftf_hz(self) -> float: ...


@dataclass(frozen=True)
class FamilyLines:
    """What one fault family predicts: a fundamental and, for some, a sideband spacing (Hz)."""

    family: str
    fundamental_hz: float
    sideband_hz: float | None = None


def family_lines(freqs: FaultFrequencies) -> tuple[FamilyLines, ...]:
    """The four fault families of a bearing at one speed.

    Parameters
    ----------
    freqs : FaultFrequencies
        Shaft and fault frequencies (Hz), e.g. ``machine.frequencies(rpm).bearings[id]``.

    Returns
    -------
    tuple of FamilyLines
        Outer race ``BPFO``; inner race ``BPFI`` with ``f_r`` sidebands; rolling element
        ``2 BSF`` (the ball strikes both races once per spin) with ``FTF`` sidebands (the
        ball passes in and out of the load zone with the cage); cage ``FTF``. Families whose
        frequency is not finite and positive (orders not configured) are left out.

    References
    ----------
    R. B. Randall, J. Antoni, "Rolling element bearing diagnostics - a tutorial", MSSP 25
    (2011) 485-520, Sec. 2.1 and Fig. 6 (the typical envelope spectra of each fault).
    """
    cand = (
        FamilyLines("outer_race", freqs.bpfo_hz),
        FamilyLines("inner_race", freqs.bpfi_hz, freqs.shaft_hz),
        FamilyLines("rolling_element", 2.0 * freqs.bsf_hz, freqs.ftf_hz),
        FamilyLines("cage", freqs.ftf_hz),
    )
    return tuple(
        f
        for f in cand
        if math.isfinite(f.fundamental_hz)
        and f.fundamental_hz > 0
        and (f.sideband_hz is None or (math.isfinite(f.sideband_hz) and f.sideband_hz > 0))
    )


class RoundedRecord:
    """A flat dataclass record whose ``to_dict`` rounds its ``float`` fields to 6 digits."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (floats rounded to 6 significant digits)."""
        return rounded_fields(self)


@dataclass(frozen=True)
class Line(RoundedRecord):
    """One line of a family in the squared-envelope spectrum.

    Attributes
    ----------
    family : str
        Fault family.
    kind : str
        ``harmonic``, ``lower_sideband`` or ``upper_sideband``.
    order : int
        Harmonic number ``h`` (a sideband's is that of its harmonic).
    predicted_hz : float
        Kinematic prediction at the window's speed (Hz).
    frequency_hz : float
        Where the line was found (Hz, refined between bins).
    amplitude : float
        Its squared-envelope amplitude (sensor unit^2, scalloping-corrected).
    snr_db : float
        Its power over the local mean noise floor (dB).
    """

    family: str
    kind: str
    order: int
    predicted_hz: float
    frequency_hz: float
    amplitude: float
    snr_db: float


@dataclass(frozen=True)
class FamilyScore:
    """How strongly one family shows in its best band.

    Attributes
    ----------
    family : str
        Fault family.
    predicted_hz : float
        Predicted fundamental (Hz).
    fundamental_hz : float
        Fundamental of the best harmonic sum within the tolerance (Hz).
    band_hz : (float, float)
        Demodulation band where the family scored best (Hz).
    harmonics : int
        Harmonics in the sum (those inside the band's usable envelope range).
    statistic : float
        The harmonic sum ``T`` (sum of normalised powers; mean H under noise).
    log10_p : float
        log10 of its false-alarm probability, corrected for every fundamental, band and
        family searched (0 at most).
    significant : int
        Harmonics with normalised power ``>= LINE_SNR`` on their own.
    detected : bool
        Whether the family passes the decision rule.
    reason : str
        Why not, when not: ``below threshold``, ``single line``, ``shaft harmonics``,
        ``cage not specific``.
    lines : tuple of Line
        Harmonics and sidebands at the best fundamental.
    """

    family: str
    predicted_hz: float
    fundamental_hz: float
    band_hz: tuple[float, float]
    harmonics: int
    statistic: float
    log10_p: float
    significant: int
    detected: bool
    reason: str
    lines: tuple[Line, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (without the lines)."""
        return {
            "family": self.family,
            "predicted_hz": round6(self.predicted_hz),
            "fundamental_hz": round6(self.fundamental_hz),
            "band_hz": [round6(self.band_hz[0]), round6(self.band_hz[1])],
            "harmonics": self.harmonics,
            "statistic": round6(self.statistic),
            "log10_p": round6(self.log10_p),
            "significant": self.significant,
            "detected": self.detected,
            "reason": self.reason,
        }


@dataclass(frozen=True)
class Diagnosis:
    """The answer for one window of one bearing.

    Attributes
    ----------
    fault : str
        One of :data:`FAULTS` or ``none``.
    confidence : float
        0..1, 0 at the decision boundary. With ``e = -log10 p`` of a family and
        ``e* = -log10 alpha``: for a fault ``clip((e - e*) / e*) clip((m - e*) / e*)``, ``m``
        its lead over the next family's ``e``; for ``none``
        ``clip((e* - max e) / e*)`` over every family. See ``docs/diagnosis.md``.
    band_hz : (float, float)
        Demodulation band of the answer's evidence (Hz).
    band_kurtosis : float
        Spectral kurtosis of that band.
    prewhitened : bool
        Whether cepstral pre-whitening was applied.
    line_power_fraction : float
        Share of the window's power in discrete lines (the pre-whitening criterion).
    threshold_log10_p : float
        ``log10(alpha)``: a family needs ``log10_p`` at or below it.
    evidence : tuple of Line
        Lines of the answer's family (for ``none``: of the best-scoring family).
    scores : tuple of FamilyScore
        Every family, most significant first.
    note : str
        Why ``none`` despite a detected family (``ambiguous: ...``), else empty.
    """

    fault: str
    confidence: float
    band_hz: tuple[float, float]
    band_kurtosis: float
    prewhitened: bool
    line_power_fraction: float
    threshold_log10_p: float
    evidence: tuple[Line, ...]
    scores: tuple[FamilyScore, ...]
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values: fault, confidence, band, evidence lines and family scores."""
        return {
            "fault": self.fault,
            "confidence": round(self.confidence, 4),
            "band_hz": [round6(self.band_hz[0]), round6(self.band_hz[1])],
            "band_kurtosis": round6(self.band_kurtosis),
            "prewhitened": self.prewhitened,
            "line_power_fraction": round6(self.line_power_fraction),
            "threshold_log10_p": round6(self.threshold_log10_p),
            "harmonics": [ln.to_dict() for ln in self.evidence],
            "scores": [s.to_dict() for s in self.scores],
            "note": self.note,
        }


def round6(v: float) -> float:
    """A float rounded to 6 significant digits (finite), for compact JSON."""
    v = float(v)
    if not math.isfinite(v) or v == 0.0:
        return v
    return round(v, 5 - math.floor(math.log10(abs(v))))


def rounded_fields(record: Any) -> dict[str, Any]:
    """The fields of a dataclass record in order, those typed ``float`` through :func:`round6`.

    Parameters
    ----------
    record : dataclass instance
        A flat record (:class:`Line`, :class:`service.dsp.evidence.Marker`, ...).
    """
    return {
        f.name: round6(v) if f.type == "float" else v
        for f in fields(record)
        for v in (getattr(record, f.name),)
    }
