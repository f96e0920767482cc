"""The exception tree of ``dashboard_api``; each maps to one HTTP status in :mod:`app`."""

from __future__ import annotations


class ApiError(Exception):
    """Base class: ``status`` is the HTTP status, ``str(exc)`` the stable message."""

    status: int = 400


class Forbidden(ApiError):
    """A command the monitors refuse to carry out (403): a health reset to monitors that do
    not accept resets."""

    status = 403


class NotFound(ApiError):
    """An unknown machine, bearing, indicator or file (404)."""

    status = 404


class BadParameter(ApiError):
    """A parameter that parses but breaks a rule (422), e.g. ``end`` before ``start``."""

    status = 422


class Unavailable(ApiError):
    """No monitor answered, or a needed component is missing (503)."""

    status = 503


class NoAnswer(ApiError):
    """No monitor answered a command (a health reset) within its timeout (504)."""

    status = 504


class InsecureBindError(ApiError):
    """Binding a non-loopback address without a token, without ``--allow-insecure``."""

    status = 500

    def __init__(self, host: str):
        super().__init__(
            f"refusing to bind {host!r} without --token: anyone on the network could read "
            "the monitors; give a token or pass --allow-insecure"
        )
