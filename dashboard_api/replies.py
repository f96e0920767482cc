"""What monitors and notifiers answer, read: the errors of an answer and the choice of the
best reply when several monitors answer one query (no transport here: the replies come from
:class:`dashboard_api.zenoh_client.MonitorClient` as ``(key, payload, error)``)."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from typing import TypeVar

from pydantic import BaseModel, ValidationError

from schemas.evidence import NO_EVIDENCE, EvidenceRecord, EvidenceSummary
from schemas.records import TrendReply

__all__ = [
    "MonitorReplyError",
    "NoEvidence",
    "ResetRefused",
    "best_evidence",
    "best_trend",
    "parse_replies",
    "parse_trend_reply",
    "trend_params",
]

#: A reply model (:func:`parse_replies`).
R = TypeVar("R", bound=BaseModel)


class MonitorReplyError(Exception):
    """A monitor answered a query with an error (its message is kept)."""


class NoEvidence(MonitorReplyError):
    """The monitors that answered hold no evidence snapshot for the query (their error replies
    begin with :data:`schemas.evidence.NO_EVIDENCE`)."""


class ResetRefused(MonitorReplyError):
    """Every monitor that answered a health reset refused it: none accepts resets
    (started without ``--allow-reset``; their error replies begin with
    :data:`schemas.records.RESET_REFUSED`)."""


def parse_trend_reply(payload: bytes) -> TrendReply:
    """A :class:`TrendReply` from JSON; ``null`` values (a non-finite value sent as JSON by
    pydantic) become NaN, and ``NaN``/``Infinity`` literals are accepted.

    Raises
    ------
    ValueError
        If the payload is not JSON or not a trend reply.
    """
    try:  # the usual reply: finite values, parsed and validated in one pass
        return TrendReply.model_validate_json(payload)
    except ValidationError:
        pass
    data = json.loads(payload)
    if isinstance(data, dict) and isinstance(data.get("points"), list):
        for p in data["points"]:
            if isinstance(p, dict) and p.get("value", 0) is None:
                p["value"] = float("nan")
    return TrendReply.model_validate(data)


def parse_replies(
    replies: Iterable[tuple[str, bytes | None, str | None]],
    model: type[R],
    what: str,
    parse: Callable[[bytes], R] | None = None,
) -> tuple[list[R], list[str]]:
    """The valid answers of ``replies`` as ``model``, and the error messages: an error reply's
    own, ``empty reply``, or ``malformed <what> on <key>``.

    ``parse`` reads one payload (default ``model.model_validate_json``); a ``ValueError``
    (pydantic's ``ValidationError`` included) makes the reply malformed."""
    read = model.model_validate_json if parse is None else parse
    out: list[R] = []
    errors: list[str] = []
    for key, payload, err in replies:
        if err is not None or payload is None:
            errors.append(err or "empty reply")
            continue
        try:
            out.append(read(payload))
        except (ValidationError, ValueError):
            errors.append(f"malformed {what} on {key}")
    return out, errors


def best_evidence(
    replies: list[tuple[str, bytes | None, str | None]],
    model: type[EvidenceRecord] | type[EvidenceSummary],
) -> EvidenceRecord | EvidenceSummary | None:
    """The answer of the newest window; None without replies.

    Raises
    ------
    NoEvidence, MonitorReplyError
        If every answer was an error (all of them "no evidence": NoEvidence).
    """
    answers, errors = parse_replies(replies, model, "evidence reply")
    best: EvidenceRecord | EvidenceSummary | None = max(
        answers, key=lambda r: r.window_start_ns, default=None
    )
    if best is None and errors:
        if all(e.startswith(NO_EVIDENCE) for e in errors):
            raise NoEvidence("; ".join(errors))
        raise MonitorReplyError("; ".join(errors))
    return best


def trend_params(
    indicator: str,
    start_ns: int | None = None,
    end_ns: int | None = None,
    limit: int | None = None,
    offset: int = 0,
    sensor: str | None = None,
) -> dict[str, object]:
    """The parameters of a trend query (``clearmon/<machine>/<bearing>/trend``)."""
    params: dict[str, object] = {"indicator": indicator, "offset": int(offset)}
    if sensor is not None:
        params["sensor"] = sensor
    if start_ns is not None:
        params["start_ns"] = int(start_ns)
    if end_ns is not None:
        params["end_ns"] = int(end_ns)
    if limit is not None:
        params["limit"] = int(limit)
    return params


def best_trend(replies: list[tuple[str, bytes | None, str | None]]) -> TrendReply | None:
    """The reply with the most points in the range (the first of equals); None without replies.

    Raises
    ------
    MonitorReplyError
        If every answer was an error.
    """
    answers, errors = parse_replies(replies, TrendReply, "trend reply", parse_trend_reply)
    best = max(answers, key=lambda r: r.total, default=None)
    if best is None and errors:
        raise MonitorReplyError("; ".join(errors))
    return best
