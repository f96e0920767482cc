"""Streaming state without Zenoh: reordering, gap detection, the window grid, and the key
property that streaming windows give exactly the batch ``analyze_array`` result."""

from __future__ import annotations

import numpy as np
import pytest
from _fixtures import MACHINE, gear_signal

from schemas.frames import Frame
from service.analysis import WindowAnalyzer, analyze_array
from service.windows import (
    FrameDropped,
    GapDetected,
    Reorderer,
    RunWindower,
    SensorStream,
    WindowReady,
    WindowSizes,
    WindowSkipped,
)

FS = 1000.0
T0 = 1_700_000_000_000_000_000


def frame(seq, start_sample=None, n=100, fs=FS, *, end=False, rpm=None, ch=1, t0=T0, x=None):
    """A frame of ``n`` samples whose values are their absolute sample index."""
    s0 = seq * n if start_sample is None else start_sample
    if x is None:
        x = np.arange(s0, s0 + n, dtype=np.float32)
    arr = np.repeat(np.asarray(x, np.float32)[:, None], ch, axis=1)
    return Frame("m", "s1", seq, t0 + round(s0 / fs * 1e9), fs, arr, rpm=rpm, end_of_record=end)


def sizes(window=300, hop=200, min_samples=50):
    return lambda fs: WindowSizes(window, hop, min_samples)


def windows(events):
    return [e for e in events if isinstance(e, WindowReady)]


def of(events, cls):
    return [e for e in events if isinstance(e, cls)]


class TestReorderer:
    def seqs(self, released):
        return [(f.seq, gap) for f, gap, _ in released]

    def test_in_order_passes_through(self):
        r = Reorderer(horizon=4)
        out = []
        for s in range(5):
            rel, drop = r.push(frame(s), now=0.0)
            assert drop is None
            out += rel
        assert self.seqs(out) == [(s, None) for s in range(5)]

    def test_swaps_within_horizon_are_repaired(self):
        r = Reorderer(horizon=4)
        out = []
        for s in [0, 2, 1, 4, 3, 5]:
            out += r.push(frame(s), now=0.0)[0]
        assert self.seqs(out) == [(s, None) for s in range(6)]

    def test_missing_frame_given_up_when_horizon_fills(self):
        r = Reorderer(horizon=3)
        out = []
        for s in [0, 2, 3, 4]:
            out += r.push(frame(s), now=0.0)[0]
        assert self.seqs(out) == [(0, None)]
        out += r.push(frame(5), now=0.0)[0]
        assert self.seqs(out) == [(0, None), (2, "missing_seq"), (3, None), (4, None), (5, None)]
        assert out[1][2] == 1  # one frame missing

    def test_first_frames_out_of_order(self):
        r = Reorderer(horizon=3)
        assert r.push(frame(6), now=0.0)[0] == []
        assert r.push(frame(5), now=0.0)[0] == []
        assert self.seqs(r.push(frame(7), now=0.0)[0]) == [(5, None), (6, None), (7, None)]
        r = Reorderer(horizon=3, timeout_s=1.0)
        r.push(frame(9), now=0.0)
        assert self.seqs(r.flush_stale(now=2.0)) == [(9, None)]

    def test_stale_timeout(self):
        r = Reorderer(horizon=8, timeout_s=1.0)
        r.push(frame(0), now=0.0)
        assert r.push(frame(2), now=0.0)[0] == []
        assert r.flush_stale(now=0.5) == []
        assert self.seqs(r.flush_stale(now=1.5)) == [(2, "missing_seq")]

    def test_duplicate_and_late(self):
        r = Reorderer(horizon=4)
        r.push(frame(0), now=0.0)
        r.push(frame(2), now=0.0)
        assert r.push(frame(2), now=0.0) == ([], "duplicate")
        assert r.push(frame(0), now=0.0) == ([], "late_or_duplicate")

    def test_sequence_reset(self):
        r = Reorderer(horizon=2)
        for s in range(100, 110):
            r.push(frame(s), now=0.0)
        rel, drop = r.push(frame(0), now=0.0)
        assert drop is None and self.seqs(rel) == [(0, "seq_reset")]
        assert self.seqs(r.push(frame(1), now=0.0)[0]) == [(1, None)]

    def test_horizon_validated(self):
        with pytest.raises(ValueError, match="horizon"):
            Reorderer(horizon=0)


class TestRunWindower:
    def feed(self, w, frames):
        out = []
        for f in frames:
            out += w.update(f)
        return out

    def test_grid_and_contents(self):
        w = RunWindower("s1", sizes(300, 200))
        ev = self.feed(w, [frame(s) for s in range(10)])  # 1000 samples
        ws = windows(ev)
        assert [x.index for x in ws] == [0, 1, 2, 3]  # starts 0, 200, 400, 600 (+300 <= 1000)
        for k, x in enumerate(ws):
            np.testing.assert_array_equal(x.x, np.arange(200 * k, 200 * k + 300))
            assert x.start_ns == T0 + round(200 * k / FS * 1e9)
            assert x.first_seq == 2 * k and x.last_seq == (200 * k + 299) // 100
            assert not x.short and x.rpm is None

    def test_rpm_is_mean_of_overlapping_frames(self):
        w = RunWindower("s1", sizes(300, 300))
        ev = self.feed(w, [frame(s, rpm=1000.0 + 100 * s) for s in range(3)])
        assert windows(ev)[0].rpm == pytest.approx(1100.0)

    def test_time_jump_breaks_run_and_skips_started_window(self):
        w = RunWindower("s1", sizes(300, 300))
        ev = self.feed(w, [frame(0), frame(1), frame(2, start_sample=5000)])
        assert of(ev, GapDetected)[0].reason == "time_jump"
        assert of(ev, WindowSkipped) == [WindowSkipped("s1", "gap", 1)]
        assert windows(ev) == []
        # the new run starts at the jumped frame
        ev = self.feed(w, [frame(3, start_sample=5100), frame(4, start_sample=5200)])
        (win,) = windows(ev)
        np.testing.assert_array_equal(win.x, np.arange(5000, 5300))
        assert win.start_ns == T0 + round(5000 / FS * 1e9)

    def test_small_jitter_tolerated(self):
        w = RunWindower("s1", sizes(300, 300))
        f1 = frame(1)
        jitter = Frame(f1.machine, f1.sensor, 1, f1.start_ns + 900_000, FS, f1.samples)
        ev = self.feed(w, [frame(0), jitter, frame(2)])
        assert of(ev, GapDetected) == [] and len(windows(ev)) == 1

    @pytest.mark.parametrize(
        "bad, reason",
        [
            (frame(1, start_sample=50), "time_backwards"),
            (frame(1, fs=2000.0, start_sample=200), "rate_change"),
            (frame(1, ch=2), "channel_change"),
        ],
    )
    def test_other_breaks(self, bad, reason):
        w = RunWindower("s1", sizes(300, 300))
        ev = self.feed(w, [frame(0), bad])
        assert of(ev, GapDetected)[0].reason == reason
        assert of(ev, WindowSkipped)[0].reason == "gap"

    def test_overlapping_windows_all_skipped_at_gap(self):
        w = RunWindower("s1", sizes(300, 100))
        ev = self.feed(w, [frame(0), frame(1), frame(2), frame(3), frame(5)])
        # 400 samples: windows 0,1 done; 2 (200..500) and 3 (300..600) started -> skipped
        assert len(windows(ev)) == 2
        assert of(ev, WindowSkipped) == [WindowSkipped("s1", "gap", 2)]

    def test_end_of_record_short_window(self):
        w = RunWindower("s1", sizes(300, 300, min_samples=50))
        ev = self.feed(w, [frame(0), frame(1, end=True)])
        (win,) = windows(ev)
        assert win.short and win.x.shape == (200,) and win.index == 0
        # a new record starts a new run without a gap
        ev = self.feed(w, [frame(2, start_sample=10_000, end=True)])
        assert of(ev, GapDetected) == [] and windows(ev)[0].start_ns == T0 + 10 * 10**9

    def test_end_of_record_remainder_dropped_after_a_window(self):
        w = RunWindower("s1", sizes(300, 300))
        ev = self.feed(w, [frame(s, end=(s == 4)) for s in range(5)])
        assert len(windows(ev)) == 1 and of(ev, WindowSkipped) == []

    def test_too_short_record(self):
        w = RunWindower("s1", sizes(300, 300, min_samples=150))
        ev = self.feed(w, [frame(0, end=True)])
        assert of(ev, WindowSkipped) == [WindowSkipped("s1", "too_short", 1)]


class TestSensorStream:
    def test_reordered_stream_equals_ordered(self):
        order = [0, 1, 3, 2, 4, 6, 5, 7, 8, 9]
        a = SensorStream("s1", sizes(300, 200), horizon=4)
        b = SensorStream("s1", sizes(300, 200), horizon=4)
        wa = windows([e for s in range(10) for e in a.push(frame(s), now=0.0)])
        wb = windows([e for s in order for e in b.push(frame(s), now=0.0)])
        assert [w.start_ns for w in wa] == [w.start_ns for w in wb]
        for x, y in zip(wa, wb, strict=True):
            np.testing.assert_array_equal(x.x, y.x)

    def test_lost_frame_is_a_gap(self):
        st = SensorStream("s1", sizes(300, 300), horizon=2)
        ev = []
        for s in [0, 1, 2, 3, 5, 6, 7, 8, 9]:
            ev += st.push(frame(s), now=0.0)
        gaps = of(ev, GapDetected)
        assert [(g.reason, g.missing) for g in gaps] == [("missing_seq", 1)]
        # run 1: 0..399: window 0..299, window 300..599 broken by the gap; run 2: 500..999
        assert [w.start_ns for w in windows(ev)] == [T0 + round(k / FS * 1e9) for k in (0, 500)]
        assert of(ev, WindowSkipped) == [WindowSkipped("s1", "gap", 1)]

    def test_duplicate_reported(self):
        st = SensorStream("s1", sizes())
        st.push(frame(0), now=0.0)
        (ev,) = st.push(frame(0), now=0.0)
        assert isinstance(ev, FrameDropped) and ev.reason == "late_or_duplicate"


# ---- streaming == batch -----------------------------------------------------------------------
def _stream(x, fs, frame_n, *, rpm=None, order=None, end=False):
    an = WindowAnalyzer(MACHINE, "acc1", fs)
    st = SensorStream("acc1", lambda f: WindowSizes(an.window_samples, an.hop_samples, 64))
    n_frames = -(-x.size // frame_n)
    frames_ = [
        Frame(
            "stream-rig",
            "acc1",
            k,
            T0 + round(k * frame_n / fs * 1e9),
            fs,
            x[k * frame_n : (k + 1) * frame_n, None],
            rpm=rpm,
            end_of_record=end and k == n_frames - 1,
        )
        for k in range(n_frames)
    ]
    ev = []
    for k in order or range(n_frames):
        ev += st.push(frames_[k], now=0.0)
    return an, windows(ev)


class TestStreamingEqualsBatch:
    @pytest.mark.parametrize("frame_n", [512, 1000, 5120])
    def test_sliding_windows(self, frame_n):
        fs = 5120.0
        x = gear_signal(int(3.7 * fs), fs)
        an, ws = _stream(x, fs, frame_n, rpm=1480.0)
        batch = analyze_array(x, fs, MACHINE, "acc1", rpm=1480.0, start_ns=T0)
        assert len(ws) == len(batch) == 6
        for w, b in zip(ws, batch, strict=True):
            assert w.start_ns == b.start_ns
            assert w.rpm == pytest.approx(b.rpm)
            assert an.analyze(w.x, w.rpm) == b.bearings  # exact: same samples, same maths

    def test_reordered_frames_same_result(self):
        fs = 5120.0
        x = gear_signal(int(2 * fs), fs, seed=3)
        order = [1, 0, 2, 4, 3, 5, 7, 6, 9, 8, 10, 12, 11, 13, 15, 14, 17, 16, 19, 18]
        an, ws = _stream(x, fs, 512, order=order)
        batch = analyze_array(x, fs, MACHINE, "acc1", start_ns=T0)
        assert [w.start_ns for w in ws] == [b.start_ns for b in batch]
        assert [an.analyze(w.x) for w in ws] == [b.bearings for b in batch]

    def test_short_record(self):
        fs = 5120.0
        x = gear_signal(3000, fs, seed=4)  # shorter than one window (5120)
        an, ws = _stream(x, fs, 512, end=True)
        batch = analyze_array(x, fs, MACHINE, "acc1", start_ns=T0)
        assert len(ws) == len(batch) == 1 and ws[0].short
        assert an.analyze(ws[0].x) == batch[0].bearings
