"""Indicator records, trend points and monitor status: the JSON messages between processes.

Records are pydantic models; they travel as JSON over Zenoh and are stored as JSON (with a
JSON Schema) in MCAP. Values are plain floats (numpy scalars are converted at the edge).
A record's health is a :class:`schemas.health.BearingHealth` (re-exported here, with the
names of its states and RUL sources).
"""

from __future__ import annotations

from datetime import UTC, datetime

from pydantic import BaseModel, ConfigDict, Field

from schemas.health import HEALTH_STATES, RUL_SOURCES, BearingHealth

#: Indicator names every bearing record carries, in display order.
INDICATOR_NAMES: tuple[str, ...] = (
    "msb_se",
    "msb_coherence",
    "bpfo_envelope",
    "rms",
    "kurtosis",
    "crest_factor",
    "peak",
    "velocity_rms",
    "hf_energy",
)


class BearingIndicators(BaseModel):
    """Indicators of one bearing over one window (units of the sensor where dimensional).

    Every value is finite: NaN and infinity are rejected, so a record's JSON is always
    valid JSON that reads back into the same record. ``velocity_rms`` may be absent (None),
    for sensors that do not measure acceleration, and ``hf_energy`` for sensors whose Nyquist
    frequency is not above the high band's lower edge (and in records written before it).
    """

    model_config = ConfigDict(frozen=True, allow_inf_nan=False)

    msb_se: float = Field(description="sum of |MSB-SE| over fault x carrier harmonics (unit^2)")
    msb_coherence: float = Field(description="mean MSB coherence of those pairs, 0..1")
    bpfo_envelope: float = Field(description="envelope amplitude at BPFO harmonics, summed (unit)")
    rms: float = Field(description="root mean square of the window (unit)")
    kurtosis: float = Field(description="Pearson kurtosis of the window (3 for Gaussian)")
    crest_factor: float = Field(description="peak / rms")
    peak: float = Field(description="largest absolute sample (unit)")
    velocity_rms: float | None = Field(
        default=None,
        ge=0,
        description="broadband vibration velocity RMS, 10-1000 Hz (mm/s, ISO 10816-3); None "
        "when the sensor's unit is not an acceleration (g, m/s^2, mm/s^2)",
    )
    hf_energy: float | None = Field(
        default=None,
        ge=0,
        description="mean square of the window above [indicator] hf_cutoff_hz (unit^2; "
        "default a quarter of the sample rate); None when Nyquist is not above the cutoff",
    )


#: Series of a bearing's health served by the trend queryable besides the indicators: one
#: point per bearing and window (not per sensor), ``null`` where the health has no value yet.
HEALTH_SERIES: tuple[str, ...] = ("health_index", "rul_s", "rul_low_s", "rul_high_s")

#: Coded health series served by the trend queryable besides :data:`HEALTH_SERIES`: one point
#: per bearing and window whose value is a code, not a quantity. ``state``: the index of the
#: bearing's state in :data:`HEALTH_STATES` (0 learning, 1 ok, 2 watch, 3 alarm; ``null`` for
#: a record without health); ``rul_source``: the index of the RUL's source in
#: :data:`RUL_SOURCES` (0 prior, 1 model; ``null`` without a RUL). Kept apart from
#: :data:`HEALTH_SERIES`, whose quantities the historian stores as columns.
HEALTH_CODED_SERIES: tuple[str, ...] = ("state", "rul_source")


class IndicatorRecord(BaseModel):
    """One bearing's indicators over one window, as published and logged by a monitor."""

    model_config = ConfigDict(frozen=True)

    version: int = 1
    machine: str
    sensor: str
    bearing: str
    window_start_ns: int = Field(description="absolute start of the window, ns since the epoch")
    window_s: float = Field(gt=0, description="window length (s)")
    rpm: float | None = Field(default=None, description="reference shaft speed used (rpm)")
    first_seq: int = Field(ge=0, description="sequence number of the first frame in the window")
    last_seq: int = Field(ge=0, description="sequence number of the last frame in the window")
    monitor: str = Field(default="", description="id of the monitor that computed it")
    indicators: BearingIndicators
    health: BearingHealth | None = Field(
        default=None, description="the bearing's health after this window (None: not computed)"
    )

    @property
    def time(self) -> datetime:
        """Window start as an aware UTC datetime."""
        return datetime.fromtimestamp(self.window_start_ns / 1e9, tz=UTC)


class TrendPoint(BaseModel):
    """One point of a trend: the window start (ns since the epoch) and the value."""

    t_ns: int
    value: float


class TrendReply(BaseModel):
    """A monitor's answer to a trend query (see :mod:`schemas.keys`).

    ``indicator`` is an indicator (a series per sensor: ``sensor`` names the one answered) or
    one of :data:`HEALTH_SERIES` (one series per bearing: ``sensor`` is None, and ``latest``
    is the bearing's latest record, whose ``health`` is the bearing's current health).
    """

    machine: str
    bearing: str
    indicator: str
    points: list[TrendPoint]
    total: int = Field(description="points matching the query before the limit was applied")
    sensor: str | None = Field(default=None, description="the sensor whose series this is")
    sensors: list[str] = Field(
        default_factory=list, description="sensors with a series of this bearing"
    )
    latest: IndicatorRecord | None = Field(
        default=None, description="the bearing's latest record (replies of health series)"
    )


class MonitorStatus(BaseModel):
    """A monitor's counters and state, published periodically on its status key."""

    monitor: str
    machine: str
    started_ns: int
    updated_ns: int
    sensors: list[str] = Field(default_factory=list)
    bearings: list[str] = Field(default_factory=list)
    frames_received: int = 0
    frames_dropped: dict[str, int] = Field(default_factory=dict)
    windows_computed: int = 0
    windows_skipped: dict[str, int] = Field(default_factory=dict)
    queue_depth: int = 0
    lag_s: float = 0.0
    storage_ok: bool = True
    storage_error: str | None = None
    last_window_ns: int | None = None
    #: The historian writer's state (all None when the monitor has no historian): whether
    #: its last write worked, the error since, records waiting, records lost (queue full).
    historian_ok: bool | None = None
    historian_error: str | None = None
    historian_queued: int | None = None
    historian_lost: int | None = None
    #: Files the retention policy removed since start, and their bytes (None: no policy).
    retention_removed_files: int | None = None
    retention_removed_bytes: int | None = None


class HealthReset(BaseModel):
    """A request to restart a bearing's health (baseline, state and age), e.g. after a repair.

    Sent by the API (token-protected) to the monitors of the machine on
    :func:`schemas.keys.health_reset`; the monitor applies it from its next window, logs it
    in its MCAP file (channel ``clearmon.health_reset``, with who and why) and answers with
    :class:`HealthResetReply`.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    machine: str = Field(min_length=1, max_length=64)
    bearing: str = Field(min_length=1, max_length=64)
    by: str = Field(min_length=1, max_length=200, description="who asked for it")
    reason: str = Field(min_length=1, max_length=2000, description="why (replaced, serviced...)")
    age_at_start_h: float = Field(default=0.0, ge=0, description="age of the bearing now (h)")
    requested_ns: int = Field(ge=0, description="when it was asked, ns since the epoch")


#: How a monitor's error reply to a :class:`HealthReset` begins when it does not accept resets
#: (started without ``--allow-reset``); the API answers such a refusal with 403.
RESET_REFUSED = "health reset refused"


class HealthResetReply(BaseModel):
    """A monitor's answer to a :class:`HealthReset`."""

    monitor: str
    machine: str
    bearing: str
    applied: bool
    message: str = ""


__all__ = [
    "HEALTH_CODED_SERIES",
    "HEALTH_SERIES",
    "HEALTH_STATES",
    "INDICATOR_NAMES",
    "RESET_REFUSED",
    "RUL_SOURCES",
    "BearingHealth",
    "BearingIndicators",
    "HealthReset",
    "HealthResetReply",
    "IndicatorRecord",
    "MonitorStatus",
    "TrendPoint",
    "TrendReply",
]
