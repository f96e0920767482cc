"""Typed settings of the dashboard API, built by a function so tests can override them.

Every limit the API enforces lives here, with its default documented in ``docs/api.md``. There
are no health thresholds: the monitors compute the health with the machine's ``[health]``
section, and the API serves it.
"""

from __future__ import annotations

import ipaddress
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from dashboard_api.errors import InsecureBindError

#: Shortest bearer token accepted (characters).
MIN_TOKEN_LENGTH = 24

#: Hard upper bound of one ``/trend`` page (points); ``Settings.max_page`` may lower it.
HARD_MAX_PAGE = 5000

#: Indicators compared in the Table 11 view and plotted on the dashboard, in display order.
COMPARED_INDICATORS: tuple[str, ...] = ("msb_se", "bpfo_envelope", "rms", "kurtosis")


class Settings(BaseModel):
    """Settings of one API process."""

    model_config = ConfigDict(frozen=True)

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    #: Bearer token, optional; at least :data:`MIN_TOKEN_LENGTH` characters (a 24-character
    #: ``secrets.token_urlsafe`` token holds 144 bits: no online guessing reaches it).
    token: str | None = Field(
        default=None,
        min_length=MIN_TOKEN_LENGTH,
        max_length=512,
        description="bearer token, optional",
    )
    allow_insecure: bool = False
    #: Extra host names the ``Host`` header may name (``--allowed-host``), beside the bound
    #: address and the loopback names (see :func:`dashboard_api.security.trusted_hosts`).
    allowed_hosts: tuple[str, ...] = ()
    #: Whether the API serves HTTPS: HSTS on every answer, the login cookie ``Secure``.
    tls: bool = False
    #: Largest request body (bytes); larger ones get 413 before they are read.
    max_body_bytes: int = Field(default=64 * 1024, ge=1024, le=16 * 1024 * 1024)
    #: Login attempts per client address per minute (429 past it).
    login_attempts_per_minute: int = Field(default=10, ge=1, le=10_000)

    #: Seconds to wait for monitors' replies to one query.
    query_timeout_s: float = Field(default=2.0, gt=0, le=60)
    #: Largest page of ``/trend`` (points); the default page is ``default_page``.
    max_page: int = Field(default=HARD_MAX_PAGE, ge=1, le=HARD_MAX_PAGE)
    default_page: int = Field(default=1000, ge=1)
    #: Points asked of a monitor per query when the API reads a whole series.
    monitor_page: int = Field(default=5000, ge=1)
    #: Most points read for one monotonicity evaluation (the latest ones win).
    max_series: int = Field(default=50_000, ge=10)
    #: Longest time range of one trend query (days) when both ends are given.
    max_range_days: float = Field(default=3660.0, gt=0)
    #: Seconds to wait for the monitors' answers to a health reset (504 without one).
    reset_timeout_s: float = Field(default=5.0, gt=0, le=60)
    #: ISO 10816-3 machine group and foundation for the velocity zone.
    iso_group: Literal[1, 2] = 2
    iso_foundation: Literal["rigid", "flexible"] = "rigid"
    #: Open Server-Sent Event streams at most; events queued per stream at most.
    max_streams: int = Field(default=32, ge=1)
    stream_queue: int = Field(default=1000, ge=1)
    heartbeat_s: float = Field(default=15.0, gt=0)
    #: Status messages older than this (s) mark a monitor as stale.
    status_stale_s: float = Field(default=30.0, gt=0)
    #: Longest time (s) a bearing's trend/health answer is served again while no new record
    #: of the bearing arrives (see :mod:`dashboard_api.cache`); 0 turns the cache off.
    cache_s: float = Field(default=2.0, ge=0, le=3600)
    #: Historian the trend routes read (``sqlite:///PATH`` or ``postgresql://...``,
    #: ``docs/historian.md``); None: trends come from the monitors' memory.
    historian_url: str | None = Field(default=None, min_length=1, max_length=2000)

    @model_validator(mode="after")
    def _pages(self) -> Settings:
        if self.default_page > self.max_page:
            raise ValueError("default_page must not exceed max_page")
        return self


def is_loopback(host: str) -> bool:
    """Whether ``host`` binds to loopback only (``localhost``, 127.0.0.0/8, ``::1``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def check_bind(settings: Settings) -> None:
    """Refuse a non-loopback bind without a token unless explicitly allowed.

    Raises
    ------
    InsecureBindError
        If ``settings.host`` is not loopback, no token is set and ``allow_insecure`` is false.
    """
    if not is_loopback(settings.host) and settings.token is None and not settings.allow_insecure:
        raise InsecureBindError(settings.host)


def build_settings(**overrides: object) -> Settings:
    """Build validated settings from keyword overrides (CLI flags, tests).

    Raises
    ------
    pydantic.ValidationError
        If an override breaks a rule (e.g. a token shorter than 24 characters).
    """
    return Settings.model_validate(overrides)
