"""The notifier: configuration errors, change detection, the transactional outbox, the alarm
lifecycle, signed webhooks with retries and the dead letter, e-mail through Apprise, and the
whole path over real Zenoh peers on loopback.

Receivers are real: an HTTP server that checks the HMAC signature (``_notify_rig``), an SMTP
server (aiosmtpd) on 127.0.0.1.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from _notify_rig import (
    HOP_NS,
    SECRET,
    T0_NS,
    Publisher,
    WebhookReceiver,
    make_record,
    write_config,
)
from _util import free_port, wait_for

from schemas import keys
from schemas.alarms import Change, change_id, renotify_id
from schemas.errors import ConfigError
from schemas.records import MonitorStatus
from service.notify.channels import message, payload
from service.notify.config import load_notify_config, notify_config_from_dict
from service.notify.detect import Detector
from service.notify.notifier import Notifier
from service.notify.store import CommandError, Store
from service.zenoh_io import TransportOptions

ENV = {"HOOK_SECRET": SECRET}


# ---- configuration -----------------------------------------------------------------------
def _cfg(**over: object) -> dict:
    data: dict = {
        "webhooks": {"hook": {"url": "http://127.0.0.1:9/x", "secret_env": "HOOK_SECRET"}},
        "apprise": {
            "mail": "mailto://127.0.0.1:2525?mode=insecure&from=clearmon@plant.example&to=shift@plant.example"
        },
        "rules": [{"machine": "line3-*", "bearing": "B*", "channels": ["hook", "mail"]}],
    }
    data.update(over)
    return data


class TestConfig:
    def test_valid_and_routing(self):
        cfg = notify_config_from_dict(_cfg(), "n.toml", ENV)
        assert cfg.channels() == ["hook", "mail"]
        assert cfg.secret_of("hook", ENV) == SECRET.encode()
        assert cfg.channels_for("line3-press", "B1", "health", "warning") == ["hook", "mail"]
        assert cfg.channels_for("line3-press", "B1", "health", "info") == []  # below warning
        assert cfg.channels_for("line4-press", "B1", "health", "critical") == []
        assert cfg.channels_for("line3-press", "mon-1", "monitor", "critical") == []

    @pytest.mark.parametrize(
        ("over", "field", "rule"),
        [
            ({"colour": 1}, "colour", "Extra inputs are not permitted"),
            ({"stale_s": 0}, "stale_s", "Input should be greater than 0"),
            (
                {"rules": [{"channels": ["nope"]}]},
                "(top level)",
                "rules[0].channels: unknown channels ['nope']",
            ),
            (
                {"webhooks": {"hook": {"url": "ftp://x.y/z", "secret": "x" * 16}}},
                "webhooks.hook.url",
                "must be an http:// or https:// URL",
            ),
            (
                {"webhooks": {"hook": {"url": "http://x.y/z"}}},
                "webhooks.hook",
                "give exactly one of secret and secret_env",
            ),
            (
                {"webhooks": {"hook": {"url": "http://x.y/z", "secret_env": "NOT_SET_HERE"}}},
                "webhooks.hook",
                "secret_env: the environment variable NOT_SET_HERE must hold a secret of at "
                "least 16 characters (it is not set)",
            ),
            ({"apprise": {"mail": "nosuch://x"}}, "apprise", "mail: nosuch:// URL not understood"),
            ({"rules": [{"min_severity": "loud", "channels": ["hook"]}]}, "rules.0.min_severity",
             "Input should be 'info', 'warning' or 'critical'"),
        ],
    )  # fmt: skip
    def test_errors_name_file_field_rule(self, over, field, rule):
        with pytest.raises(ConfigError) as err:
            notify_config_from_dict(_cfg(**over), "plant/notify.toml", ENV)
        assert (field, rule) in [(f, r[: len(rule)]) for f, r in err.value.problems]
        assert str(err.value).startswith(f"plant/notify.toml: {field}: ")

    def test_file_errors(self, tmp_path: Path):
        with pytest.raises(ConfigError, match=r"nope.toml: \(file\): no such file"):
            load_notify_config(tmp_path / "nope.toml")
        bad = tmp_path / "bad.toml"
        bad.write_text("notifier = [")
        with pytest.raises(ConfigError, match=r"bad.toml: \(file\): not valid TOML"):
            load_notify_config(bad)

    def test_database_relative_to_file(self, tmp_path: Path):
        p = write_config(tmp_path, "http://127.0.0.1:9/hook")
        assert load_notify_config(p).database == str(tmp_path / "notify.sqlite")

    @pytest.mark.parametrize("where", ["docs/notify.md", "service/notify/config.py"])
    def test_documented_example_loads(self, where: str):
        import re
        import tomllib

        text = (Path(__file__).resolve().parents[1] / where).read_text()
        block = re.search(r"```toml\n(.*?)```", text, re.S)
        assert block, where
        env = {"CLEARMON_HOOK_SECRET": "x" * 20}
        cfg = notify_config_from_dict(tomllib.loads(block.group(1)), where, env)
        assert cfg.channels() == ["maintenance", "shift-mail", "ops-chat"]
        assert cfg.channels_for("any", "B7", "health", "critical") == ["maintenance", "shift-mail"]

    def test_cli_exit_2_names_file(self, tmp_path: Path):
        from clearmon.cli import main

        p = tmp_path / "n.toml"
        p.write_text('[[rules]]\nchannels = ["x"]\n')
        assert main(["notify", "--config", str(p)]) == 2


# ---- detection ---------------------------------------------------------------------------
class TestDetector:
    def test_health_levels(self):
        det = Detector()
        seq = ["learning", "ok", "ok", "watch", "watch", "alarm", "watch", "ok", "learning"]
        got = []
        for k, state in enumerate(seq):
            for ch in det.on_record(make_record("m", "B1", k, state), T0_NS).changes:
                got.append((k, ch.previous, ch.state, ch.severity, ch.normal))
        assert got == [
            (3, "ok", "watch", "warning", False),
            (5, "watch", "alarm", "critical", False),
            (6, "alarm", "watch", "critical", False),  # the worse of the two
            (7, "watch", "ok", "warning", True),
        ]

    def test_ids_deterministic_and_old_records_ignored(self):
        a, b = Detector(), Detector()
        ra = a.on_record(make_record("m", "B1", 4, "alarm", monitor="mon-1"), 1).changes
        rb = b.on_record(make_record("m", "B1", 4, "alarm", monitor="mon-2"), 2).changes
        assert (
            [c.id for c in ra]
            == [c.id for c in rb]
            == [change_id("m", "B1", "health", T0_NS + 4 * HOP_NS, "alarm")]
        )
        # an older window (another monitor, a replay) changes nothing
        assert a.on_record(make_record("m", "B1", 3, "ok"), 3).changes == []
        # the same window from a second monitor changes nothing either
        assert a.on_record(make_record("m", "B1", 4, "alarm", monitor="mon-2"), 4).changes == []

    def test_records_without_health_ignored(self):
        rec = make_record("m", "B1", 0, "alarm").model_copy(update={"health": None})
        assert Detector().on_record(rec, 0).changes == []

    def test_sensor_fault_and_clear(self):
        det = Detector()
        c1 = det.on_record(make_record("m", "B1", 1, "ok", faults={"acc1": "flatline"}), 0)
        c2 = det.on_record(make_record("m", "B2", 1, "ok", faults={"acc1": "flatline"}), 0)
        c3 = det.on_record(make_record("m", "B1", 2, "ok"), 0)
        assert [(c.kind, c.subject, c.state, c.detail) for c in c1.changes] == [
            ("sensor", "acc1", "flatline", "flatline")
        ]
        assert c2.changes == []  # the other bearing's record of the same window
        assert [(c.subject, c.state, c.normal) for c in c3.changes] == [("acc1", "ok", True)]

    def test_monitor_presence(self):
        det = Detector(stale_s=5.0)
        st = MonitorStatus(monitor="mon-1", machine="m", started_ns=100, updated_ns=200)
        assert det.on_alive("m", "mon-1", True, 0.0, 0).changes == []
        assert det.on_status(st, 0.0, 0).changes == []  # first seen up: no change
        assert det.tick(4.0, 0).changes == []
        stale = det.tick(6.0, 0).changes
        assert [(c.state, c.severity, c.basis_ns) for c in stale] == [("stale", "warning", 200)]
        st2 = st.model_copy(update={"updated_ns": 300})
        up = det.on_status(st2, 7.0, 0).changes
        assert [(c.previous, c.state, c.normal) for c in up] == [("stale", "up", True)]
        gone = det.on_alive("m", "mon-1", False, 8.0, 0).changes
        assert [(c.state, c.severity, c.basis_ns) for c in gone] == [("gone", "critical", 100)]
        # the monitor's last status after its token went: still gone
        assert det.on_status(st2.model_copy(update={"updated_ns": 400}), 8.1, 0).changes == []
        # restarted: token and a fresh status
        assert det.on_alive("m", "mon-1", True, 9.0, 0).changes[0].state == "up"

    def test_storage_error(self):
        det = Detector()
        st = MonitorStatus(monitor="mon-1", machine="m", started_ns=1, updated_ns=2)
        bad = st.model_copy(
            update={"updated_ns": 3, "storage_ok": False, "storage_error": "ENOSPC"}
        )
        assert det.on_status(st, 0, 0).changes == []
        err = det.on_status(bad, 0, 0).changes
        assert [(c.kind, c.state, c.severity, c.detail) for c in err] == [
            ("storage", "error", "critical", "ENOSPC")
        ]
        ok = det.on_status(st.model_copy(update={"updated_ns": 4}), 0, 0).changes
        assert [(c.state, c.normal) for c in ok] == [("ok", True)]


# ---- store: outbox and alarms ------------------------------------------------------------
def _route(ch: Change) -> list[str]:
    return ["hook", "mail"] if ch.severity != "info" else []


class TestMessages:
    """A health change says which raised state it is: watch the early warning, alarm confirmed."""

    def changes(self) -> list[Change]:
        det = Detector()
        out: list[Change] = []
        for k, state in enumerate(["ok", "ok", "watch", "alarm", "ok"]):
            out += det.on_record(make_record("m", "B1", k, state, hi=3.0), T0_NS).changes
        return out

    def test_watch_is_an_early_warning_not_yet_confirmed(self):
        watch = self.changes()[0]
        title, body = message(watch)
        assert title == "[clearmon warning] m/B1: bearing ok -> watch (early warning)"
        assert body.splitlines()[:2] == [
            "bearing B1 of machine m is watch (was ok)",
            "watch: early warning, not yet confirmed (the health index has stayed above the "
            "watch level)",
        ]
        data = payload(watch)
        assert data["confirmed"] is False
        assert data["meaning"].startswith("early warning, not yet confirmed")

    def test_alarm_is_confirmed(self):
        alarm = self.changes()[1]
        title, body = message(alarm)
        assert title == "[clearmon critical] m/B1: bearing watch -> alarm (confirmed)"
        assert body.splitlines()[1] == (
            "alarm: confirmed (the health index has stayed above the alarm level)"
        )
        assert payload(alarm)["confirmed"] is True

    def test_return_to_ok_and_other_kinds_claim_neither(self):
        ok = self.changes()[2]
        title, body = message(ok)
        assert title == "[clearmon critical] m/B1: bearing alarm -> ok"  # the worse of the two
        assert "confirmed" not in body and "early warning" not in body
        assert (payload(ok)["confirmed"], payload(ok)["meaning"]) == (
            None,
            "no departure from the baseline",
        )
        sensor = Detector().on_record(
            make_record("m", "B1", 1, "ok", faults={"acc1": "flatline"}), T0_NS
        )
        assert [ch.kind for ch in sensor.changes] == ["sensor"]
        for ch in sensor.changes:
            assert "confirmed" not in payload(ch)
            assert "confirmed" not in message(ch)[0]


class TestStore:
    def test_change_written_once_with_one_row_per_channel(self):
        store = Store(":memory:")
        det1, det2 = Detector(), Detector()
        d1 = det1.on_record(make_record("m", "B1", 5, "alarm", hi=5.5), 10)
        d2 = det2.on_record(make_record("m", "B1", 5, "alarm", hi=5.5, monitor="mon-2"), 11)
        assert len(store.apply(d1.changes, d1.states, _route, 10)) == 1
        assert store.apply(d2.changes, d2.states, _route, 11) == []  # same id: nothing new
        rows = store.deliveries()
        assert [(r["channel"], r["status"]) for r in rows] == [
            ("hook", "pending"),
            ("mail", "pending"),
        ]
        alarms, total = store.alarms()
        assert total == 1 and alarms[0].id == d1.changes[0].id
        assert (alarms[0].state, alarms[0].severity, alarms[0].health_index) == (
            "active",
            "critical",
            5.5,
        )
        assert alarms[0].rul_s == 36000.0 and alarms[0].notifications == 1
        assert store.subject_states()[("m", "health", "B1")].state == "alarm"

    def test_lifecycle_ack_escalation_clear(self):
        store, det = Store(":memory:"), Detector()

        def feed(k: int, state: str, t: int) -> list[Change]:
            d = det.on_record(make_record("m", "B1", k, state), t)
            return store.apply(d.changes, d.states, _route, t)

        (raised,) = feed(1, "watch", 100)
        alarm, _ = store.acknowledge(raised.id, "j.doe", "looking at it", 200)
        assert (alarm.state, alarm.acknowledged_by, alarm.acknowledge_comment) == (
            "acknowledged",
            "j.doe",
            "looking at it",
        )
        with pytest.raises(CommandError, match=r"^conflict: .* already acknowledged by 'j\.doe'"):
            store.acknowledge(raised.id, "x", "", 250)
        feed(2, "alarm", 300)  # an escalation asks for a new acknowledgement
        (a,) = store.alarms()[0]
        assert (a.state, a.condition, a.severity) == ("active", "alarm", "critical")
        feed(3, "ok", 400)
        (a,) = store.alarms()[0]
        assert (a.state, a.cleared_ns, a.condition) == ("cleared", 400, "ok")
        with pytest.raises(CommandError, match=r"^conflict: .* is cleared"):
            store.acknowledge(raised.id, "x", "", 500)
        with pytest.raises(CommandError, match=r"^unknown alarm"):
            store.shelve("0" * 32, "x", "", 10**19, 500)
        assert [(j.action, j.by) for j in store.journal(raised.id)] == [
            ("raised", "notifier"),
            ("acknowledged", "j.doe"),
            ("escalated", "notifier"),
            ("cleared", "notifier"),
        ]
        # a new departure raises a new alarm
        (again,) = feed(4, "watch", 600)
        assert again.alarm_id == again.id != raised.id
        assert store.alarms(state="open")[1] == 1 and store.alarms(state="cleared")[1] == 1

    def test_reminders_skip_acknowledged_and_shelved(self):
        store, det = Store(":memory:"), Detector()
        ids = []
        for b in ("B1", "B2", "B3"):
            d = det.on_record(make_record("m", b, 1, "alarm"), 0)
            ids.append(store.apply(d.changes, d.states, _route, 0)[0].id)
        store.acknowledge(ids[1], "a", "", 1)
        store.shelve(ids[2], "b", "bearing ordered", until_ns=5000, now_ns=1)
        assert store.remind(999, 1000, _route) == []  # not due yet
        (r,) = store.remind(1000, 1000, _route)
        assert (r.alarm_id, r.renotify, r.id) == (ids[0], 1, renotify_id(ids[0], 1))
        assert store.remind(1500, 1000, _route) == []
        later = store.remind(5000, 1000, _route)  # the shelving has expired
        assert sorted((c.alarm_id, c.renotify) for c in later) == sorted([(ids[0], 2), (ids[2], 1)])
        # a shelved alarm's changes are journaled but not sent
        store.shelve(ids[0], "c", "", until_ns=10**12, now_ns=6000)
        d = det.on_record(make_record("m", "B1", 2, "ok"), 7000)
        (cleared,) = store.apply(d.changes, d.states, _route, 7000)
        assert store.deliveries(cleared.id) == []
        assert store.journal(ids[0])[-1].action == "cleared"

    def test_persisted_across_reopen(self, tmp_path: Path):
        db = tmp_path / "n.sqlite"
        store = Store(db)
        d = Detector().on_record(make_record("m", "B1", 1, "alarm"), 0)
        store.apply(d.changes, d.states, _route, 0)
        store.close()
        again = Store(db)
        det = Detector(states=again.subject_states())
        # the restarted detector judges against the persisted state: still alarm, no change
        assert det.on_record(make_record("m", "B1", 2, "alarm"), 1).changes == []
        assert again.outbox_counts() == {"pending": 2}


# ---- webhooks and e-mail, in-process notifier ----------------------------------------------
def _notifier(cfg_path: Path, pub: Publisher) -> Notifier:
    cfg = load_notify_config(cfg_path)
    return Notifier(cfg, TransportOptions(connect=(pub.endpoint,)))


def _wait_up(pub: Publisher, notifier: str = "notify-t") -> None:
    def seen() -> bool:
        return bool(list(pub.session.liveliness().get(keys.notify_alive(notifier), timeout=1)))

    assert wait_for(seen, 10), "the notifier's liveliness token never arrived"
    time.sleep(0.2)  # its subscriptions travel with it; a margin for the other direction


class TestDeliveries:
    def test_webhook_signed_retried_then_delivered(self, tmp_path: Path):
        with WebhookReceiver(fail_next=2) as rx, Publisher("rig") as pub:
            cfg = write_config(tmp_path, rx.url, backoff_s=0.2)
            with _notifier(cfg, pub) as n:
                _wait_up(pub)
                t0 = time.monotonic()
                pub.put(make_record("rig", "B1", 1, "ok"))
                pub.put(make_record("rig", "B1", 2, "alarm", hi=6.0))
                assert wait_for(lambda: rx.received, 10), (rx.attempts, n.counts)
                took = time.monotonic() - t0
                (got,) = rx.received
                assert rx.attempts == 3 and rx.bad == 0
                # two failed attempts: backoff 0.2 s then 0.4 s
                assert 0.55 < took < 3.0, took
                body = got.body
                assert body["id"] == change_id("rig", "B1", "health", T0_NS + 2 * HOP_NS, "alarm")
                assert (body["machine"], body["bearing"], body["state"], body["previous"]) == (
                    "rig",
                    "B1",
                    "alarm",
                    "ok",
                )
                assert (body["severity"], body["health_index"], body["rul_s"]) == (
                    "critical",
                    6.0,
                    36000.0,
                )
                assert body["time"] == "2024-05-01T00:00:20Z"
                assert body["confirmed"] is True  # alarm: the confirmed state
                assert body["links"] == {
                    "health": "/api/machines/rig/bearings/B1/health",
                    "evidence": "/api/machines/rig/bearings/B1/evidence",
                    "alarm": f"/api/alarms/{body['id']}",
                }
                assert wait_for(lambda: n.store.outbox_counts() == {"delivered": 1}, 5)
                (row,) = n.store.deliveries()
                assert row["attempts"] == 3 and row["last_error"] is None

    def test_dead_letter_after_max_attempts(self, tmp_path: Path):
        with WebhookReceiver(fail_next=100) as rx, Publisher("rig") as pub:
            cfg = write_config(tmp_path, rx.url, backoff_s=0.02, max_attempts=3)
            with _notifier(cfg, pub) as n:
                _wait_up(pub)
                pub.put(make_record("rig", "B1", 1, "watch"))
                assert wait_for(lambda: n.store.outbox_counts() == {"dead": 1}, 10)
                (row,) = n.store.deliveries()
                assert row["attempts"] == 3 and row["last_error"].startswith("HTTP 503")
                assert rx.attempts == 3 and rx.received == []

    def test_wrong_secret_is_refused_by_the_receiver(self, tmp_path: Path):
        with WebhookReceiver(secret=b"another-secret-entirely") as rx, Publisher("rig") as pub:
            cfg = write_config(tmp_path, rx.url, max_attempts=1)
            with _notifier(cfg, pub) as n:
                _wait_up(pub)
                pub.put(make_record("rig", "B1", 1, "alarm"))
                assert wait_for(lambda: n.store.outbox_counts() == {"dead": 1}, 10)
                assert rx.bad == 1 and rx.received == []

    def test_email_through_apprise(self, tmp_path: Path):
        from aiosmtpd.controller import Controller

        class Mailbox:
            def __init__(self) -> None:
                self.mails: list[tuple[str, list[str], str]] = []

            async def handle_DATA(self, server, session, envelope):  # noqa: N802
                text = envelope.content.decode("utf-8", "replace")
                self.mails.append((envelope.mail_from, list(envelope.rcpt_tos), text))
                return "250 OK"

        box = Mailbox()
        smtp = Controller(box, hostname="127.0.0.1", port=free_port())
        smtp.start()
        try:
            url = (
                f"mailto://127.0.0.1:{smtp.port}?mode=insecure"
                "&from=clearmon@plant.example&to=shift@plant.example"
            )
            extra = f'[apprise]\nshift-mail = "{url}"\n'
            with Publisher("rig") as pub:
                cfg = write_config(tmp_path, None, extra=extra, channels='["shift-mail"]')
                with _notifier(cfg, pub) as n:
                    _wait_up(pub)
                    pub.put(make_record("rig", "B3", 7, "alarm", hi=5.25))
                    assert wait_for(lambda: box.mails, 10), n.counts
                    assert wait_for(lambda: n.store.outbox_counts() == {"delivered": 1}, 5)
            ((sender, rcpt, text),) = box.mails
            assert (sender, rcpt) == ("clearmon@plant.example", ["shift@plant.example"])
            eid = change_id("rig", "B3", "health", T0_NS + 7 * HOP_NS, "alarm")
            assert "Subject: [clearmon critical] rig/B3: bearing new -> alarm" in text
            assert "alarm: confirmed (the health index has stayed above the alarm level)" in text
            assert f"event id {eid}" in text and "health index 5.25" in text
            assert "remaining useful life 10.0 h (10-90 %: 5.0-20.0 h)" in text
        finally:
            smtp.stop()


class TestOverZenoh:
    def test_changes_of_bearings_sensors_monitors_storage(self, tmp_path: Path):
        with WebhookReceiver() as rx, Publisher("rig", "mon-1") as pub:
            cfg = write_config(tmp_path, rx.url, min_severity="info", stale_s=1.0)
            with _notifier(cfg, pub) as n:
                _wait_up(pub)
                pub.hold_token()
                pub.status()
                states = ["ok", "ok", "watch", "watch", "alarm", "alarm", "ok"]
                for k, s in enumerate(states):
                    pub.put(
                        make_record(
                            "rig", "B1", k, s, faults={"acc1": "clipping"} if k == 3 else None
                        )
                    )
                    pub.put(make_record("rig", "B2", k, "ok"))
                    time.sleep(0.02)
                pub.status(storage_error="disk full")
                want = 3 + 2 + 1  # B1: watch, alarm, ok; acc1: clipping, ok; storage error
                assert wait_for(lambda: len(rx.received) >= want, 10), [
                    (r.body["kind"], r.body["state"]) for r in rx.received
                ]
                # no status for longer than stale_s: stale; the token withdrawn: gone
                assert wait_for(lambda: len(rx.received) >= want + 1, 5)
                pub.drop_token()
                assert wait_for(lambda: len(rx.received) >= want + 2, 5)
                got = sorted(
                    (r.body["kind"], r.body["subject"], r.body["state"]) for r in rx.received
                )
                assert got == sorted(
                    [
                        ("health", "B1", "watch"),
                        ("health", "B1", "alarm"),
                        ("health", "B1", "ok"),
                        ("sensor", "acc1", "clipping"),
                        ("sensor", "acc1", "ok"),
                        ("storage", "mon-1", "error"),
                        ("monitor", "mon-1", "stale"),
                        ("monitor", "mon-1", "gone"),
                    ]
                )
                assert len(set(rx.ids())) == len(rx.ids())
                open_alarms, _ = n.store.alarms(state="open")
                assert sorted((a.kind, a.condition) for a in open_alarms) == [
                    ("monitor", "gone"),
                    ("storage", "error"),
                ]
                cleared, _ = n.store.alarms(state="cleared")
                assert sorted((a.kind, a.subject) for a in cleared) == [
                    ("health", "B1"),
                    ("sensor", "acc1"),
                ]

    def test_reminder_until_acknowledged(self, tmp_path: Path):
        with WebhookReceiver() as rx, Publisher("rig") as pub:
            cfg = write_config(tmp_path, rx.url, renotify_s=0.6)
            with _notifier(cfg, pub) as n:
                _wait_up(pub)
                pub.put(make_record("rig", "B1", 1, "alarm"))
                assert wait_for(lambda: len(rx.received) >= 3, 5)
                alarm_id = rx.received[0].body["id"]
                assert [r.body["renotify"] for r in rx.received[:3]] == [0, 1, 2]
                assert rx.received[1].body["type"] == "clearmon.reminder"
                assert rx.received[1].body["alarm_id"] == alarm_id
                n.store.acknowledge(alarm_id, "j.doe", "", time.time_ns())
                count = len(rx.received)
                time.sleep(1.5)
                assert len(rx.received) <= count + 1  # at most one already on its way
