"""The alarms side of the notifier's database (:class:`AlarmJournal`, a mixin of
:class:`~service.notify.store.Store`, which holds the connection): the alarm list and its
filters, an alarm's journal and its lines, and the operators' commands (acknowledge, shelve)."""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any

from schemas.alarms import CONFLICT, UNKNOWN_ALARM, Alarm, JournalEntry, severity_rank

#: The columns of ``alarms`` that are the fields of :class:`schemas.alarms.Alarm`.
ALARM_FIELDS: tuple[str, ...] = tuple(f for f in Alarm.model_fields)
#: Alarm list filters' states: the three states, ``open`` (active or acknowledged), ``all``.
STATE_FILTERS: tuple[str, ...] = ("active", "acknowledged", "cleared", "open", "all")
#: Most alarms one list answer holds.
MAX_LIST = 1000


class CommandError(ValueError):
    """An acknowledgement or shelving that cannot be applied; ``str(exc)`` begins with
    :data:`schemas.alarms.UNKNOWN_ALARM` or :data:`schemas.alarms.CONFLICT`."""


def alarm_of(row: sqlite3.Row) -> Alarm:
    """The alarm of a row of the ``alarms`` table."""
    return Alarm.model_validate({k: row[k] for k in ALARM_FIELDS})


class AlarmJournal:
    """The alarm list, the journal and the operators' commands; the connection, its lock and
    its transactions (``_tx``: ``BEGIN IMMEDIATE`` ... ``COMMIT``) come from
    :class:`~service.notify.store.Store`."""

    _db: sqlite3.Connection
    _lock: threading.Lock
    _tx: Callable[[], AbstractContextManager[sqlite3.Connection]]

    @staticmethod
    def _journal(
        db: sqlite3.Connection,
        alarm_id: str,
        now_ns: int,
        action: str,
        by: str,
        comment: str,
        change_id: str | None,
    ) -> JournalEntry:
        db.execute(
            "INSERT INTO journal (alarm_id, time_ns, action, by, comment, change_id) "
            "VALUES (?, ?, ?, ?, ?, ?)",
            (alarm_id, now_ns, action, by, comment, change_id),
        )
        return JournalEntry.model_validate(
            {
                "alarm_id": alarm_id,
                "time_ns": now_ns,
                "action": action,
                "by": by,
                "comment": comment,
                "change_id": change_id,
            }
        )

    def alarms(
        self,
        *,
        state: str = "all",
        machine: str | None = None,
        subject: str | None = None,
        kind: str | None = None,
        min_severity: str | None = None,
        since_ns: int | None = None,
        until_ns: int | None = None,
        limit: int = 100,
        offset: int = 0,
        alarm_id: str | None = None,
    ) -> tuple[list[Alarm], int]:
        """Alarms matching the filters, newest raised first, and how many match in all."""
        where: list[str] = ["1 = 1"]
        args: list[Any] = []
        if state == "open":
            where.append("state != 'cleared'")
        elif state != "all":
            where.append("state = ?")
            args.append(state)
        for col, val in (("machine", machine), ("subject", subject), ("kind", kind)):
            if val is not None:
                where.append(f"{col} = ?")
                args.append(val)
        if alarm_id is not None:
            where.append("id = ?")
            args.append(alarm_id)
        if min_severity is not None:
            from schemas.alarms import SEVERITIES

            allowed = SEVERITIES[severity_rank(min_severity) :]
            where.append(f"severity IN ({', '.join('?' * len(allowed))})")
            args.extend(allowed)
        if since_ns is not None:
            where.append("raised_ns >= ?")
            args.append(since_ns)
        if until_ns is not None:
            where.append("raised_ns < ?")
            args.append(until_ns)
        cond = " AND ".join(where)
        with self._lock:
            total = self._db.execute(f"SELECT COUNT(*) FROM alarms WHERE {cond}", args).fetchone()
            rows = self._db.execute(
                f"SELECT * FROM alarms WHERE {cond} ORDER BY raised_ns DESC, id LIMIT ? OFFSET ?",
                (*args, min(int(limit), MAX_LIST), int(offset)),
            ).fetchall()
        return [alarm_of(r) for r in rows], int(total[0])

    def journal(self, alarm_id: str) -> list[JournalEntry]:
        """An alarm's journal, oldest first."""
        with self._lock:
            rows = self._db.execute(
                "SELECT * FROM journal WHERE alarm_id = ? ORDER BY seq", (alarm_id,)
            ).fetchall()
        return [
            JournalEntry.model_validate({k: r[k] for k in JournalEntry.model_fields}) for r in rows
        ]

    def acknowledge(
        self, alarm_id: str, by: str, comment: str, now_ns: int
    ) -> tuple[Alarm, JournalEntry]:
        """Acknowledge an active alarm (it is not re-notified afterwards).

        Raises
        ------
        CommandError
            Unknown alarm, or one that is cleared or already acknowledged.
        """
        with self._tx() as db:
            row = self._open_row(db, alarm_id)
            if row["state"] == "acknowledged":
                raise CommandError(
                    f"{CONFLICT}: alarm {alarm_id} is already acknowledged by "
                    f"{row['acknowledged_by']!r}"
                )
            db.execute(
                "UPDATE alarms SET state = 'acknowledged', acknowledged_by = ?, "
                "acknowledged_ns = ?, acknowledge_comment = ?, updated_ns = ? WHERE id = ?",
                (by, now_ns, comment, now_ns, alarm_id),
            )
            entry = self._journal(db, alarm_id, now_ns, "acknowledged", by, comment, None)
            return alarm_of(self._row(db, alarm_id)), entry

    def shelve(
        self, alarm_id: str, by: str, comment: str, until_ns: int, now_ns: int
    ) -> tuple[Alarm, JournalEntry]:
        """Shelve an open alarm until ``until_ns``: nothing of it is sent before then.

        Raises
        ------
        CommandError
            Unknown or cleared alarm, or ``until_ns`` not in the future.
        """
        if until_ns <= now_ns:
            raise CommandError(f"{CONFLICT}: shelving until a time that has passed")
        with self._tx() as db:
            self._open_row(db, alarm_id)
            db.execute(
                "UPDATE alarms SET shelved_until_ns = ?, shelved_by = ?, shelve_comment = ?, "
                "updated_ns = ? WHERE id = ?",
                (until_ns, by, comment, now_ns, alarm_id),
            )
            entry = self._journal(db, alarm_id, now_ns, "shelved", by, comment, None)
            return alarm_of(self._row(db, alarm_id)), entry

    @staticmethod
    def _row(db: sqlite3.Connection, alarm_id: str) -> sqlite3.Row:
        row = db.execute("SELECT * FROM alarms WHERE id = ?", (alarm_id,)).fetchone()
        if row is None:
            raise CommandError(f"{UNKNOWN_ALARM} {alarm_id}")
        return row

    def _open_row(self, db: sqlite3.Connection, alarm_id: str) -> sqlite3.Row:
        row = self._row(db, alarm_id)
        if row["state"] == "cleared":
            raise CommandError(f"{CONFLICT}: alarm {alarm_id} is cleared")
        return row
