"""Delivery channels: signed JSON webhooks (httpx) and every service Apprise supports.

A webhook delivery is ``POST url`` with the change as JSON (:func:`payload`) and the headers

==================================  ==========================================================
``X-Clearmon-Event-Id``             the change id: the same for every attempt and every repeat,
                                    so that a receiver can drop what it already has
``X-Clearmon-Timestamp``            the send time, integer seconds since the epoch
``X-Clearmon-Signature``            ``v1=`` + hex HMAC-SHA256 over ``timestamp + "." + body``
                                    (the raw bytes), keyed by the channel's secret
==================================  ==========================================================

A receiver recomputes the signature over the raw body and compares in constant time, and
refuses timestamps far from its clock (replays). A 2xx answer is a delivery; anything else,
a timeout or a connection error is a failed attempt (retried with backoff by the notifier).

Apprise channels get a title and a text body (:func:`message`) with the same id in it.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import time
from datetime import UTC, datetime
from typing import Any, Protocol

import httpx

from schemas.alarms import Change
from schemas.health import CONFIRMED, STATE_LABELS, STATE_MEANINGS

log = logging.getLogger(__name__)

EVENT_ID_HEADER = "X-Clearmon-Event-Id"
TIMESTAMP_HEADER = "X-Clearmon-Timestamp"
SIGNATURE_HEADER = "X-Clearmon-Signature"
SIGNATURE_VERSION = "v1"


class DeliveryError(Exception):
    """A failed attempt (``str(exc)`` says why: status, timeout, connection error)."""


class Channel(Protocol):
    """Something a change can be delivered to."""

    name: str

    def send(self, change: Change) -> None:
        """Deliver one change; raise :class:`DeliveryError` on failure."""

    def close(self) -> None:
        """Release connections."""


def signature(secret: bytes, timestamp: str, body: bytes) -> str:
    """The ``X-Clearmon-Signature`` value of a body sent at ``timestamp``.

    Examples
    --------
    >>> signature(b"0123456789abcdef", "1714521600", b"{}")[:11]
    'v1=3cc7c5e3'
    """
    mac = hmac.new(secret, timestamp.encode() + b"." + body, hashlib.sha256)
    return f"{SIGNATURE_VERSION}={mac.hexdigest()}"


def _iso(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat().replace("+00:00", "Z")


def links(change: Change) -> dict[str, str]:
    """API paths of what a change is about (the bearing's health and evidence, the alarm)."""
    out: dict[str, str] = {}
    if change.subject_kind == "bearing":
        base = f"/api/machines/{change.machine}/bearings/{change.subject}"
        out["health"] = f"{base}/health"
        out["evidence"] = f"{base}/evidence"
    if change.alarm_id is not None:
        out["alarm"] = f"/api/alarms/{change.alarm_id}"
    return out


def payload(change: Change) -> dict[str, Any]:
    """The JSON of a webhook delivery: the change, its times in ISO 8601, and links; a health
    change also says whether its state is confirmed (``confirmed``: false for watch, the early
    warning, true for alarm, null for ok) and what it means in plain words (``meaning``)."""
    data = change.model_dump(mode="json")
    data["type"] = "clearmon.reminder" if change.renotify else "clearmon.change"
    data["time"] = _iso(change.basis_ns)
    data["detected"] = _iso(change.detected_ns)
    if change.subject_kind == "bearing":
        data["bearing"] = change.subject
    if change.kind == "health":
        data["confirmed"] = CONFIRMED.get(change.state)
        data["meaning"] = STATE_MEANINGS.get(change.state, "")
    data["links"] = links(change)
    return data


def message(change: Change) -> tuple[str, str]:
    """Title and body of a notification (Apprise channels).

    A health change to watch or alarm says which it is, in its title (``early warning`` or
    ``confirmed``) and in its body (:data:`schemas.health.STATE_MEANINGS`).
    """
    what = {
        "health": "bearing",
        "sensor": "sensor",
        "monitor": "monitor",
        "storage": "storage of monitor",
    }[change.kind]
    head = "reminder: " if change.renotify else ""
    health = change.kind == "health" and change.state in STATE_LABELS
    title = (
        f"[clearmon {change.severity}] {head}{change.machine}/{change.subject}: "
        f"{what} {change.previous or 'new'} -> {change.state}"
        + (f" ({STATE_LABELS[change.state]})" if health else "")
    )
    lines = [
        f"{what} {change.subject} of machine {change.machine} is {change.state}"
        + (f" (was {change.previous})" if change.previous else ""),
    ]
    if health:
        lines.append(f"{change.state}: {STATE_MEANINGS[change.state]}")
    lines.append(f"at {_iso(change.basis_ns)}")
    if change.health_index is not None:
        lines.append(f"health index {change.health_index:.2f}")
    if change.rul_s is not None:
        band = ""
        if change.rul_low_s is not None and change.rul_high_s is not None:
            band = f" (10-90 %: {change.rul_low_s / 3600:.1f}-{change.rul_high_s / 3600:.1f} h)"
        lines.append(f"remaining useful life {change.rul_s / 3600:.1f} h{band}")
    if change.detail:
        lines.append(change.detail)
    lines.extend(f"{k}: {v}" for k, v in links(change).items())
    lines.append(f"event id {change.id}")
    return title, "\n".join(lines)


class WebhookChannel:
    """Signed JSON POSTs to one URL.

    Parameters
    ----------
    name, url : str
    secret : bytes
        The HMAC key.
    timeout_s : float
        Per attempt (connect, write and read), s.
    """

    def __init__(self, name: str, url: str, secret: bytes, timeout_s: float = 5.0):
        self.name = name
        self.url = url
        self._secret = secret
        self._client = httpx.Client(timeout=timeout_s, follow_redirects=False)

    def send(self, change: Change) -> None:
        """POST the change; a non-2xx answer, a timeout or a transport error raises."""
        body = json.dumps(payload(change), separators=(",", ":")).encode()
        ts = str(int(time.time()))
        headers = {
            "Content-Type": "application/json",
            EVENT_ID_HEADER: change.id,
            TIMESTAMP_HEADER: ts,
            SIGNATURE_HEADER: signature(self._secret, ts, body),
        }
        try:
            resp = self._client.post(self.url, content=body, headers=headers)
        except httpx.HTTPError as exc:
            raise DeliveryError(f"{type(exc).__name__}: {exc}") from None
        if not 200 <= resp.status_code < 300:
            raise DeliveryError(f"HTTP {resp.status_code}: {resp.text[:200]}")

    def close(self) -> None:
        """Close the connection pool."""
        self._client.close()


class AppriseChannel:
    """One Apprise object holding a channel's URLs (e-mail, Slack, Teams, ntfy, ...).

    A delivery succeeds when every URL of the channel accepted it.
    """

    def __init__(self, name: str, urls: list[str]):
        import apprise

        self.name = name
        self._apprise = apprise.Apprise()
        for url in urls:
            if not self._apprise.add(url):
                raise ValueError(f"channel {name}: URL not understood by Apprise")
        self._types = apprise.NotifyType

    def send(self, change: Change) -> None:
        """Notify every URL; raise if any refused."""
        title, body = message(change)
        kind = {
            "critical": self._types.FAILURE,
            "warning": self._types.WARNING,
        }.get(change.severity, self._types.SUCCESS if change.normal else self._types.INFO)
        if not bool(self._apprise.notify(title=title, body=body, notify_type=kind)):
            raise DeliveryError("apprise: at least one service refused the notification")

    def close(self) -> None:
        """Nothing to release."""
