"""Never lost across restarts: ``clearmon notify`` as a real process, killed with SIGKILL.

- Killed between the change and its delivery (the receiver is down, so the delivery waits in
  the outbox): the restarted notifier delivers the change, once.
- Killed between the send and its record (the receiver has the request and holds its
  answer): the restarted notifier sends it again, with the same event id and body.
"""

from __future__ import annotations

import signal
import sqlite3
import subprocess
import threading
import time
from pathlib import Path

from _notify_rig import HOP_NS, T0_NS, Publisher, WebhookReceiver, make_record, write_config
from _util import clearmon, free_port, wait_for

from schemas import keys
from schemas.alarms import change_id


def _start(cfg: Path, pub: Publisher, log: Path) -> subprocess.Popen:
    proc = clearmon("notify", "--config", str(cfg), "--connect", pub.endpoint, output=log)

    def up() -> bool:
        return bool(list(pub.session.liveliness().get(keys.notify_alive("notify-t"), timeout=1)))

    assert wait_for(up, 20), log.read_text()
    time.sleep(0.3)
    return proc


def _outbox(db: Path) -> list[tuple[str, str, int]]:
    with sqlite3.connect(db) as con:
        return con.execute("SELECT change_id, status, attempts FROM outbox").fetchall()


def _kill(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(10) == -signal.SIGKILL


def test_killed_before_delivery_delivers_after_restart(tmp_path: Path):
    port = free_port()
    rx = WebhookReceiver(port=port)  # not started yet: connections are refused
    cfg = write_config(tmp_path, rx.url, backoff_s=0.1, max_attempts=1000)
    db = tmp_path / "notify.sqlite"
    eid = change_id("rig", "B1", "health", T0_NS + 3 * HOP_NS, "alarm")
    with Publisher("rig") as pub:
        proc = _start(cfg, pub, tmp_path / "n1.log")
        try:
            pub.put(make_record("rig", "B1", 2, "ok"))
            pub.put(make_record("rig", "B1", 3, "alarm", hi=7.0))
            assert wait_for(lambda: db.exists() and any(r[2] >= 1 for r in _outbox(db)), 10)
        finally:
            _kill(proc)
        ((cid, status, _attempts),) = _outbox(db)
        assert (cid, status) == (eid, "pending")
        with rx:
            proc = _start(cfg, pub, tmp_path / "n2.log")
            try:
                assert wait_for(lambda: rx.received, 10), (tmp_path / "n2.log").read_text()
                assert wait_for(lambda: _outbox(db)[0][1] == "delivered", 5)
                time.sleep(0.3)
                assert rx.ids() == [eid]
                assert rx.received[0].body["health_index"] == 7.0
            finally:
                proc.terminate()
                assert proc.wait(15) == 0


def test_killed_between_send_and_record_repeats_with_the_same_id(tmp_path: Path):
    hold = threading.Event()
    with WebhookReceiver(hold=hold) as rx, Publisher("rig") as pub:
        cfg = write_config(tmp_path, rx.url, backoff_s=0.1)
        db = tmp_path / "notify.sqlite"
        proc = _start(cfg, pub, tmp_path / "n1.log")
        try:
            pub.put(make_record("rig", "B2", 5, "watch", hi=3.0))
            assert rx.arrived.wait(10), (tmp_path / "n1.log").read_text()
        finally:
            _kill(proc)  # the receiver has the request; the notifier never heard the answer
        hold.set()
        assert [r[1] for r in _outbox(db)] == ["pending"]
        proc = _start(cfg, pub, tmp_path / "n2.log")
        try:
            assert wait_for(lambda: len(rx.received) == 2, 10)
            assert wait_for(lambda: _outbox(db)[0][1] == "delivered", 5)
        finally:
            proc.terminate()
            assert proc.wait(15) == 0
        first, second = rx.received
        assert (
            first.event_id
            == second.event_id
            == change_id("rig", "B2", "health", T0_NS + 5 * HOP_NS, "watch")
        )
        assert first.body == second.body
