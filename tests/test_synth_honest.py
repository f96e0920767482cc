"""The synthesis without confounders: fixed noise, shared phases, slip, speed wander, control
and replaced bearings, and the fields that record them (``docs/synth.md``, "The honest
variant")."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from clearmon.cli import main
from schemas.dataset import read_manifest
from schemas.machine import load_machine
from simulator.signature import load_signature
from simulator.synth import (
    HONEST,
    SynthParams,
    c3_range_um,
    read_ground_truth,
    record_state,
    run_offsets,
    speed_profile,
    synth_record,
    synthesize,
)

FS = 12800.0
M = load_machine("huddersfield-2stage")
SIG = load_signature()
CLEAR = {b.id: b.clearance_um * 1e-6 for b in M.bearings}
QUIET = {"process_noise": 0.0, "measurement_noise": 0.0, "amp_scatter": 0.0}


def record(p: SynthParams, seed: int = 1, wear: float = 0.0, clear=None) -> np.ndarray:
    """One record with the shared phase model, its state drawn as synthesize() draws it."""
    rng = np.random.default_rng(seed)
    off = run_offsets(M, rng)
    st = record_state(M, p, rng, off)
    return synth_record(M, clear or CLEAR, wear, M.reference_speed_rpm, p, FS, rng, SIG, st)


def line(x: np.ndarray, f_hz: float) -> complex:
    """Complex amplitude of the record's bin nearest f_hz (lines sit on bins)."""
    return complex(np.fft.rfft(x)[round(f_hz * x.size / FS)] * 2 / x.size)


class TestSharedPhases:
    def test_one_cage_angle_for_all_carriers_of_a_bearing(self):
        # Upper / lower sideband of one bearing on carrier k: (|U|/|L|) exp(2 i h beta), the
        # same angle beta on every carrier (the path response is real, so adds no phase).
        p = SynthParams(phases="shared", **QUIET)
        x = record(p)
        fm = M.frequencies().meshes_hz["g34"]  # B6's carriers g34 and g56 (same frequency)
        fb = M.frequencies().bearings["B6"].bpfo_hz
        two_beta = [np.angle(line(x, k * fm + fb) / line(x, k * fm - fb)) for k in (1, 2, 3)]
        spread = np.angle(np.exp(1j * (np.array(two_beta) - two_beta[0])))
        np.testing.assert_allclose(spread, 0.0, atol=1e-9)

    def test_independent_phases_give_each_carrier_its_own_cage(self):
        # The first published model: the same quantity scatters over the carriers.
        p = SynthParams(**QUIET)
        rng = np.random.default_rng(1)
        x = synth_record(M, CLEAR, 0.0, M.reference_speed_rpm, p, FS, rng, SIG)
        fm = M.frequencies().meshes_hz["g34"]
        fb = M.frequencies().bearings["B6"].bpfo_hz
        two_beta = [np.angle(line(x, k * fm + fb) / line(x, k * fm - fb)) for k in (1, 2, 3)]
        assert np.ptp(np.unwrap(two_beta)) > 0.1

    def test_equal_mesh_lines_keep_their_relative_phase(self):
        # g34 and g56 both mesh at 200.13 Hz: their sum has the same amplitude in every record
        # of a run (tooth phasing is fixed), not |0.8 - 0.6| .. 0.8 + 0.6 at random.
        p = SynthParams(phases="shared", **QUIET)
        fm = M.frequencies().meshes_hz["g34"]
        rng = np.random.default_rng(5)
        off = run_offsets(M, rng)
        amps = []
        for _ in range(4):
            st = record_state(M, p, rng, off)
            x = synth_record(M, CLEAR, 0.0, M.reference_speed_rpm, p, FS, rng, SIG, st)
            amps.append(abs(line(x, fm)))
        assert np.ptp(amps) < 1e-9 * max(amps)
        assert 0.2 * 0.99 < amps[0] < 1.4 * 1.01  # |0.8 e^ia + 0.6 e^ib| times the path gain


class TestNoiseAndWear:
    def test_fixed_noise_does_not_follow_the_signal(self):
        # Same seed, noise on minus noise off = the noise; with a fixed level it is the same
        # sample for sample whether the mesh is 1x or 3x as strong; relative noise scales 3x.
        base = SynthParams(phases="shared", noise_level_m_s2=1.6)
        loud = replace(
            base, mesh_amp={k: tuple(3 * a for a in v) for k, v in base.mesh_amp.items()}
        )
        quiet = {"process_noise": 0.0, "measurement_noise": 0.0}
        n1 = record(base) - record(replace(base, **quiet))
        n3 = record(loud) - record(replace(loud, **quiet))
        np.testing.assert_allclose(n1, n3, atol=1e-9)
        # RMS of process (0.5 L, through the path) plus white measurement noise (1.0 L)
        assert np.sqrt(np.mean(n1**2)) == pytest.approx(1.6 * np.sqrt(1.25), rel=0.01)
        rel = SynthParams(phases="shared")
        loud_rel = replace(rel, mesh_amp=loud.mesh_amp)
        r1 = record(rel) - record(replace(rel, **quiet))
        r3 = record(loud_rel) - record(replace(loud_rel, **quiet))
        assert np.sqrt(np.mean(r3**2)) / np.sqrt(np.mean(r1**2)) == pytest.approx(3.0, rel=0.02)

    def test_gear_wear_zero_keeps_the_mesh_constant(self, tmp_path):
        p = SynthParams(record_s=1.0, gear_wear_end=0.0)
        man = synthesize(M, tmp_path, 5, seed=0, params=p)
        assert [r.gear_wear for r in man.records] == [0.0] * 5
        a = SynthParams(phases="shared", **QUIET)
        x0 = record(a, wear=0.0)
        x1 = record(replace(a, gear_wear_gain=0.0), wear=1.0)
        fm = M.frequencies().meshes_hz["g12"]
        assert abs(line(x1, fm)) == pytest.approx(abs(line(x0, fm)), rel=1e-12)
        assert abs(line(record(a, wear=1.0), fm)) == pytest.approx(1.6 * abs(line(x0, fm)))


class TestSlipAndWander:
    def test_slip_moves_the_sidebands_by_the_drawn_slip(self):
        p = SynthParams(phases="shared", slip=0.0125, **QUIET)
        rng = np.random.default_rng(2)
        off = run_offsets(M, rng)
        st = record_state(M, p, rng, off)
        assert 0.5 * 0.0125 <= st.slip["B6"] <= 1.5 * 0.0125
        x = synth_record(M, CLEAR, 0.0, M.reference_speed_rpm, p, FS, rng, SIG, st)
        fm = M.frequencies().meshes_hz["g34"]
        fb = M.frequencies().bearings["B6"].bpfo_hz
        X = np.abs(np.fft.rfft(x))
        df = FS / x.size
        k_lo, k_hi = round((fm + 0.95 * fb) / df), round((fm + 1.01 * fb) / df)
        peak = (k_lo + int(np.argmax(X[k_lo : k_hi + 1]))) * df
        assert peak == pytest.approx(fm + fb * (1 - st.slip["B6"]), abs=df)
        assert abs(peak - (fm + fb)) > 2 * df  # outside the kinematic line

    def test_speed_profile_statistics(self):
        e = speed_profile(256000, FS, 5e-4, 5.0, np.random.default_rng(0))
        assert abs(e.mean()) < 1e-12
        assert np.sqrt(np.mean(e**2)) == pytest.approx(5e-4, rel=1e-9)
        # slow: the sample-to-sample change is far below the level
        assert np.abs(np.diff(e)).max() < 1e-3 * 5e-4 * 10

    def test_no_wander_and_vanishing_wander_agree(self):
        # The angle-domain path (oversampled, resampled) equals the direct one at zero wander.
        p = SynthParams(phases="shared", **QUIET)
        a = record(p)
        b = record(replace(p, speed_wander=1e-12))
        assert np.max(np.abs(a - b)) < 1e-5 * np.std(a)

    def test_wander_spreads_the_third_mesh_harmonic(self):
        # 0.05 % RMS on 2540 Hz is ~1.3 Hz (26 bins of 20 s): the line's peak bin loses most.
        p = SynthParams(phases="shared", **QUIET)
        f3 = 3 * M.frequencies().meshes_hz["g12"]
        steady = abs(line(record(p), f3))
        wander = abs(line(record(replace(p, speed_wander=5e-4)), f3))
        assert wander < 0.5 * steady


class TestControlAndReplacement:
    def test_roles_ground_truth_and_manifest(self, tmp_path):
        p = SynthParams(record_s=1.0, control_bearings=("B6",), replace_bearing="B5")
        man = synthesize(M, tmp_path, 40, seed=3, params=p)
        c6 = [r.clearance_m["B6"] for r in man.records]
        assert c6 == [18e-6] * 40  # the preset's start, held
        c5 = np.array([r.clearance_m["B5"] for r in man.records]) * 1e6
        i0 = 20
        assert np.all(np.diff(c5[:i0]) >= 0) and np.all(np.diff(c5[i0:]) >= 0)
        lo, hi = c3_range_um("6207 C3")
        assert lo <= c5[i0] <= hi
        gt = read_ground_truth(tmp_path)
        assert gt["unit"] == "um" and gt["control_bearings"] == ["B6"]
        assert gt["replacements"] == [{"bearing": "B5", "record": i0}]
        assert gt["bearings"] == {
            "B1": "wearing",
            "B2": "wearing",
            "B3": "wearing",
            "B4": "wearing",
            "B5": "replaced",
            "B6": "control",
        }
        for r, t in zip(man.records, gt["records"], strict=True):
            assert t["file"] == r.file
            for b, c in r.clearance_m.items():
                assert t["clearance_um"][b] == pytest.approx(c * 1e6, abs=1e-6)
        gen = read_manifest(tmp_path).generator
        assert gen["control_bearings"] == ["B6"] and gen["ground_truth"] == "ground_truth.json"
        assert gen["replacements"] == [{"bearing": "B5", "record": i0}]

    def test_invalid_settings_name_the_rule(self, tmp_path):
        with pytest.raises(ValueError, match="slip needs phases='shared'"):
            SynthParams(slip=0.01)
        with pytest.raises(ValueError, match="no bearing 'B9'"):
            synthesize(M, tmp_path, 2, params=SynthParams(control_bearings=("B9",)))
        with pytest.raises(ValueError, match="both control and replaced"):
            synthesize(
                M, tmp_path, 2, params=SynthParams(control_bearings=("B5",), replace_bearing="B5")
            )
        with pytest.raises(ValueError, match="replace_at"):
            SynthParams(replace_at=1.0)


class TestCli:
    def test_flags_reach_the_manifest(self, tmp_path):
        out = tmp_path / "ds"
        args = ["synth", "--records", "3", "--out", str(out), "--record-s", "1"]
        extra = ["--honest", "--noise-level", "2.0", "--control-bearing", "B4"]
        assert main(args + extra) == 0
        par = read_manifest(out).generator["params"]
        assert par["noise_level_m_s2"] == 2.0  # the flag overrides the preset
        assert par["control_bearings"] == ["B4"]
        for k in ("gear_wear_end", "phases", "slip", "speed_wander", "replace_bearing"):
            assert par[k] == (list(HONEST[k]) if isinstance(HONEST[k], tuple) else HONEST[k])
        gt = json.loads((out / "ground_truth.json").read_text())
        assert gt["control_bearings"] == ["B4"] and set(gt["records"][0]["slip"]) == set(CLEAR)

    def test_bad_flags_exit_2(self, tmp_path, capsys):
        out = str(tmp_path / "ds")
        assert main(["synth", "--records", "2", "--out", out, "--slip", "0.5"]) == 2
        assert "slip must be < 0.2" in capsys.readouterr().err
        assert main(["synth", "--records", "2", "--out", out, "--control-bearing", "X"]) == 2
        assert "no bearing 'X'" in capsys.readouterr().err
