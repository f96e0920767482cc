"""Bearing health in the monitor's logs: every file starts with the health state, the audit
recomputes every logged health answer from it, and a restarted monitor resumes it.

The monitor's own core (:class:`service.monitor.MonitorCore`, no network) writes through
:class:`service.storage.logger.McapLogger`, as the running monitor does.
"""

from __future__ import annotations

import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from schemas.frames import encode_frame
from schemas.machine import load_machine, machine_from_dict, machine_to_toml
from schemas.records import HealthReset
from service.health import META_HEALTH, META_HEALTH_RESET
from service.monitor import MonitorCore, resume_health
from service.offline.audit import audit
from service.storage.logger import McapLogger
from service.storage.reader import iter_records, read_metadata

T0 = 1_700_000_000 * 10**9
FS = 25600.0
N = 2560  # one FEMTO snapshot: 0.1 s, one window per frame


def machine(baseline: int = 10):
    """FEMTO's two-sensor bench with a short baseline (quick tests)."""
    d = tomllib.loads(machine_to_toml(load_machine("femto")))
    d["health"].update(baseline_windows=baseline, confirm=2, clear=3)
    return machine_from_dict(d)


def frames(m, n: int, grow_from: int, seed: int = 1):
    """Frames of both sensors: Gaussian noise whose level grows x1.05 per frame after
    ``grow_from`` (a bearing wearing out), one snapshot every 10 s."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        level = 0.5 * 1.05 ** max(0, i - grow_from)
        for s in m.sensors:
            x = (level * rng.standard_normal(N)).astype(np.float32)
            yield encode_frame(
                m.machine,
                s.id,
                seq=i,
                start_ns=T0 + i * 10 * 10**9,
                sample_rate_hz=FS,
                samples=x,
                unit="g",
                rpm=1800.0,
            )


def run_core(m, log_dir: Path, n: int, grow_from: int, reset_at: int | None = None, **kw):
    core = MonitorCore(m, "health-test")
    recs = []
    with McapLogger(
        log_dir,
        m,
        core.params(),
        monitor_id="health-test",
        extra_metadata=lambda: {META_HEALTH: core.health.header_metadata()},
        **kw,
    ) as lg:
        core.on_reset = lambda req: lg.write_event(META_HEALTH_RESET, {"by": req.by})
        for i, raw in enumerate(frames(m, n, grow_from)):
            if reset_at is not None and i == 2 * reset_at:
                reply = core.request_reset(
                    HealthReset(
                        machine=m.machine,
                        bearing="bearing",
                        by="tester",
                        reason="bearing replaced",
                        requested_ns=T0,
                    )
                )
                assert reply.applied
            frame, out = core.handle(raw, None, now=time.monotonic())
            lg.write_frame(raw, frame)
            for r in out:
                lg.write_record(r)
                recs.append(r)
        for r in core.close():
            lg.write_record(r)
            recs.append(r)
    return core, recs


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    m = machine()
    d = tmp_path_factory.mktemp("health")
    core, recs = run_core(m, d, n=60, grow_from=30, rotate_bytes=300_000)
    return m, d, core, recs


def test_every_record_of_a_window_carries_the_same_fused_health(logged):
    _m, _d, _core, recs = logged
    assert len(recs) == 2 * 60
    by_window: dict[int, list] = {}
    for r in recs:
        by_window.setdefault(r.window_start_ns, []).append(r)
    assert all(len(v) == 2 for v in by_window.values())
    for v in by_window.values():
        assert v[0].health == v[1].health and {r.sensor for r in v} == {"horiz", "vert"}
    states = [v[0].health.state for _, v in sorted(by_window.items())]
    # learning for the baseline's 10 windows, then ok on the flat noise, then up with wear
    assert states[:10] == ["learning"] * 10 and states[10:30] == ["ok"] * 20
    assert states[-1] == "alarm"
    h = sorted(by_window.items())[-1][1][0].health
    assert h.rul_s is not None and h.rul_low_s <= h.rul_s <= h.rul_high_s
    assert h.onset_s is not None and 300.0 <= h.onset_s < 590.0  # after the wear starts


def test_files_start_with_the_state_and_the_audit_reproduces_every_answer(logged):
    _m, d, _core, recs = logged
    files = sorted((d / "femto").glob("*.mcap"))
    assert len(files) >= 2  # rotated: the later files start mid-run
    for f in files:
        assert META_HEALTH in read_metadata(f)
    rep = audit(d)
    assert rep.health_compared == len(recs)
    assert rep.health_exact == len(recs) and rep.health_mismatches == 0
    assert rep.passed(strict=True)
    # each file alone: its starting state and its own records suffice
    for f in files:
        one = audit(f)
        assert one.health_mismatches == 0
        assert one.health_compared == sum(1 for _ in iter_records(f))


def test_a_tampered_health_answer_fails_the_audit(tmp_path):
    m = machine()
    core = MonitorCore(m, "health-test")
    with McapLogger(
        tmp_path,
        m,
        core.params(),
        extra_metadata=lambda: {META_HEALTH: core.health.header_metadata()},
    ) as lg:
        for i, raw in enumerate(frames(m, 20, grow_from=100)):
            frame, out = core.handle(raw, None, now=time.monotonic())
            lg.write_frame(raw, frame)
            for r in out:
                if i == 31 and r.health is not None:  # window 15: out with its second frame
                    r = r.model_copy(
                        update={"health": r.health.model_copy(update={"state": "alarm"})}
                    )
                lg.write_record(r)
    rep = audit(tmp_path)
    assert rep.health_mismatches == 2 and not rep.passed()
    assert "HEALTH MISMATCH" in rep.summary()


def test_a_restarted_monitor_resumes_the_same_state(logged):
    m, d, core, _recs = logged
    resumed = resume_health(d, m)
    assert resumed is not None
    assert resumed.header()["state"] == core.health.header()["state"]


def test_resume_refuses_another_health_configuration(logged):
    _m, d, _core, _recs = logged
    other = machine(baseline=20)
    assert resume_health(d, other) is None


def test_a_reset_restarts_the_baseline_and_is_logged(tmp_path):
    m = machine()
    _core, recs = run_core(m, tmp_path, n=40, grow_from=100, reset_at=25)
    states = [r.health.state for r in recs if r.sensor == "horiz"]
    assert states[10:25] == ["ok"] * 15
    assert states[25:35] == ["learning"] * 10 and states[35] == "ok"
    ages = [r.health.age_s for r in recs if r.sensor == "horiz"]
    assert ages[24] == 240.0 and ages[25] == 0.0  # the new bearing's age starts again
    files = sorted((tmp_path / "femto").glob("*.mcap"))
    metas = [read_metadata(f) for f in files]
    resets = [mm[META_HEALTH_RESET] for mm in metas if META_HEALTH_RESET in mm]
    assert resets == [{"by": "tester"}]
    assert audit(tmp_path).health_mismatches == 0


def test_bad_reset_requests_are_refused():
    core = MonitorCore(machine(), "health-test")
    reply = core.request_reset(
        HealthReset(machine="femto", bearing="nope", by="x", reason="y", requested_ns=0)
    )
    assert not reply.applied and "nope" in reply.message


def test_the_running_monitor_answers_a_reset_query(tmp_path):
    from _fixtures import MACHINE
    from _util import free_port

    from schemas import keys
    from schemas.records import HealthResetReply
    from service.monitor import Monitor, MonitorSettings
    from service.zenoh_io import loopback_options, open_node

    port = free_port()
    settings = MonitorSettings(monitor_id="r1", log_dir=tmp_path, allow_reset=True)
    with (
        Monitor(MACHINE, loopback_options(port, serve=True), settings) as mon,
        open_node(loopback_options(port, serve=False)) as client,
    ):
        req = HealthReset(
            machine="stream-rig", bearing="B1", by="planner", reason="replaced", requested_ns=1
        )
        (ok,) = client.get(keys.health_reset("stream-rig"), payload=req.model_dump_json().encode())
        assert ok.ok
        reply = HealthResetReply.model_validate_json(ok.payload)
        assert reply.applied and reply.monitor == "r1" and reply.bearing == "B1"
        assert mon.core.pipeline.pending_resets == [req]
        (bad,) = client.get(keys.health_reset("stream-rig"), payload=b"{}")
        assert not bad.ok and b"bad health reset" in bad.payload
        (none,) = client.get(keys.health_reset("stream-rig"))
        assert not none.ok and b"needs a HealthReset" in none.payload
