"""Machine configuration: validation rules, presets, characteristic frequencies.

Literature values: the paper's Tables 5, 6, 7, 9, 10; CWRU Bearing Data Center fault
multipliers (BPFO 3.5848, BPFI 5.4152, FTF 0.39828, 2 x BSF 4.7135 x f_r).
"""

from __future__ import annotations

import copy

import pytest

from schemas.errors import ConfigError
from schemas.kinematics import bearing_orders
from schemas.machine import PRESETS, load_machine, machine_from_dict, machine_to_toml

BASE = {
    "machine": "demo-rig",
    "reference_speed_rpm": 1500,
    "reference_shaft": "in",
    "stages": [
        {
            "id": "s1",
            "driver_shaft": "in",
            "driven_shaft": "out",
            "driver_teeth": 25,
            "driven_teeth": 53,
        }
    ],
    "bearings": [
        {
            "id": "B1",
            "shaft": "in",
            "designation": "6205",
            "n_balls": 9,
            "ball_diameter_mm": 7.90,
            "pitch_diameter_mm": 38.5,
            "contact_angle_deg": 0.0,
            "carrier_stages": ["s1"],
        }
    ],
    "sensors": [{"id": "acc1", "sample_rate_hz": 20480, "bearings": ["B1"]}],
    "indicator": {
        "window_s": 10.0,
        "hop_s": 10.0,
        "segment_s": 1.0,
        "overlap": 0.5,
        "fault_harmonics": 3,
        "carrier_harmonics": 3,
    },
}


def rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


def broken(**edits):
    d = copy.deepcopy(BASE)
    for path, value in edits.items():
        node = d
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[int(k)] if k.isdigit() else node[k]
        last = keys[-1]
        if value is ...:
            del node[last]
        else:
            node[int(last) if last.isdigit() else last] = value
    return d


class TestValidation:
    def test_issue_example_is_valid(self):
        m = machine_from_dict(BASE, "demo.toml")
        assert m.machine == "demo-rig"
        assert m.shaft_ratios()["out"] == pytest.approx(25 / 53)

    @pytest.mark.parametrize(
        ("edit", "field", "rule"),
        [
            ({"machine": "Demo Rig"}, "machine", "pattern"),
            ({"bearings__0__shaft": "nowhere"}, "(top level)", "unknown shaft 'nowhere'"),
            ({"bearings__0__carrier_stages": ["s9"]}, "(top level)", "unknown carrier stage"),
            ({"sensors__0__bearings": ["B9"]}, "(top level)", "unknown bearing 'B9'"),
            ({"bearings__0__n_balls": 0}, "bearings[0](B1).n_balls", "greater than 0"),
            ({"bearings__0__ball_diameter_mm": -1}, "ball_diameter_mm", "greater than 0"),
            ({"stages__0__driver_teeth": 0}, "stages[0](s1).driver_teeth", "greater than 0"),
            ({"bearings__0__pitch_diameter_mm": 7.0}, "bearings[0](B1)", "must exceed"),
            ({"indicator__segment_s": 20.0}, "(top level)", "windows shorter than segments"),
            ({"sensors__0__sample_rate_hz": 2000}, "(top level)", "above the Nyquist"),
            ({"sensors__0__sample_rate_hz": 0}, "sample_rate_hz", "greater than 0"),
            ({"reference_shaft": "other"}, "(top level)", "not connected"),
            ({"bearings__0__colour": "red"}, "bearings[0](B1).colour", "Extra inputs"),
            ({"indicator__hop_s": 20.0}, "(top level)", "hop_s"),
        ],
    )
    def test_rule_is_named(self, edit, field, rule):
        with pytest.raises(ConfigError) as e:
            machine_from_dict(broken(**edit), "rig.toml")
        text = str(e.value)
        assert "rig.toml" in text
        assert field in text
        assert rule in text

    def test_cycle_and_conflict(self):
        d = copy.deepcopy(BASE)
        d["stages"].append(
            {
                "id": "s2",
                "driver_shaft": "out",
                "driven_shaft": "in",
                "driver_teeth": 53,
                "driven_teeth": 25,
            }
        )
        with pytest.raises(ConfigError, match="cycle"):
            machine_from_dict(d)
        d["stages"][1]["driven_teeth"] = 20
        with pytest.raises(ConfigError, match="conflicting speed paths"):
            machine_from_dict(d)

    def test_fault_orders_instead_of_geometry(self):
        d = copy.deepcopy(BASE)
        b = d["bearings"][0]
        for k in ("n_balls", "ball_diameter_mm", "pitch_diameter_mm"):
            del b[k]
        b["bpfo_order"] = 3.5
        m = machine_from_dict(d)
        assert m.frequencies().bearings["B1"].bpfo_hz == pytest.approx(87.5)
        del b["bpfo_order"]
        with pytest.raises(ConfigError, match="bpfo_order"):
            machine_from_dict(d)

    def test_partial_geometry_rejected(self):
        with pytest.raises(ConfigError, match="geometry needs all"):
            machine_from_dict(broken(bearings__0__n_balls=...))

    def test_file_errors(self, tmp_path):
        with pytest.raises(ConfigError, match="no such file"):
            load_machine(tmp_path / "none.toml")
        bad = tmp_path / "bad.toml"
        bad.write_text("machine = [")
        with pytest.raises(ConfigError, match="not valid TOML"):
            load_machine(bad)

    def test_toml_round_trip(self, tmp_path):
        for name in PRESETS:
            m = load_machine(name)
            p = tmp_path / f"{name}.toml"
            p.write_text(machine_to_toml(m))
            assert load_machine(p) == m


class TestFrequencies:
    def test_paper_tables_5_and_6(self):
        f = load_machine("paper-spur").frequencies()
        assert f.meshes_hz["s1"] == pytest.approx(625.0)
        for k, v in ((2, 1250.0), (3, 1875.0)):
            assert k * f.meshes_hz["s1"] == pytest.approx(v)
        shaft_i = f.bearings["B1"]
        shaft_ii = f.bearings["B3"]
        table6 = [  # (ours, paper) pairs, paper Table 6
            (shaft_i.shaft_hz, 25.0),
            (shaft_i.bpfo_hz, 89.42),
            (shaft_i.bpfi_hz, 135.58),
            (shaft_i.ftf_hz, 9.94),
            (shaft_i.bsf_hz, 58.35),
            (shaft_ii.shaft_hz, 11.79),
            (shaft_ii.bpfo_hz, 42.18),
            (shaft_ii.bpfi_hz, 63.95),
            (shaft_ii.ftf_hz, 4.69),
            (shaft_ii.bsf_hz, 27.52),
        ]
        for ours, paper in table6:
            assert rel(ours, paper) < 1e-3, (ours, paper)
        assert f.shafts_hz["out"] * 60 == pytest.approx(707.55, rel=1e-4)

    def test_table_1_pitch_diameter_gives_the_wrong_bpfo(self):
        # NOTES.md: 46.96 mm gives BPFO 93.57 Hz, not Table 6's 89.42 Hz.
        assert bearing_orders(9, 7.90e-3, 46.96e-3).bpfo * 25 == pytest.approx(93.57, abs=0.01)

    @pytest.mark.parametrize(
        ("rpm", "fr1", "fr2", "fr3", "fm1", "fm2", "bpfo"),
        [
            (700, 11.67, 6.88, 3.25, 268.33, 172.01, 24.65),
            (900, 15.0, 8.85, 4.17, 345.0, 221.15, 31.69),
            (1100, 18.33, 10.81, 5.10, 421.67, 270.30, 38.74),
        ],
    )
    def test_paper_table_7(self, rpm, fr1, fr2, fr3, fm1, fm2, bpfo):
        # Two-stage reducer of Sec. 2.4: teeth 23/39 and 25/53 follow from Table 7, and the
        # 6205 on shaft 2 has the CWRU geometry (0.3126 in balls on a 1.537 in pitch).
        d = {
            "machine": "table7",
            "reference_speed_rpm": rpm,
            "reference_shaft": "1",
            "stages": [
                {
                    "id": "a",
                    "driver_shaft": "1",
                    "driven_shaft": "2",
                    "driver_teeth": 23,
                    "driven_teeth": 39,
                },
                {
                    "id": "b",
                    "driver_shaft": "2",
                    "driven_shaft": "3",
                    "driver_teeth": 25,
                    "driven_teeth": 53,
                },
            ],
            "bearings": [
                {
                    "id": "B",
                    "shaft": "2",
                    "n_balls": 9,
                    "ball_diameter_mm": 7.94004,
                    "pitch_diameter_mm": 39.0398,
                }
            ],
            "sensors": [{"id": "s", "sample_rate_hz": 10240}],
        }
        f = machine_from_dict(d).frequencies()
        # Table 7 prints two decimals: 0.1 % or the rounding of the last digit.
        for ours, paper in [
            (f.shafts_hz["1"], fr1),
            (f.shafts_hz["2"], fr2),
            (f.shafts_hz["3"], fr3),
            (f.meshes_hz["a"], fm1),
            (f.meshes_hz["b"], fm2),
            (f.bearings["B"].bpfo_hz, bpfo),
        ]:
            assert abs(ours - paper) <= max(1e-3 * paper, 0.006), (ours, paper)
        if rpm == 700:  # "shaft 2, 412.82 rpm" in the text of Sec. 2.4
            assert f.shafts_hz["2"] * 60 == pytest.approx(412.82, abs=0.01)

    def test_paper_table_9(self):
        f = load_machine("huddersfield-2stage").frequencies()
        s, m = f.shafts_hz, f.meshes_hz
        table9 = [
            (s["sh1"], 17.28),
            (s["sh2"], 15.39),
            (s["sh3"], 3.39),
            (s["sh4"], 15.39),
            (s["sh5"], 12.48),
            (m["g12"], 846.72),
            (m["g34"], 200.07),
            (m["g56"], 200.07),
            (m["g78"], 723.33),
        ]
        for ours, paper in table9:
            assert rel(ours, paper) < 1e-3 or abs(ours - paper) < 0.006, (ours, paper)

    def test_paper_table_10(self):
        b = load_machine("huddersfield-2stage").frequencies().bearings
        # Geometry reproduces B1 and B2 (and the paper value of B3/B4 is kept as an order)
        # to 0.1 %; B6 to 0.2 % and B5 to 0.8 %: Table 10 prints 12.0 where
        # 3.565 x 3.392 Hz = 12.09 Hz, consistent with its rounding of f_r3.
        assert rel(b["B1"].bpfo_hz, 61.6) < 1e-3
        assert rel(b["B2"].bpfo_hz, 61.6) < 1e-3
        assert rel(b["B3"].bpfo_hz, 39.6) < 1e-3
        assert rel(b["B4"].bpfo_hz, 39.6) < 1e-3
        assert rel(b["B6"].bpfo_hz, 10.4) < 2e-3
        assert rel(b["B5"].bpfo_hz, 12.0) < 8e-3

    def test_cwru_multipliers(self):
        m = load_machine("cwru-de")
        o = m.bearing("DE").orders()
        assert o.bpfo == pytest.approx(3.5848, abs=1e-4)
        assert o.bpfi == pytest.approx(5.4152, abs=1e-4)
        assert o.ftf == pytest.approx(0.39828, abs=1e-4)
        assert 2 * o.bsf == pytest.approx(4.7135, abs=2e-4)
        assert o.bpfo * 1796 / 60 == pytest.approx(107.3, abs=0.05)

    def test_rig_presets(self):
        assert load_machine("femto").frequencies().bearings["bearing"].bpfo_hz == pytest.approx(
            168.3, abs=0.1
        )
        assert load_machine("ims").frequencies().bearings["B1"].bpfo_hz == pytest.approx(
            236.4, abs=0.1
        )

    def test_speed_scales_everything(self):
        m = load_machine("paper-spur")
        f = m.frequencies(750)
        assert f.meshes_hz["s1"] == pytest.approx(312.5)
        assert f.bearings["B1"].bpfo_hz == pytest.approx(89.416 / 2, rel=1e-4)

    def test_carrier_defaults(self):
        m = load_machine("huddersfield-2stage")
        assert m.carrier_stage_ids("B3") == ["g12", "g34"]
        assert m.carrier_frequencies_hz("B5") == pytest.approx([200.1278], rel=1e-4)
