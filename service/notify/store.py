"""The notifier's database (SQLite): subject states, changes, the outbox, alarms, the journal.

The transactional outbox: a change, the subject state it leads to, its alarm's update, its
journal line and one outbox row per channel are written in **one transaction**
(:meth:`Store.apply`); deliveries are then made from the outbox and marked (:meth:`Store.due`,
:meth:`Store.mark_delivered`, :meth:`Store.mark_failed`). A change id is the table's primary
key, so a change seen twice (two monitors, a restarted notifier) is written, and delivered,
once. A kill (SIGKILL) loses no committed row: the database is in WAL mode with
``synchronous=FULL`` (a commit is on disk before it returns).

Tables
------
``subjects(machine, kind, subject, state, basis_ns)``: what the detector compares against.
``changes(id, alarm_id, ..., body)``: every change and reminder, ``body`` its JSON.
``outbox(change_id, channel, status, attempts, next_ns, last_error, delivered_ns)``: ``status``
is ``pending``, ``delivered`` or ``dead`` (the dead letter: attempts exhausted).
``alarms(...)``: one row per alarm (:class:`schemas.alarms.Alarm`); at most one open per subject.
``journal(seq, alarm_id, time_ns, action, by, comment, change_id)``.

The alarm list, the journal and the operators' commands (acknowledge, shelve) are
:class:`~service.notify.alarm_store.AlarmJournal`, which :class:`Store` derives from.
"""

from __future__ import annotations

import logging
import sqlite3
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from schemas.alarms import Change, renotify_id, severity_rank
from service.notify.alarm_store import (
    ALARM_FIELDS,
    MAX_LIST,
    STATE_FILTERS,
    AlarmJournal,
    CommandError,
)
from service.notify.detect import SubjectKey, SubjectState

__all__ = [
    "ALARM_FIELDS",
    "MAX_LIST",
    "SCHEMA",
    "STATE_FILTERS",
    "CommandError",
    "Delivery",
    "Router",
    "Store",
]

log = logging.getLogger(__name__)

SCHEMA = """
CREATE TABLE IF NOT EXISTS subjects (
    machine TEXT NOT NULL, kind TEXT NOT NULL, subject TEXT NOT NULL,
    state TEXT NOT NULL, basis_ns INTEGER NOT NULL,
    PRIMARY KEY (machine, kind, subject)
);
CREATE TABLE IF NOT EXISTS changes (
    id TEXT PRIMARY KEY, alarm_id TEXT, machine TEXT NOT NULL, kind TEXT NOT NULL,
    subject TEXT NOT NULL, state TEXT NOT NULL, severity TEXT NOT NULL,
    basis_ns INTEGER NOT NULL, detected_ns INTEGER NOT NULL, body TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS outbox (
    change_id TEXT NOT NULL REFERENCES changes(id), channel TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('pending', 'delivered', 'dead')),
    attempts INTEGER NOT NULL DEFAULT 0, next_ns INTEGER NOT NULL,
    last_error TEXT, delivered_ns INTEGER,
    UNIQUE (change_id, channel)
);
CREATE INDEX IF NOT EXISTS outbox_due ON outbox (status, next_ns);
CREATE TABLE IF NOT EXISTS alarms (
    id TEXT PRIMARY KEY, machine TEXT NOT NULL, kind TEXT NOT NULL, subject TEXT NOT NULL,
    subject_kind TEXT NOT NULL, severity TEXT NOT NULL, condition TEXT NOT NULL,
    state TEXT NOT NULL CHECK (state IN ('active', 'acknowledged', 'cleared')),
    raised_ns INTEGER NOT NULL, updated_ns INTEGER NOT NULL, cleared_ns INTEGER,
    acknowledged_by TEXT, acknowledged_ns INTEGER, acknowledge_comment TEXT,
    shelved_until_ns INTEGER, shelved_by TEXT, shelve_comment TEXT,
    health_index REAL, rul_s REAL, rul_low_s REAL, rul_high_s REAL,
    basis_ns INTEGER NOT NULL, detail TEXT NOT NULL DEFAULT '',
    notifications INTEGER NOT NULL DEFAULT 0, reminders INTEGER NOT NULL DEFAULT 0,
    last_notified_ns INTEGER NOT NULL
);
CREATE UNIQUE INDEX IF NOT EXISTS one_open_alarm ON alarms (machine, kind, subject)
    WHERE state != 'cleared';
CREATE INDEX IF NOT EXISTS alarms_raised ON alarms (raised_ns);
CREATE TABLE IF NOT EXISTS journal (
    seq INTEGER PRIMARY KEY AUTOINCREMENT, alarm_id TEXT NOT NULL, time_ns INTEGER NOT NULL,
    action TEXT NOT NULL, by TEXT NOT NULL, comment TEXT NOT NULL DEFAULT '', change_id TEXT
);
CREATE INDEX IF NOT EXISTS journal_alarm ON journal (alarm_id, seq);
"""

#: Which channels a change goes to: ``route(change) -> channel names``.
Router = Callable[[Change], Sequence[str]]


@dataclass(frozen=True)
class Delivery:
    """One outbox row due for delivery, with its change."""

    change: Change
    channel: str
    attempts: int


class Store(AlarmJournal):
    """The notifier's SQLite database; every method is one transaction, safe across threads.

    Parameters
    ----------
    path : str or Path
        The database file (created with its tables if absent); ``:memory:`` for tests.
    """

    def __init__(self, path: str | Path):
        self.path = str(path)
        if self.path != ":memory:":
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        self._db.row_factory = sqlite3.Row
        self._lock = threading.Lock()
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.execute("PRAGMA busy_timeout=5000")
        self._db.executescript(SCHEMA)

    def close(self) -> None:
        """Close the database."""
        with self._lock:
            self._db.close()

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    # ---- subjects ------------------------------------------------------------------------
    def subject_states(self) -> dict[SubjectKey, SubjectState]:
        """Every subject's persisted state (a restarted notifier's detector starts from it)."""
        with self._lock:
            rows = self._db.execute("SELECT * FROM subjects").fetchall()
        return {
            (r["machine"], r["kind"], r["subject"]): SubjectState(r["state"], r["basis_ns"])
            for r in rows
        }

    # ---- the transactional outbox --------------------------------------------------------
    def apply(
        self,
        changes: Sequence[Change],
        states: dict[SubjectKey, SubjectState],
        route: Router,
        now_ns: int,
    ) -> list[Change]:
        """Write changes, their subjects' states, alarms, journal and outbox rows at once.

        Parameters
        ----------
        changes : sequence of Change
            As detected (``alarm_id`` is set here).
        states : dict
            Subject states to persist with them.
        route : callable
            The channels of a change (the configuration's rules).
        now_ns : int
            The time of the writing (ns since the epoch).

        Returns
        -------
        list of Change
            The changes that were new (a change id already present is skipped), with their
            alarm ids, in order.
        """
        written: list[Change] = []
        with self._tx() as db:
            db.executemany(
                "INSERT INTO subjects VALUES (?, ?, ?, ?, ?) ON CONFLICT DO UPDATE SET "
                "state = excluded.state, basis_ns = excluded.basis_ns",
                [(*k, s.state, int(s.basis_ns)) for k, s in states.items()],
            )
            for ch in changes:
                if db.execute("SELECT 1 FROM changes WHERE id = ?", (ch.id,)).fetchone():
                    continue
                written.append(self._write_change(db, ch, route, now_ns))
        return written

    def _write_change(
        self, db: sqlite3.Connection, ch: Change, route: Router, now_ns: int
    ) -> Change:
        row = db.execute(
            "SELECT * FROM alarms WHERE machine = ? AND kind = ? AND subject = ? "
            "AND state != 'cleared'",
            (ch.machine, ch.kind, ch.subject),
        ).fetchone()
        alarm_id: str | None = row["id"] if row is not None else None
        if not ch.normal and row is None:
            alarm_id = ch.id
            db.execute(
                "INSERT INTO alarms (id, machine, kind, subject, subject_kind, severity, "
                "condition, state, raised_ns, updated_ns, health_index, rul_s, rul_low_s, "
                "rul_high_s, basis_ns, detail, last_notified_ns) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, 'active', ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    ch.id, ch.machine, ch.kind, ch.subject, ch.subject_kind, ch.severity,
                    ch.state, now_ns, now_ns, ch.health_index, ch.rul_s, ch.rul_low_s,
                    ch.rul_high_s, ch.basis_ns, ch.detail, now_ns,
                ),
            )  # fmt: skip
            self._journal(db, ch.id, now_ns, "raised", "notifier", ch.state, ch.id)
        elif not ch.normal and row is not None:
            from service.notify.detect import severity_of

            worse = severity_rank(severity_of(ch.kind, ch.state)) > severity_rank(
                severity_of(ch.kind, row["condition"])
            )
            sets = "condition = ?, updated_ns = ?, detail = ?"
            args: list[Any] = [ch.state, now_ns, ch.detail]
            if worse:  # an escalation asks for a new acknowledgement
                sets += ", state = 'active', severity = ?"
                args.append(
                    ch.severity
                    if severity_rank(ch.severity) > severity_rank(row["severity"])
                    else row["severity"]
                )
            db.execute(f"UPDATE alarms SET {sets} WHERE id = ?", (*args, row["id"]))
            action = "escalated" if worse else "changed"
            self._journal(db, row["id"], now_ns, action, "notifier", ch.state, ch.id)
        elif row is not None:  # back to normal: the alarm closes
            db.execute(
                "UPDATE alarms SET state = 'cleared', condition = ?, cleared_ns = ?, "
                "updated_ns = ? WHERE id = ?",
                (ch.state, now_ns, now_ns, row["id"]),
            )
            self._journal(db, row["id"], now_ns, "cleared", "notifier", ch.state, ch.id)
        ch = ch.model_copy(update={"alarm_id": alarm_id})
        self._insert_change(db, ch)
        shelved = (
            row is not None
            and row["shelved_until_ns"] is not None
            and row["shelved_until_ns"] > now_ns
        )
        channels = [] if shelved else list(route(ch))
        self._enqueue(db, ch, channels, now_ns)
        return ch

    @staticmethod
    def _insert_change(db: sqlite3.Connection, ch: Change) -> None:
        db.execute(
            "INSERT INTO changes VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                ch.id, ch.alarm_id, ch.machine, ch.kind, ch.subject, ch.state, ch.severity,
                ch.basis_ns, ch.detected_ns, ch.model_dump_json(),
            ),
        )  # fmt: skip

    @staticmethod
    def _enqueue(db: sqlite3.Connection, ch: Change, channels: Sequence[str], now_ns: int) -> None:
        db.executemany(
            "INSERT OR IGNORE INTO outbox (change_id, channel, status, next_ns) "
            "VALUES (?, ?, 'pending', ?)",
            [(ch.id, c, now_ns) for c in channels],
        )
        if channels and ch.alarm_id is not None:
            db.execute(
                "UPDATE alarms SET notifications = notifications + 1, last_notified_ns = ? "
                "WHERE id = ?",
                (now_ns, ch.alarm_id),
            )

    def remind(self, now_ns: int, every_ns: int, route: Router) -> list[Change]:
        """Re-notify every active alarm (not acknowledged, not shelved now) last notified at
        least ``every_ns`` ago; each reminder is a change of its own (deterministic id:
        :func:`schemas.alarms.renotify_id`), written like one."""
        if every_ns <= 0:
            return []
        out: list[Change] = []
        with self._tx() as db:
            rows = db.execute(
                "SELECT * FROM alarms WHERE state = 'active' AND last_notified_ns <= ? "
                "AND (shelved_until_ns IS NULL OR shelved_until_ns <= ?)",
                (now_ns - every_ns, now_ns),
            ).fetchall()
            for row in rows:
                n = int(row["reminders"]) + 1
                ch = Change.model_validate(
                    {
                        "id": renotify_id(row["id"], n),
                        "alarm_id": row["id"],
                        "machine": row["machine"],
                        "kind": row["kind"],
                        "subject": row["subject"],
                        "subject_kind": row["subject_kind"],
                        "state": row["condition"],
                        "previous": row["condition"],
                        "severity": row["severity"],
                        "normal": False,
                        "basis_ns": row["basis_ns"],
                        "detected_ns": now_ns,
                        "health_index": row["health_index"],
                        "rul_s": row["rul_s"],
                        "rul_low_s": row["rul_low_s"],
                        "rul_high_s": row["rul_high_s"],
                        "detail": row["detail"],
                        "renotify": n,
                    }
                )
                db.execute(
                    "UPDATE alarms SET reminders = ?, last_notified_ns = ? WHERE id = ?",
                    (n, now_ns, row["id"]),
                )
                if db.execute("SELECT 1 FROM changes WHERE id = ?", (ch.id,)).fetchone():
                    continue
                self._insert_change(db, ch)
                self._enqueue(db, ch, list(route(ch)), now_ns)
                self._journal(db, row["id"], now_ns, "renotified", "notifier", f"#{n}", ch.id)
                out.append(ch)
        return out

    # ---- deliveries ----------------------------------------------------------------------
    def due(
        self, now_ns: int, limit: int = 100, skip: Sequence[tuple[str, str]] = ()
    ) -> list[Delivery]:
        """Pending outbox rows due at ``now_ns`` (oldest first), except those in ``skip``
        (being delivered)."""
        with self._lock:
            rows = self._db.execute(
                "SELECT o.change_id, o.channel, o.attempts, c.body FROM outbox o "
                "JOIN changes c ON c.id = o.change_id WHERE o.status = 'pending' "
                "AND o.next_ns <= ? ORDER BY o.next_ns, o.rowid LIMIT ?",
                (now_ns, limit + len(skip)),
            ).fetchall()
        busy = set(skip)
        out = [
            Delivery(Change.model_validate_json(r["body"]), r["channel"], int(r["attempts"]))
            for r in rows
            if (r["change_id"], r["channel"]) not in busy
        ]
        return out[:limit]

    def next_due_ns(self) -> int | None:
        """When the next pending outbox row is due (ns), None if none is pending."""
        with self._lock:
            row = self._db.execute(
                "SELECT MIN(next_ns) FROM outbox WHERE status = 'pending'"
            ).fetchone()
        return None if row[0] is None else int(row[0])

    def mark_delivered(self, change_id: str, channel: str, now_ns: int) -> None:
        """Record a successful delivery."""
        with self._tx() as db:
            db.execute(
                "UPDATE outbox SET status = 'delivered', attempts = attempts + 1, "
                "delivered_ns = ?, last_error = NULL WHERE change_id = ? AND channel = ?",
                (now_ns, change_id, channel),
            )

    def mark_failed(self, change_id: str, channel: str, error: str, next_ns: int | None) -> None:
        """Record a failed attempt: retry at ``next_ns``, or the dead letter when None."""
        with self._tx() as db:
            db.execute(
                "UPDATE outbox SET attempts = attempts + 1, last_error = ?, "
                "status = CASE WHEN ? IS NULL THEN 'dead' ELSE 'pending' END, "
                "next_ns = COALESCE(?, next_ns) WHERE change_id = ? AND channel = ?",
                (error[:2000], next_ns, next_ns, change_id, channel),
            )

    def outbox_counts(self) -> dict[str, int]:
        """Outbox rows per status."""
        with self._lock:
            rows = self._db.execute("SELECT status, COUNT(*) FROM outbox GROUP BY status")
            return {r[0]: int(r[1]) for r in rows}

    def deliveries(self, change_id: str | None = None) -> list[dict[str, Any]]:
        """Outbox rows (of one change, or all) as dicts."""
        sql = "SELECT * FROM outbox" + (" WHERE change_id = ?" if change_id else "")
        with self._lock:
            rows = self._db.execute(sql + " ORDER BY rowid", (change_id,) if change_id else ())
            return [dict(r) for r in rows]
