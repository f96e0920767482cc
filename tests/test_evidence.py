"""Evidence snapshots: a real monitor on loopback Zenoh takes one when a bearing's state
changes to watch or alarm, serves it (latest, at a time, of the latest window, the summary),
logs it in MCAP on ``/<bearing>/evidence`` (read back equal), and bounds what it holds."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _evidence_rig import T0, bpfo_hz, frames_of, quick_machine, run_signal
from _util import free_port, wait_for

from schemas import keys
from schemas.evidence import NO_EVIDENCE, EvidenceRecord, EvidenceSummary
from service.monitor import Monitor, MonitorSettings
from service.monitor.evidence import EvidenceKeeper
from service.storage.layout import EVIDENCE_SCHEMA_NAME, evidence_topic
from service.storage.reader import iter_evidence, iter_records
from service.storage.scan import scan_file
from service.windows import WindowReady
from service.zenoh_io import loopback_options, open_node

MACHINE = quick_machine()


def ask(node, bearing: str, **params):
    (reply,) = node.get(keys.evidence("stream-rig", bearing), params or None, timeout_s=10.0)
    return reply


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One monitored run: what the queryable answered, the snapshots held, the log dir."""
    log_dir = tmp_path_factory.mktemp("evidence-logs")
    port = free_port()
    settings = MonitorSettings(monitor_id="ev1", log_dir=log_dir, status_interval_s=0.5)
    out: dict = {"log_dir": log_dir}
    x = run_signal()
    with open_node(loopback_options(port, serve=False)) as client:
        with Monitor(MACHINE, loopback_options(port, serve=True), settings) as mon:
            pub = client.publisher(keys.frames("stream-rig", "acc1"))
            assert wait_for(lambda: pub.matching)
            before = ask(client, "B1")
            out["before"] = (before.ok, before.payload)
            for raw in frames_of(x):
                pub.put(raw)
            n_windows = int((x.size / 5120.0 - 1.0) / 0.5) + 1
            assert wait_for(lambda: mon.core.counters.windows_computed == n_windows)
            assert wait_for(
                lambda: (
                    mon.evidence.computed["alarm"] + mon.evidence.computed["watch"] >= 1
                    and mon.evidence.idle()
                ),
                30.0,
            )
            out["latest"] = ask(client, "B1")
            out["summary"] = ask(client, "B1", summary="1")
            out["early"] = ask(client, "B1", time_ns=T0)
            out["bad"] = ask(client, "B1", time_ns="soon")
            out["on_demand"] = [ask(client, "B1", latest="") for _ in range(2)]
            out["held"] = {b: mon.evidence.held(b) for b in ("B1", "B3")}
            out["computed"] = dict(mon.evidence.computed)
            out["dropped"] = dict(mon.evidence.dropped)
    out["records"] = list(iter_records(log_dir))
    out["logged"] = list(iter_evidence(log_dir))
    return out


def first_change(records, bearing):
    """Window start and state of the bearing's first watch/alarm in the log."""
    for r in sorted(records, key=lambda r: r.window_start_ns):
        if r.bearing == bearing and r.health and r.health.state in ("watch", "alarm"):
            return r.window_start_ns, r.health.state
    raise AssertionError(f"{bearing} never left ok")


def test_snapshot_at_the_state_change_names_the_outer_race(run):
    start, state = first_change(run["records"], "B1")
    assert start >= T0 + 3 * 10**9  # after the healthy 3.5 s (the 1 s window reaching it)
    assert run["latest"].ok
    rec = EvidenceRecord.model_validate_json(run["latest"].payload)
    onset = [h for h in run["held"]["B1"] if h.trigger != "request"]
    assert rec.window_start_ns == onset[-1].window_start_ns  # the latest taken before asking
    assert onset[0].window_start_ns == start and onset[0].trigger == state
    ev = onset[0].evidence
    assert ev.diagnosis["fault"] == "outer_race" and ev.diagnosis["confidence"] >= 0.9
    assert (rec.machine, rec.bearing, rec.sensor, rec.monitor) == (
        "stream-rig",
        "B1",
        "acc1",
        "ev1",
    )
    # markers at the analytic BPFO harmonics at the window's speed (1500 rpm)
    outer = [m for m in ev.markers if m.family == "outer_race"]
    assert [m.order for m in outer] == [1, 2, 3]
    for m in outer:
        assert m.frequency_hz == pytest.approx(m.order * bpfo_hz(), rel=1e-5)
    shaft = [m.frequency_hz for m in ev.markers if m.family == "shaft"]
    assert shaft == pytest.approx([25.0, 50.0, 75.0])
    # the found harmonics sit within the 2 % slip tolerance of the markers
    found = [h for h in ev.diagnosis["harmonics"] if h["kind"] == "harmonic"]
    for h in found:
        assert h["frequency_hz"] == pytest.approx(h["order"] * bpfo_hz(), rel=0.02)
    # bounded spectra: 1 s at 5120 Hz has 2561 bins, under the 4096 bound (pool 1)
    assert len(ev.spectrum.values) == 2561 and ev.spectrum.df_hz == pytest.approx(1.0)
    lo, hi = ev.diagnosis["band_hz"]
    assert len(ev.envelope_spectrum.values) <= 4096
    assert ev.envelope_spectrum.df_hz * (len(ev.envelope_spectrum.values) - 1) <= hi - lo
    # MSB-SE pairs: the mesh at 625 Hz and its harmonics, -+ h BPFO
    pair = ev.sidebands[0]
    assert pair.carrier_hz == pytest.approx(625.0) and pair.order == 1
    assert pair.upper_hz - pair.carrier_hz == pytest.approx(bpfo_hz(), rel=1e-5)


def test_queries(run):
    ok, payload = run["before"]
    assert not ok and payload.startswith(NO_EVIDENCE.encode())
    s = EvidenceSummary.model_validate_json(run["summary"].payload)
    latest = EvidenceRecord.model_validate_json(run["latest"].payload)
    assert (s.fault, s.window_start_ns) == (
        latest.evidence.diagnosis["fault"],
        latest.window_start_ns,
    )
    assert not run["early"].ok and NO_EVIDENCE.encode() in run["early"].payload
    assert not run["bad"].ok and b"time_ns must be an integer" in run["bad"].payload
    a, b = run["on_demand"]
    assert a.ok and a.payload == b.payload  # the second asks for the same window: held
    req = EvidenceRecord.model_validate_json(a.payload)
    last = max(r.window_start_ns for r in run["records"] if r.bearing == "B1")
    assert req.trigger == "request" and req.window_start_ns == last
    assert run["computed"]["request"] == 1 and run["dropped"] == {}


def test_logged_on_its_channel_and_read_back_equal(run):
    held = sorted(
        (h for hs in run["held"].values() for h in hs),
        key=lambda h: (h.window_start_ns, h.bearing, h.trigger),
    )
    logged = sorted(run["logged"], key=lambda h: (h.window_start_ns, h.bearing, h.trigger))
    assert logged == held and len(logged) >= 3  # B1, B3 at their changes, B1 on request
    files = sorted(run["log_dir"].rglob("*.mcap"))
    seen = {}
    for ch, msg in scan_file(files[0]):
        if ch.topic == evidence_topic("B1"):
            seen["encoding"] = ch.message_encoding
            seen["size"] = len(msg.data)
            seen["end"] = msg.log_time
            seen["start"] = json.loads(msg.data)["window_start_ns"]
    assert seen["encoding"] == "json"
    assert seen["end"] == seen["start"] + 10**9  # log time = window end, as its records
    assert 20_000 < seen["size"] < 200_000


def test_float32_values_read_back_bit_for_bit(run):
    from service.evidence import float32_exact

    rng = np.random.default_rng(0)
    v = (rng.lognormal(0, 6, 4096)).astype(np.float32)
    assert np.array_equal(np.asarray(float32_exact(v), dtype=np.float32), v)


def test_schema_is_a_self_contained_jsonschema():
    from service.storage.evidence_codec import evidence_json_schema

    schema = json.loads(evidence_json_schema())
    assert "$ref" not in json.dumps(schema) and "$defs" not in schema
    ev = schema["properties"]["evidence"]["properties"]
    assert ev["spectrum"]["properties"]["values"]["maxItems"] == 4096
    assert EVIDENCE_SCHEMA_NAME == "clearmon.EvidenceRecord"


def test_bounded_queue_and_samples():
    from schemas.records import BearingHealth, BearingIndicators, IndicatorRecord

    keeper = EvidenceKeeper(MACHINE, "k", keep_windows=2, queue_size=1)  # thread not started
    x = run_signal()[-5120:]
    ind = BearingIndicators(
        msb_se=1, msb_coherence=0.5, bpfo_envelope=1, rms=1, kurtosis=3, crest_factor=2, peak=2
    )

    def window(k):
        keeper.keep_window(WindowReady("acc1", x, T0 + k, 5120.0, 1500.0, 0, 1, k))

    def observe(k, state):
        h = BearingHealth.model_construct(state=state)
        r = IndicatorRecord(
            machine="stream-rig",
            sensor="acc1",
            bearing="B1",
            window_start_ns=T0 + k,
            window_s=1.0,
            rpm=1500.0,
            first_seq=0,
            last_seq=1,
            monitor="k",
            indicators=ind,
        )
        keeper.observe(r.model_copy(update={"health": h}))

    for k in range(3):
        window(k)
    assert sorted(keeper._windows["acc1"]) == [T0 + 1, T0 + 2]  # the oldest was let go
    observe(1, "alarm")  # queued: the one place
    observe(2, "ok")
    window(3)  # window 1 leaves the ring, its job keeps its samples
    observe(3, "watch")  # the queue is full: dropped, counted
    observe(4, "alarm")  # no samples of window 4
    assert keeper.dropped == {"queue_full": 1, "no_samples": 1}
    held = keeper._compute(keeper._jobs.get_nowait())
    assert held is not None and held.record.window_start_ns == T0 + 1
    assert held.record.evidence.diagnosis["fault"] == "outer_race"
    ok, msg = keeper.latest("B1")  # window 4: not held
    assert not ok and "no longer held" in str(msg) and keeper.dropped["no_samples"] == 2
    assert keeper.drain() == [held.record] and keeper.drain() == []


def test_audit_recomputes_every_logged_snapshot_bit_for_bit(run):
    from service.offline.audit import audit

    rep = audit(run["log_dir"])
    assert rep.evidence_logged == len(run["logged"]) >= 3
    assert rep.evidence_compared == rep.evidence_logged and rep.evidence_unverified == 0
    assert rep.evidence_exact == rep.evidence_compared and rep.evidence_mismatches == 0
    assert rep.passed(strict=True), rep.summary()
    assert f"evidence recomputed   {rep.evidence_logged} of {rep.evidence_logged}" in rep.summary()


def test_audit_comparison_finds_one_changed_value(run):
    from service.offline.audit_compare import compare_evidence

    rec = run["logged"][0]
    assert compare_evidence(rec, rec, 1e-9) == ([], True)
    d = rec.model_dump(mode="json")
    v = np.asarray(d["evidence"]["spectrum"]["values"], dtype=np.float32)
    k = int(np.argmax(v))
    v[k] = np.nextafter(v[k], np.float32(np.inf))  # one ulp
    d["evidence"]["spectrum"]["values"] = [float(f"{x:.9g}") for x in v.tolist()]
    one_ulp = EvidenceRecord.model_validate(d)
    bad, exact = compare_evidence(rec, one_ulp, 1e-6)  # one ulp is 6e-8 of the largest value
    assert not exact and bad == []
    bad, exact = compare_evidence(rec, one_ulp, 1e-9)
    assert not exact and bad[0].startswith("spectrum values differ by up to 5.9")
    d = rec.model_dump(mode="json")
    d["evidence"]["markers"][0]["frequency_hz"] += 0.001
    bad, exact = compare_evidence(rec, EvidenceRecord.model_validate(d), 1e-9)
    assert not exact and bad and bad[0].startswith("evidence.markers differs")
