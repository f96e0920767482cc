"""Parameters and priors of the health layer, as frozen dataclasses in SI units (seconds).

The service layer converts a machine's ``[health]`` section (hours and counts, as engineers
write them) into the priors once; everything in :mod:`service.prognostics` trusts them. The
rule of the baseline, index and states is :class:`schemas.health.HealthParams` (the section's
own fields, read as they are; its ``baseline_s`` gives seconds).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

# The baseline, index and state rule is one model shared with the ``[health]`` section and the
# API; it is named here too, beside the priors, for the modules of this package.
from schemas.health import HealthParams as HealthParams


@dataclass(frozen=True)
class LifeParams:
    """Weibull life of the bearing type under the machine's duty.

    Attributes
    ----------
    scale_s : float
        Weibull scale (s): 63.2 % of bearings have failed by this age.
    shape : float
        Weibull shape (dimensionless).
    age_at_start_s : float
        Age of the bearing when monitoring starts (s), e.g. time since installation.
    source : str
        Where the prior comes from (``rated L10``, ``learned from N runs``...).
    operating_points : tuple of (rpm, load N)
        Operating points (shaft speed in rpm, the bearing's radial load in N); the life is
        that at the first, and the age counts in equivalent time there
        (:func:`service.prognostics.life.life_use_factor`). Empty: ages in plain time.
    load_exponent : float
        ISO 281 load-life exponent (3 for ball, 10/3 for roller bearings).
    """

    scale_s: float
    shape: float
    age_at_start_s: float = 0.0
    source: str = "configured"
    operating_points: tuple[tuple[float, float], ...] = ()
    load_exponent: float = 3.0


@dataclass(frozen=True)
class DegradationPrior:
    """Prior of the exponential degradation model ``ln HI = a + b tau`` after onset.

    Attributes
    ----------
    mean : tuple of float
        Prior mean of ``(a, b)``: ``a`` dimensionless (log health index at onset), ``b`` in 1/s.
    cov : tuple of tuple of float
        Prior covariance of ``(a, b)`` (2 x 2).
    noise_var : float
        Variance of ``ln HI`` about the model (dimensionless).
    failure_log_hi : float
        Natural log of the health index at end of life (the failure criterion).
    source : str
        Where the prior comes from.
    """

    mean: tuple[float, float]
    cov: tuple[tuple[float, float], tuple[float, float]]
    noise_var: float
    failure_log_hi: float
    source: str = "configured"


@dataclass(frozen=True)
class IndicatorFailure:
    """A configured failure criterion on one indicator, and the prior of its model.

    After onset, ``d = max over sensors of ln(x / level)`` is modelled as ``a + b tau`` (the
    exponential model of :mod:`service.prognostics.degradation` on the indicator itself) and
    extrapolated to ``d = 0``.

    Attributes
    ----------
    indicator : str
        Indicator name (a field of the indicator records).
    level : float
        Failure level (the indicator's unit, e.g. mm/s or g).
    prior : DegradationPrior
        Prior of ``(a, b)`` (``b`` in 1/s) and the scatter of ``d``; ``failure_log_hi`` is 0.
    """

    indicator: str
    level: float
    prior: DegradationPrior


@dataclass(frozen=True)
class Priors:
    """Everything learned or configured before monitoring starts, with its version."""

    life: LifeParams
    degradation: DegradationPrior
    version: str = "1"
    extra: dict[str, Any] = field(default_factory=dict)
    #: Weibull of the time from onset to end of life (``age_at_start_s`` unused), if known.
    after_onset: LifeParams | None = None
    #: Weibull of the age at the onset of the degradation that ends the life, if known: while
    #: the RUL's index has no onset, the RUL is the time to onset given none by the present
    #: age plus ``after_onset`` (None: the life prior given survival to the present age).
    before_onset: LifeParams | None = None
    #: Weibull of the time from the first alarm of the last episode to end of life, if known.
    after_alarm: LifeParams | None = None
    #: A configured failure criterion on an indicator, if any.
    indicator_failure: IndicatorFailure | None = None
    #: Factor on the distances from the median to the 10 % and 90 % quantiles of the RUL
    #: (the band's calibration, learned by leave one out; 1: the band as computed).
    rul_band_scale: float = 1.0

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able form (for MCAP metadata and the audit)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Priors:
        """Inverse of :meth:`to_dict`."""
        deg = d["degradation"]
        fail = d.get("indicator_failure")
        return cls(
            life=_life(d["life"]),
            degradation=_degradation(deg),
            version=str(d.get("version", "1")),
            extra=dict(d.get("extra", {})),
            after_onset=None if d.get("after_onset") is None else _life(d["after_onset"]),
            after_alarm=None if d.get("after_alarm") is None else _life(d["after_alarm"]),
            before_onset=None if d.get("before_onset") is None else _life(d["before_onset"]),
            rul_band_scale=float(d.get("rul_band_scale", 1.0)),
            indicator_failure=None
            if fail is None
            else IndicatorFailure(
                str(fail["indicator"]), float(fail["level"]), _degradation(fail["prior"])
            ),
        )


def _life(d: dict[str, Any]) -> LifeParams:
    life = dict(d)
    life["operating_points"] = tuple(
        (float(n), float(p)) for n, p in life.get("operating_points", ())
    )
    return LifeParams(**life)


def _degradation(deg: dict[str, Any]) -> DegradationPrior:
    return DegradationPrior(
        mean=(float(deg["mean"][0]), float(deg["mean"][1])),
        cov=(
            (float(deg["cov"][0][0]), float(deg["cov"][0][1])),
            (float(deg["cov"][1][0]), float(deg["cov"][1][1])),
        ),
        noise_var=float(deg["noise_var"]),
        failure_log_hi=float(deg["failure_log_hi"]),
        source=str(deg.get("source", "configured")),
    )
