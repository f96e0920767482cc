"""Table 11 on small synthesized runs: what holds, measured (``docs/synth.md``, "Table 11,
re-evaluated").

The full 838-record tables are in ``docs/synth.md`` (commands there). These 120-record
versions (seed 0) keep the measured ordering with margin; each bound is stated beside the
value measured at 120 and at 838 records. They assert the negative findings as well: that the
published advantage of MSB-SE comes from the gear wear of the default synthesis.
"""

from __future__ import annotations

import pytest

from schemas.machine import load_machine
from simulator.evaluate import evaluate_dataset
from simulator.synth import SynthParams, synthesize

M = load_machine("huddersfield-2stage")
N = 120
FAIR = {"gear_wear_end": 0.0, "noise_level_m_s2": 1.6, "phases": "shared"}


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    out = {}
    variants = {
        "default": SynthParams(),
        "gear_wear_0": SynthParams(gear_wear_end=0.0),
        "fair": SynthParams(**FAIR, control_bearings=("B6",), replace_bearing="B5"),
        "own": SynthParams(**FAIR, signature="own"),
    }
    for name, p in variants.items():
        d = tmp_path_factory.mktemp(name)
        synthesize(M, d, N, seed=0, params=p)
        out[name] = evaluate_dataset(d, M)
    return out


def rho(t, b, ind="msb_se", key="spearman_clearance"):
    return t[b][ind][key]


class TestDefaultIsDrivenByGearWear:
    def test_default_shows_the_published_ordering(self, tables):
        # 120 records: MSB-SE 0.42-0.74 against envelope 0.11-0.59 (838: 0.51-0.78, 0.20-0.65)
        t = tables["default"]
        for b in ("B1", "B2", "B3", "B4", "B5", "B6"):
            assert rho(t, b) > rho(t, b, "bpfo_envelope") + 0.1
            assert rho(t, b) > 0.35

    def test_without_gear_wear_msb_se_no_longer_follows_the_clearance(self, tables):
        # Same seed, gear wear 0 and nothing else changed: MSB-SE rho(c) falls to -0.23..0.09
        # (838 records: -0.06..0.25), by >= 0.5 on every bearing.
        d, g = tables["default"], tables["gear_wear_0"]
        for b in ("B1", "B2", "B3", "B4", "B5", "B6"):
            assert abs(rho(g, b)) < 0.3
            assert rho(d, b) - rho(g, b) > 0.5


class TestFairSynthesis:
    """Gear wear 0, fixed noise, shared phases, B6 control, B5 replaced half-way."""

    def test_fair_envelope_beats_msb_se_on_b1_b2(self, tables):
        # 120 records: envelope without the 2 BPFO harmonic on f_m1 - f_m4 0.61, MSB-SE
        # 0.15-0.18 (838 records without control/replacement: 0.68 against 0.33)
        t = tables["fair"]
        for b in ("B1", "B2"):
            assert rho(t, b, "bpfo_envelope_fair") > rho(t, b) + 0.25
        assert t["_meta"]["envelope_left_out"]["B1"] == [2]

    def test_msb_se_does_not_follow_the_clearance_on_b3_to_b5(self, tables):
        # 120 records: -0.07..0.02 (838 records: -0.11..0.00)
        t = tables["fair"]
        for b in ("B3", "B4", "B5"):
            assert abs(rho(t, b)) < 0.3

    def test_control_bearing_reads_flat(self, tables):
        # B6's clearance is constant: |Spearman with time| of MSB-SE 0.01 (envelope 0.08)
        t = tables["fair"]
        assert t["_meta"]["roles"]["B6"] == "control"
        assert rho(t, "B6") is None  # no correlation with a constant
        assert abs(rho(t, "B6", key="spearman_time")) < 0.2
        assert abs(rho(t, "B6", "bpfo_envelope", "spearman_time")) < 0.2

    def test_replacement_does_not_show_in_msb_se(self, tables):
        # A new C3 clearance after a worn one: the borrowed signature is not monotone in
        # clearance (docs/synth.md), and MSB-SE's median changes by 1.01x at the replacement.
        r = tables["fair"]["_meta"]["replacement_ratio"]["B5"]
        assert 0.8 < r["msb_se"] < 1.25


class TestOwnSignatures:
    """Gear wear 0, fixed noise, shared phases, each bearing's signature from the coupled model."""

    def test_b3_b4_follow_the_clearance_in_both(self, tables):
        # Their coupled-model sidebands grow over 15-35 um: rho(c) MSB-SE 0.74, envelope 0.79
        # at 120 records (838: 0.74 and 0.50)
        t = tables["own"]
        for b in ("B3", "B4"):
            assert rho(t, b) > 0.45 and rho(t, b, "bpfo_envelope") > 0.45

    def test_msb_se_does_not_follow_b1_b2_b5_b6(self, tables):
        # 120 records: -0.15, -0.12, 0.01, -0.06 (838: -0.19, -0.20, 0.01, 0.01)
        t = tables["own"]
        for b in ("B1", "B2", "B5", "B6"):
            assert abs(rho(t, b)) < 0.3
