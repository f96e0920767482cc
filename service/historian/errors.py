"""The historian's exceptions: one base, subclasses that say what was wrong."""

from __future__ import annotations


class HistorianError(Exception):
    """Base of every error the historian raises."""


class HistorianConfigError(HistorianError, ValueError):
    """A historian URL or option breaks a rule; the message names the field and the rule."""

    def __init__(self, field: str, rule: str, value: object = None) -> None:
        self.field = field
        self.rule = rule
        shown = "" if value is None else f" (got {str(value)[:80]!r})"
        super().__init__(f"historian {field}: {rule}{shown}")


class HistorianUnavailable(HistorianError):
    """The database cannot be reached or written (server down, disk full, locked too long).

    Raised by :meth:`~service.historian.sql.SqlHistorian.write` and the queries; the batch of
    a failed write is not stored (the transaction is rolled back), so writing it again is
    safe (a record written twice is stored once).
    """
