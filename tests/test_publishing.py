"""The pacing and statistics both frame publishers share (``service.offline.publishing``).

A fake clock that advances only when the pacer sleeps makes the schedule exact: the wall time a
run takes is its signal time divided by the rate, to the rounding of double precision.
"""

from __future__ import annotations

import threading

import pytest

from service.offline.publishing import MAX_SLEEP_S, Pacer, PublishStats


class FakeClock:
    """A monotonic clock that moves only when slept on (s), recording every sleep."""

    def __init__(self, t0: float = 100.0):
        self.now = t0
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.now += s


class TestPacer:
    def test_pacer_follows_start_times(self):
        now = [100.0]
        slept: list[float] = []

        def sleep(s):
            slept.append(s)
            now[0] += s

        p = Pacer(10.0, clock=lambda: now[0], sleep=sleep)
        p.wait(0)
        p.wait(10**9)  # 1 s of signal at 10x: due 0.1 s after the first
        assert now[0] == pytest.approx(100.1)
        p.wait(5 * 10**9)
        assert now[0] == pytest.approx(100.5)
        p.wait(2 * 10**9)  # already due: no wait
        assert now[0] == pytest.approx(100.5)
        assert all(s <= 0.2 for s in slept)
        Pacer(None, clock=lambda: 0.0, sleep=lambda s: pytest.fail("no pacing")).wait(10**12)

    def test_n_frames_at_rate_take_signal_time_over_rate(self):
        # the simulator's way: 50 frames of 0.1 s, each due when its samples end, at 4x:
        # 5 s of signal in exactly 1.25 s, one wait of 0.025 s per frame
        clock = FakeClock()
        p = Pacer(4.0, clock=clock, sleep=clock.sleep)
        p.start()
        for k in range(50):
            p.wait_until((k + 1) * 0.1)
        assert clock.now - 100.0 == pytest.approx(1.25, abs=1e-12)
        assert p.scheduled_s == pytest.approx(1.25, abs=1e-12)
        assert p.waited_s == pytest.approx(1.25, abs=1e-12)
        assert p.waits == 50
        assert clock.slept == pytest.approx([0.025] * 50, abs=1e-12)

    def test_start_times_at_rate(self):
        # replay's way: 50 frames starting every 0.1 s from t = 1e18 ns; the first is due at
        # once, the last 4.9 s of signal later: 1.225 s at 4x; long gaps sleep in short steps
        clock = FakeClock()
        p = Pacer(4.0, clock=clock, sleep=clock.sleep)
        t0_ns = 10**18
        for k in range(50):
            p.wait(t0_ns + k * 100_000_000)
        assert clock.now - 100.0 == pytest.approx(1.225, abs=1e-9)
        assert p.waits == 49
        p.wait(t0_ns + 10 * 10**9)  # 10 s of signal at 4x: 2.5 s after the first frame
        assert clock.now - 100.0 == pytest.approx(2.5, abs=1e-9)
        assert max(clock.slept) == MAX_SLEEP_S
        assert p.waits == 50 and len(clock.slept) == 49 + 7  # 1.275 s in steps of <= 0.2 s

    def test_late_frames_do_not_wait_and_the_schedule_does_not_drift(self):
        clock = FakeClock()
        p = Pacer(2.0, clock=clock, sleep=clock.sleep)
        p.start()
        clock.now += 3.0  # work took 3 s: frames due at 0.5 s .. 2.5 s are late
        for k in range(1, 6):
            assert p.wait_until(k * 1.0) == 0.0
        assert p.waits == 0 and clock.slept == []
        assert p.wait_until(7.0) == pytest.approx(0.5)  # due at 3.5 s, not 3 s + 3.5 s
        assert clock.now - 100.0 == pytest.approx(3.5)

    def test_no_pacing_and_stop(self):
        assert Pacer(None, sleep=lambda s: pytest.fail("no pacing")).wait_until(1e9) == 0.0
        stop = threading.Event()
        stop.set()
        clock = FakeClock()
        p = Pacer(1.0, clock=clock, sleep=clock.sleep)
        p.start()
        assert p.wait_until(3600.0, stop) == 0.0 and clock.slept == []
        # without an injected sleep, a stop set during the wait ends it within one step
        p = Pacer(1.0)
        threading.Timer(0.05, stop.set).start()
        stop.clear()
        assert p.wait_until(30.0, stop) <= 2 * MAX_SLEEP_S

    @pytest.mark.parametrize("rate", [0.0, -1.0, float("inf"), float("nan")])
    def test_bad_rate(self, rate):
        with pytest.raises(ValueError, match="rate must be positive and finite"):
            Pacer(rate)


class TestPublishStats:
    def test_counts_and_rates(self):
        st = PublishStats()
        for k in range(50):
            st.count("acc1" if k % 2 else "acc2", 1000)
        st.wall_s, st.data_s = 1.25, 5.0
        assert (st.frames, st.bytes) == (50, 50_000)
        assert st.per_sensor == {"acc2": 25, "acc1": 25}
        assert st.as_dict() == {
            "frames": 50,
            "bytes": 50_000,
            "wall_s": 1.25,
            "data_s": 5.0,
            "frames_per_s": 40.0,
            "mb_per_s": 0.04,
            "received": None,
        }
