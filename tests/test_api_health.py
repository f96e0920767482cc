"""Pure health-state logic: baseline, ratio, hysteresis and ISO 10816-3 zones."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from dashboard_api.health import (
    ISO10816_3_LIMITS,
    Rule,
    StateTracker,
    baseline,
    evaluate,
    iso10816_zone,
    ratio,
    worst,
)

RULE = Rule(watch=2.0, alarm=4.0, hysteresis=0.2, confirm=2, clear=3)


class TestBaseline:
    def test_median_of_first_n(self) -> None:
        assert baseline([1.0, 3.0, 2.0, 100.0], 3) == 2.0

    def test_skips_non_finite(self) -> None:
        assert baseline([math.nan, 1.0, math.inf, 3.0], 2) == 2.0

    def test_incomplete_is_none(self) -> None:
        assert baseline([1.0, 2.0], 3) is None

    def test_bad_n(self) -> None:
        with pytest.raises(ValueError, match="at least 1"):
            baseline([1.0], 0)


class TestRatio:
    @pytest.mark.parametrize(
        ("value", "base", "expected"),
        [
            (2.0, 1.0, 2.0),
            (None, 1.0, None),
            (1.0, 0.0, None),
            (1.0, -1.0, None),
            (math.nan, 1.0, None),
            (1.0, None, None),
        ],
    )
    def test_values(self, value, base, expected) -> None:
        assert ratio(value, base) == expected


class TestStateTracker:
    def run(self, ratios: list[float]) -> list[str]:
        t = StateTracker(RULE)
        return [t.update(r) for r in ratios]

    def test_single_spike_does_not_raise(self) -> None:
        assert self.run([1.0, 5.0, 1.0, 1.0]) == ["ok"] * 4

    def test_confirmed_rise(self) -> None:
        assert self.run([2.1, 2.1, 4.5, 4.5]) == ["ok", "watch", "watch", "alarm"]

    def test_straight_to_alarm(self) -> None:
        assert self.run([5.0, 5.0]) == ["ok", "alarm"]

    def test_hysteresis_band_holds_the_state(self) -> None:
        # alarm clears below 4 * 0.8 = 3.2 only; 3.5 is inside the band
        states = self.run([5.0, 5.0] + [3.5] * 10)
        assert states[-1] == "alarm"

    def test_clear_needs_consecutive_windows(self) -> None:
        states = self.run([5.0, 5.0, 3.0, 3.0, 5.0, 3.0, 3.0, 3.0])
        assert states == ["ok", "alarm", "alarm", "alarm", "alarm", "alarm", "alarm", "watch"]

    def test_back_to_ok(self) -> None:
        # watch clears below 2 * 0.8 = 1.6 after 3 windows
        states = self.run([2.5, 2.5, 1.7, 1.7, 1.7, 1.5, 1.5, 1.5])
        assert states == ["ok", "watch", "watch", "watch", "watch", "watch", "watch", "ok"]

    def test_alarm_to_ok_in_one_low_stretch(self) -> None:
        assert self.run([5.0, 5.0, 1.0, 1.0, 1.0])[-1] == "ok"

    def test_missing_ratio_keeps_state(self) -> None:
        assert self.run([5.0, 5.0, None, math.nan])[-1] == "alarm"

    @given(st.lists(st.floats(0, 10), max_size=60))
    def test_changes_are_confirmed(self, ratios: list[float]) -> None:
        """A rise needs `confirm` windows above its threshold, a fall `clear` below."""
        order = {"ok": 0, "watch": 1, "alarm": 2}
        t = StateTracker(RULE)
        prev = "ok"
        for i, r in enumerate(ratios):
            s = t.update(r)
            if order[s] > order[prev]:
                limit = RULE.alarm if s == "alarm" else RULE.watch
                window = ratios[i - RULE.confirm + 1 : i + 1]
                assert i + 1 >= RULE.confirm and all(x >= limit for x in window)
            elif order[s] < order[prev]:
                limit = (RULE.alarm if prev == "alarm" else RULE.watch) * (1 - RULE.hysteresis)
                window = ratios[i - RULE.clear + 1 : i + 1]
                assert i + 1 >= RULE.clear and all(x < limit for x in window)
            prev = s


class TestEvaluate:
    def test_unknown_until_baseline(self) -> None:
        h = evaluate([1.0, 1.0], RULE, 3)
        assert (h.state, h.baseline, h.latest, h.windows) == ("unknown", None, 1.0, 2)

    def test_alarm(self) -> None:
        h = evaluate([1.0] * 10 + [5.0] * 3, RULE, 10)
        assert (h.state, h.baseline, h.ratio) == ("alarm", 1.0, 5.0)

    def test_baseline_windows_not_judged(self) -> None:
        # a high start is the baseline itself, not a fault
        assert evaluate([5.0] * 10 + [5.0], RULE, 10).state == "ok"

    def test_given_baseline_judges_every_value(self) -> None:
        assert evaluate([5.0, 5.0], RULE, 10, base=1.0).state == "alarm"

    def test_zero_baseline_unknown(self) -> None:
        h = evaluate([0.0] * 12, RULE, 10)
        assert (h.state, h.baseline, h.ratio) == ("unknown", 0.0, None)


def test_worst() -> None:
    assert worst(["ok", "alarm", "watch"]) == "alarm"
    assert worst(["unknown", "ok"]) == "ok"
    assert worst([]) == "unknown"


def test_rule_validation() -> None:
    with pytest.raises(ValueError, match="watch < alarm"):
        Rule(watch=4.0, alarm=2.0)
    with pytest.raises(ValueError, match="hysteresis"):
        Rule(watch=2.0, alarm=4.0, hysteresis=1.0)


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
