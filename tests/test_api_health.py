"""The health answer built from records with health (pure), state changes, ISO 10816-3 zones."""

from __future__ import annotations

import json
import math

import pytest
from conftest_api import T0_NS, fake_health, record

from dashboard_api import build_settings
from dashboard_api.models import HealthOut
from dashboard_api.routes.events import StateChanges, state_event_text
from dashboard_api.routes.health import NO_HEALTH, NO_RECORD, NO_VELOCITY, health_answer
from schemas.health import RulDistribution
from schemas.iso10816 import ISO10816_3_LIMITS, iso10816_zone
from schemas.machine import HealthConfig, load_machine
from schemas.records import BearingHealth

M = "paper-spur"
CFG = load_machine(M).health
SETTINGS = build_settings()


def with_health(k: int, bearing: str = "B1", **changes: object):
    rec = record(M, bearing, k)
    h = rec.health.model_copy(update=changes) if rec.health else BearingHealth(**changes)
    return rec.model_copy(update={"health": h})


class TestHealthAnswer:
    def test_state_index_and_rul_are_the_records(self) -> None:
        out = health_answer(M, "B1", record(M, "B1", 50), CFG, SETTINGS)
        h = fake_health("B1", 50)
        assert (out.state, out.health_index, out.rul_s, out.rul_source) == (
            "alarm",
            h.health_index,
            200.0,
            "model",
        )
        assert (out.rul_low_s, out.rul_high_s, out.age_s, out.onset_s) == (
            100.0,
            400.0,
            500.0,
            360.0,
        )
        # onset 140 s of age before the window at T0 + 500 s
        assert out.onset_time.timestamp() == pytest.approx(T0_NS / 1e9 + 360.0)

    def test_the_answer_is_the_records_health_with_more(self) -> None:
        # one type: the API's answer derives from the record's health and carries every
        # field of it as the monitor wrote it, nothing copied by hand
        assert issubclass(HealthOut, BearingHealth)
        rec = record(M, "B1", 50)
        out = health_answer(M, "B1", rec, CFG, SETTINGS)
        assert rec.health is not None
        got = out.model_dump(mode="json", include=set(BearingHealth.model_fields))
        assert got == rec.health.model_dump(mode="json")
        assert out.rul == rec.health.rul == RulDistribution(200.0, 100.0, 400.0, "model")

    def test_watch_is_the_early_warning_and_alarm_the_confirmed_state(self) -> None:
        watch = health_answer(M, "B1", with_health(50, state="watch"), CFG, SETTINGS)
        assert (watch.state, watch.confirmed) == ("watch", False)
        assert watch.meaning == (
            "early warning, not yet confirmed (the health index has stayed above the watch level)"
        )
        alarm = health_answer(M, "B1", record(M, "B1", 50), CFG, SETTINGS)
        assert (alarm.state, alarm.confirmed) == ("alarm", True)
        assert alarm.meaning == "confirmed (the health index has stayed above the alarm level)"
        nothing = health_answer(M, "B1", None, CFG, SETTINGS)
        assert (nothing.confirmed, nothing.age_s, nothing.rul) == (None, None, None)
        assert nothing.meaning == "learning the baseline: no health answer yet"

    def test_thresholds_come_from_the_machine_config(self) -> None:
        cfg = HealthConfig(watch=3.0, alarm=7.0, failure_health_index=30.0, confirm=2)
        t = health_answer(M, "B1", record(M, "B1", 50), cfg, SETTINGS).thresholds
        assert (t.watch, t.alarm, t.failure_health_index, t.confirm) == (3.0, 7.0, 30.0, 2)

    def test_learning_while_the_baseline_is_incomplete(self) -> None:
        out = health_answer(M, "B1", record(M, "B1", 3), CFG, SETTINGS)
        assert (out.state, out.health_index, out.rul_s, out.note) == ("learning", None, None, None)
        assert out.baseline_windows == 4

    def test_no_health_and_no_record(self) -> None:
        no_health = health_answer(M, "B4", record(M, "B4", 20), CFG, SETTINGS)
        assert (no_health.state, no_health.note) == ("learning", NO_HEALTH)
        nothing = health_answer(M, "B1", None, CFG, SETTINGS)
        assert (nothing.state, nothing.note, nothing.time, nothing.latest) == (
            "learning",
            NO_RECORD,
            None,
            {},
        )
        assert nothing.iso10816 is None and nothing.iso10816_note == NO_VELOCITY

    def test_no_velocity_no_zone(self) -> None:
        rec = record(M, "B1", 20)
        rec = rec.model_copy(
            update={"indicators": rec.indicators.model_copy(update={"velocity_rms": None})}
        )
        out = health_answer(M, "B1", rec, CFG, SETTINGS)
        assert out.iso10816 is None and out.iso10816_note == NO_VELOCITY
        assert out.latest["velocity_rms"] is None

    def test_sensor_faults_and_missing_sensors(self) -> None:
        rec = with_health(30, sensor_faults={"acc1": "clipping"}, missing_sensors=["acc2"])
        out = health_answer(M, "B1", rec, CFG, SETTINGS)
        assert out.sensor_faults == {"acc1": "clipping"} and out.missing_sensors == ["acc2"]
        assert out.state == "ok"  # a sensor fault is no bearing alarm


class TestStateChanges:
    def test_a_change_gives_the_previous_state(self) -> None:
        c = StateChanges()
        got = [c.update(record(M, "B3", k)) for k in (8, 9, 10, 39, 40, 41)]
        assert got == [None, None, "learning", None, "ok", None]

    def test_starts_from_the_records_seen_before(self) -> None:
        c = StateChanges({(M, "B3"): record(M, "B3", 39)})
        assert c.update(record(M, "B3", 40)) == "ok"

    def test_older_records_and_records_without_health_change_nothing(self) -> None:
        c = StateChanges()
        assert c.update(record(M, "B3", 45)) is None
        assert c.update(record(M, "B3", 20)) is None  # older: ignored
        assert c.update(record(M, "B3", 46)) is None
        assert c.update(record(M, "B4", 46)) is None  # no health

    def test_other_sensor_of_the_same_window_changes_nothing(self) -> None:
        c = StateChanges({(M, "B3"): record(M, "B3", 39)})
        first = record(M, "B3", 40)
        assert c.update(first) == "ok"
        assert c.update(first.model_copy(update={"sensor": "acc2"})) is None

    def test_event_text(self) -> None:
        text = state_event_text(record(M, "B3", 40), "ok")
        head, data = text.split("\n", 1)
        assert head == "event: health_state" and text.endswith("\n\n")
        body = json.loads(data.removeprefix("data: "))
        assert (body["bearing"], body["state"], body["previous"]) == ("B3", "watch", "ok")
        assert (body["health_index"], body["onset_s"], body["rul_source"]) == (3.0, 400.0, "model")
        assert body["time"] == "2024-05-01T00:06:40Z"


class TestIso10816:
    """ISO 10816-3:2009 Annex A, Tables A.1 (group 1) and A.2 (group 2)."""

    @pytest.mark.parametrize(
        ("v", "zone"), [(0.0, "A"), (1.4, "A"), (1.41, "B"), (2.8, "B"), (4.5, "C"), (4.51, "D")]
    )
    def test_group2_rigid(self, v: float, zone: str) -> None:
        assert iso10816_zone(v, 2, "rigid") == zone

    def test_tables(self) -> None:
        assert ISO10816_3_LIMITS[(2, "rigid")] == (1.4, 2.8, 4.5)
        assert ISO10816_3_LIMITS[(2, "flexible")] == (2.3, 4.5, 7.1)
        assert ISO10816_3_LIMITS[(1, "rigid")] == (2.3, 4.5, 7.1)
        assert ISO10816_3_LIMITS[(1, "flexible")] == (3.5, 7.1, 11.0)

    def test_flexible_is_more_lenient(self) -> None:
        assert iso10816_zone(3.0, 2, "rigid") == "C"
        assert iso10816_zone(3.0, 2, "flexible") == "B"

    def test_errors(self) -> None:
        with pytest.raises(ValueError, match="unknown ISO 10816-3 class"):
            iso10816_zone(1.0, 3, "rigid")
        with pytest.raises(ValueError, match="finite"):
            iso10816_zone(math.nan)
