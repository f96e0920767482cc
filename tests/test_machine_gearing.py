"""Per-stage tooth geometry and the ``[physics]`` section of a machine: validation, the TOML
round trip, and what the physics model makes of them (the TVMS of a stage).

Analytic expectations: a stage's TVMS with ``helix_angle_deg = 0`` is the spur TVMS; with a
helix it is the mean of the spur TVMS over the face's staggered slices (Wan et al., Mech.
Mach. Theory 92 (2015) 447-463), here chosen so that every slice's shift is a whole number of
table points, which makes the prediction an exact roll of the spur table; every compliance of
the energy method is proportional to 1 / face width.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
from dataclasses import replace

import numpy as np
import pytest

from clearmon.cli import main
from schemas.errors import ConfigError
from schemas.machine import load_machine, machine_from_dict, machine_to_toml
from simulator.machine_model import PINION_REF, stage_model, support_params, train_model
from simulator.physics import GearboxParams
from simulator.physics.mesh_stiffness import mesh_geometry, mesh_stiffness_table

RIG = load_machine("huddersfield-2stage")
#: The rig as a plain dict (what a TOML file parses to), to edit per test.
RIG_DICT = tomllib.loads(machine_to_toml(RIG))

BASE = {
    "machine": "demo-rig",
    "reference_speed_rpm": 1500,
    "reference_shaft": "in",
    "stages": [
        {"id": "s1", "driver_shaft": "in", "driven_shaft": "out", "driver_teeth": 25,
         "driven_teeth": 53},
    ],
    "bearings": [
        {"id": "B1", "shaft": "in", "n_balls": 9, "ball_diameter_mm": 7.9,
         "pitch_diameter_mm": 38.5},
    ],
    "sensors": [{"id": "acc1", "sample_rate_hz": 20480}],
}  # fmt: skip


def edited(base: dict, section: str, key: str, value, index: int | None = 0) -> dict:
    d = copy.deepcopy(base)
    node = d.setdefault(section, {} if index is None else [])
    node = node if index is None else node[index]
    node[key] = value
    return d


def rig_with(stage_id: str, **keys) -> object:
    d = copy.deepcopy(RIG_DICT)
    st = next(s for s in d["stages"] if s["id"] == stage_id)
    st.update(keys)
    return machine_from_dict(d, "rig.toml")


def stage_gears(machine, stage_id: str):
    tp, _, _, _ = train_model(machine)
    return tp.stages[[s.id for s in machine.stages].index(stage_id)].gears


class TestValidation:
    def test_defaults_are_the_paper_spur_pair(self):
        m = machine_from_dict(BASE, "demo.toml")
        st = m.stages[0]
        assert (st.module_mm, st.pressure_angle_deg, st.face_width_mm, st.helix_angle_deg) == (
            3.0,
            20.0,
            50.0,
            0.0,
        )
        # SI inside: the values of GearParams' Table 3 defaults, bit for bit
        g = GearboxParams().gears
        assert st.module_m == g.module_m == 3.0e-3
        assert st.pressure_angle_rad == g.pressure_angle_rad
        assert st.face_width_m == g.contact_width_m == 50.0e-3
        assert st.helix_angle_rad == 0.0
        assert m.physics.load_torque_nm == 60.0

    @pytest.mark.parametrize(
        ("section", "key", "value", "field", "rule"),
        [
            ("stages", "module_mm", 0.2, "stages[0](s1).module_mm", "greater than or equal to 0.5"),
            ("stages", "module_mm", 80.0, "stages[0](s1).module_mm", "less than or equal to 50"),
            ("stages", "pressure_angle_deg", 5.0, "stages[0](s1).pressure_angle_deg",
             "greater than or equal to 10"),
            ("stages", "pressure_angle_deg", 35.0, "stages[0](s1).pressure_angle_deg",
             "less than or equal to 30"),
            ("stages", "face_width_mm", 0.0, "stages[0](s1).face_width_mm", "greater than 0"),
            ("stages", "face_width_mm", 1500.0, "face_width_mm", "less than or equal to 1000"),
            ("stages", "helix_angle_deg", -15.0, "stages[0](s1).helix_angle_deg",
             "greater than or equal to 0"),
            ("stages", "helix_angle_deg", 45.0, "helix_angle_deg", "less than 45"),
            ("stages", "helix_angle_deg", "twenty", "helix_angle_deg", "valid number"),
            ("stages", "helix_deg", 20.0, "stages[0](s1).helix_deg", "Extra inputs"),
            ("physics", "load_torque_nm", 0.0, "physics.load_torque_nm", "greater than 0"),
            ("physics", "load_torque_nm", 2.0e5, "physics.load_torque_nm",
             "less than or equal to 100000"),
            ("physics", "torque_nm", 40.0, "physics.torque_nm", "Extra inputs"),
            ("stages", "addendum_coef", 1.3, "stages[0](s1)", "must be above addendum_coef"),
            ("stages", "dedendum_coef", 2.0, "stages[0](s1).dedendum_coef",
             "less than or equal to 1.8"),
            ("stages", "driver_mass_kg", 0.0, "stages[0](s1).driver_mass_kg", "greater than 0"),
            ("stages", "driven_inertia_kg_m2", -1.0, "stages[0](s1).driven_inertia_kg_m2",
             "greater than 0"),
            ("stages", "youngs_modulus_gpa", 20.0, "stages[0](s1).youngs_modulus_gpa",
             "greater than or equal to 50"),
            ("stages", "poisson", 0.5, "stages[0](s1).poisson", "less than or equal to 0.45"),
            ("stages", "mirror", "left", "stages[0](s1).mirror", "valid boolean"),
            # s1's pinion: 25 teeth of 3 mm, root diameter 3 x (25 - 2.5) = 67.5 mm
            ("stages", "driver_bore_mm", 70.0, "stages[0](s1)",
             "driver_bore_mm (70.0) must be below the driver gear's root diameter (67.5 mm)"),
        ],
    )  # fmt: skip
    def test_bad_value_names_file_field_and_rule(self, section, key, value, field, rule):
        index = 0 if section == "stages" else None
        with pytest.raises(ConfigError) as e:
            machine_from_dict(edited(BASE, section, key, value, index), "rig.toml")
        text = str(e.value)
        assert "rig.toml" in text
        assert field in text
        assert rule in text

    def test_limits_are_accepted(self):
        d = copy.deepcopy(BASE)
        d["stages"][0].update(
            module_mm=0.5, pressure_angle_deg=30.0, face_width_mm=1000.0, helix_angle_deg=44.9
        )
        d["physics"] = {"load_torque_nm": 1.0e5}
        st = machine_from_dict(d).stages[0]
        assert st.module_m == pytest.approx(0.5e-3, rel=1e-15)
        assert st.helix_angle_rad == pytest.approx(math.radians(44.9), rel=1e-15)


class TestRoundTrip:
    def test_non_default_values_survive_machine_to_toml(self, tmp_path):
        d = copy.deepcopy(BASE)
        d["stages"][0].update(
            module_mm=2.5, pressure_angle_deg=22.5, face_width_mm=30.0, helix_angle_deg=15.0
        )
        d["physics"] = {"load_torque_nm": 120.0}
        m = machine_from_dict(d)
        text = machine_to_toml(m)
        stage_block = text.split("[[stages]]")[1].split("[[bearings]]")[0]
        for line in (
            "module_mm = 2.5",
            "pressure_angle_deg = 22.5",
            "face_width_mm = 30.0",
            "helix_angle_deg = 15.0",
        ):
            assert line in stage_block
        assert "\n[physics]\nload_torque_nm = 120.0\n" in text
        p = tmp_path / "m.toml"
        p.write_text(text)
        back = load_machine(p)
        assert back == m
        assert back.stages[0].helix_angle_deg == 15.0 and back.physics.load_torque_nm == 120.0

    def test_rig_preset_keeps_its_helix(self):
        back = machine_from_dict(tomllib.loads(machine_to_toml(RIG)))
        assert [s.helix_angle_deg for s in back.stages] == [20.0, 20.0, 20.0, 20.0]
        assert back == RIG


class TestThePhysicsReadsTheKeys:
    def test_paper_spur_config_gives_table_3s_pair(self):
        # The paper-spur preset's stage, through the geartrain builder, is the 14-DOF model's
        # spur pair: the same TVMS to the last bit, the same pinion body.
        g = stage_gears(load_machine("paper-spur"), "s1")
        ref = GearboxParams().gears
        np.testing.assert_array_equal(
            mesh_stiffness_table(g).stiffness_n_m, mesh_stiffness_table(ref).stiffness_n_m
        )
        assert (g.mass_pinion_kg, g.inertia_pinion_kg_m2) == (1.56, 1.37e-3)
        assert g.base_radius_gear_m == ref.base_radius_gear_m

    def test_rig_stages_take_the_configured_helix(self):
        assert [math.degrees(stage_gears(RIG, s.id).helix_angle_rad) for s in RIG.stages] == [
            pytest.approx(20.0, rel=1e-15)
        ] * 4
        m = rig_with("g34", helix_angle_deg=0.0)
        assert stage_gears(m, "g34").helix_angle_rad == 0.0
        assert stage_gears(m, "g56") == stage_gears(RIG, "g56")  # the other stages keep theirs
        p, _, _ = stage_model(m, "B3", "g34")  # the one-stage reduction reads it too
        assert p.gears.helix_angle_rad == 0.0

    def test_helix_zero_is_the_spur_tvms_exactly(self):
        helical = stage_gears(RIG, "g34")
        spur = stage_gears(rig_with("g34", helix_angle_deg=0.0), "g34")
        assert spur == replace(helical, helix_angle_rad=0.0)  # the helix is all that changed
        np.testing.assert_array_equal(
            mesh_stiffness_table(spur).stiffness_n_m,
            mesh_stiffness_table(replace(helical, helix_angle_rad=0.0)).stiffness_n_m,
        )
        # a stage that omits the key is spur
        d = copy.deepcopy(RIG_DICT)
        del d["stages"][1]["helix_angle_deg"]
        assert stage_gears(machine_from_dict(d), "g34") == spur

    def test_helix_gives_the_slicing_prediction(self):
        # Choose beta so that slice j (of N = 20) shifts by 12 + 24 j table points (512 per base
        # pitch): the sliced TVMS is then exactly the mean of 20 rolled spur tables.
        spur = stage_gears(rig_with("g34", helix_angle_deg=0.0), "g34")
        pb = mesh_geometry(spur).base_pitch_m
        n, slices = 512, spur.helix_slices
        tan_bb = 24 * (pb / n) / (spur.contact_width_m / slices)
        beta_deg = math.degrees(math.atan(tan_bb / math.cos(spur.pressure_angle_rad)))
        assert beta_deg == pytest.approx(10.0215, abs=1e-4)  # face overlap ratio 480/512
        k0 = mesh_stiffness_table(spur).stiffness_n_m
        k = mesh_stiffness_table(
            stage_gears(rig_with("g34", helix_angle_deg=beta_deg), "g34")
        ).stiffness_n_m
        predicted = np.mean([np.roll(k0, -(12 + 24 * j)) for j in range(slices)], axis=0)
        np.testing.assert_allclose(k, predicted, rtol=1e-9)
        assert k.mean() == pytest.approx(k0.mean(), rel=1e-12)  # slicing keeps the mean
        assert np.ptp(k) < 0.2 * np.ptp(k0)

    def test_rig_helix_smooths_the_tvms(self):
        # The preset's 20 deg on g34 (13/59, face overlap ratio 1.93): ripple 51.8 % -> 3.1 %,
        # mean 6.911e8 N/m kept (within 1e-12: linear interpolation on a periodic table).
        k = mesh_stiffness_table(stage_gears(RIG, "g34")).stiffness_n_m
        k0 = mesh_stiffness_table(
            stage_gears(rig_with("g34", helix_angle_deg=0.0), "g34")
        ).stiffness_n_m
        assert k.mean() == pytest.approx(k0.mean(), rel=1e-12)
        assert k0.mean() == pytest.approx(6.9107e8, rel=1e-4)
        assert np.ptp(k0) / k0.mean() == pytest.approx(0.5180, abs=5e-4)
        assert np.ptp(k) / k.mean() == pytest.approx(0.0314, abs=5e-4)

    def test_face_width_scales_stiffness_and_bodies(self):
        # spur: every compliance of the energy method goes as 1 / b; disc bodies as b (with a
        # helix the face overlap changes with b too)
        full = stage_gears(rig_with("g34", helix_angle_deg=0.0), "g34")
        half = stage_gears(rig_with("g34", helix_angle_deg=0.0, face_width_mm=25.0), "g34")
        assert half.contact_width_m == 25.0e-3
        np.testing.assert_allclose(
            mesh_stiffness_table(half).stiffness_n_m,
            0.5 * mesh_stiffness_table(full).stiffness_n_m,
            rtol=1e-12,
        )
        assert half.mass_gear_kg == pytest.approx(0.5 * full.mass_gear_kg, rel=1e-15)

    def test_module_and_pressure_angle_set_the_geometry(self):
        g = stage_gears(rig_with("g34", module_mm=6.0, pressure_angle_deg=25.0), "g34")
        z0, m0, j0, _, _ = PINION_REF
        assert g.module_m == 6.0e-3
        assert g.base_radius_pinion_m == pytest.approx(0.5 * 6e-3 * 13 * math.cos(math.radians(25)))
        # solid discs: mass ~ (m Z)^2 b, inertia ~ (m Z)^4 b; here 2x the module
        assert g.mass_pinion_kg == pytest.approx(m0 * (13 / z0) ** 2 * 4, rel=1e-14)
        assert g.inertia_gear_kg_m2 == pytest.approx(j0 * (59 / z0) ** 4 * 16, rel=1e-14)


def test_cli_load_torque_comes_from_the_machine(tmp_path, capsys):
    d = copy.deepcopy(RIG_DICT)
    d["physics"] = {"load_torque_nm": 40.0}
    toml = tmp_path / "rig.toml"
    toml.write_text(machine_to_toml(machine_from_dict(d)))
    args = ["physics", "--machine", str(toml), "--duration-s", "0.02", "--json"]
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["torque_nm"] == 40.0
    assert main([*args, "--torque-nm", "25"]) == 0  # the flag wins
    assert json.loads(capsys.readouterr().out)["torque_nm"] == 25.0


# ---- supports: [physics.support] and [physics.supports.<bearing>] ---------------------------
def rig_supports(support=None, supports=None):
    d = copy.deepcopy(RIG_DICT)
    d.setdefault("physics", {})
    if support is not None:
        d["physics"]["support"] = support
    if supports is not None:
        d["physics"]["supports"] = supports
    return machine_from_dict(d, "rig.toml")


class TestSupports:
    def test_defaults_are_table_2_exactly(self):
        from simulator.physics import SupportParams

        tp, _, _, ids = train_model(RIG)
        assert ids == ["B1", "B2", "B3", "B4", "B5", "B6"]
        assert all(b.support == SupportParams() for b in tp.bearings)
        assert support_params(RIG, "B1") == SupportParams(
            shaft_mass_kg=1.30,
            housing_mass_kg=0.50,
            shaft_stiffness_n_m=3.0e8,
            housing_stiffness_n_m=5.0e8,
            shaft_damping_n_s_m=3949.68,
            housing_damping_n_s_m=3162.28,
        )

    def test_machine_wide_then_per_bearing(self):
        m = rig_supports(
            {"housing_mass_kg": 5.0},
            {"B3": {"housing_stiffness_n_m": 1.0e9, "housing_damping_n_s_m": 1000.0}},
        )
        tp, _, _, ids = train_model(m)
        by_id = dict(zip(ids, (b.support for b in tp.bearings), strict=True))
        assert {b: s.housing_mass_kg for b, s in by_id.items()} == dict.fromkeys(ids, 5.0)
        assert by_id["B3"].housing_stiffness_n_m == 1.0e9
        assert by_id["B3"].housing_damping_n_s_m == 1000.0  # given: kept
        assert by_id["B1"].housing_stiffness_n_m == 5.0e8
        # not given, mass changed: 10 % of critical, 2 x 0.1 x sqrt(5 x 5e8) = 10 000 N s/m
        assert by_id["B1"].housing_damping_n_s_m == pytest.approx(10_000.0, rel=1e-12)
        # the shaft side untouched: Table 2's damping as printed
        assert by_id["B1"].shaft_damping_n_s_m == 3949.68

    def test_table_2_dampings_are_ten_percent_of_critical(self):
        # the rule's ratio reproduces Table 2 to its printed digits
        assert 2 * 0.10 * math.sqrt(1.30 * 3.0e8) == pytest.approx(3949.68, abs=0.005)
        assert 2 * 0.10 * math.sqrt(0.50 * 5.0e8) == pytest.approx(3162.28, abs=0.005)

    def test_housing_modes_follow_the_configured_housing(self):
        # the linearised stage model's housing-dominated modes sit near the housing's
        # single-mass frequency sqrt(K_h / m_h) / 2 pi: 5033 Hz for Table 2, 2516 Hz with a
        # housing four times heavier (measured: 5054-5408 and 2500-2606 Hz)
        from simulator.physics.modes import coupled_modes

        for support, f_h in ((None, 5032.92), ({"housing_mass_kg": 2.0}, 2516.46)):
            m = rig_supports(supports=None if support is None else {"B1": support})
            p, rpm, _ = stage_model(m, "B1", m.stages[0].id)
            modes, _ = coupled_modes(p, 18e-6, rpm, m.physics.load_torque_nm)
            housing = [x.frequency_hz for x in modes if x.group.startswith("housing")]
            assert housing and all(0.95 * f_h < f < 1.1 * f_h for f in housing), housing

    @pytest.mark.parametrize(
        ("physics", "field", "rule"),
        [
            ({"supports": {"B9": {}}}, "physics.supports", "unknown bearing 'B9'"),
            ({"support": {"housing_mass_kg": -1.0}}, "physics.support.housing_mass_kg",
             "greater than 0"),
            ({"support": {"bogus": 1.0}}, "physics.support.bogus", "Extra inputs"),
            ({"supports": {"B1": {"shaft_stiffness_n_m": 2.0e12}}},
             "physics.supports.B1.shaft_stiffness_n_m", "less than or equal to 1000000000000"),
        ],
    )  # fmt: skip
    def test_bad_support_names_file_field_and_rule(self, physics, field, rule):
        with pytest.raises(ConfigError) as e:
            rig_supports(physics.get("support"), physics.get("supports"))
        text = str(e.value)
        assert text.startswith("rig.toml") and field in text and rule in text

    def test_supports_survive_machine_to_toml(self):
        m = rig_supports({"shaft_mass_kg": 2.0}, {"B5": {"housing_mass_kg": 0.8}})
        again = machine_from_dict(tomllib.loads(machine_to_toml(m)))
        assert again == m
        assert support_params(again, "B5") == support_params(m, "B5")


# ---- gear bodies, bores and tooth form of a stage -------------------------------------------
class TestStageBodies:
    def test_defaults_keep_the_disc_scaling(self):
        g = stage_gears(RIG, "g12")
        z0, m0, j0, _, _ = PINION_REF
        st = next(s for s in RIG.stages if s.id == "g12")
        assert g.mass_pinion_kg == pytest.approx(m0 * (st.driver_teeth / z0) ** 2, rel=1e-12)
        assert g.inertia_gear_kg_m2 == pytest.approx(j0 * (st.driven_teeth / z0) ** 4, rel=1e-12)
        assert (g.addendum_coef, g.dedendum_coef) == (1.0, 1.25)

    def test_configured_bodies_and_bores_reach_the_model(self):
        m = rig_with(
            "g12", driver_mass_kg=2.5, driven_mass_kg=9.0, driver_inertia_kg_m2=3.0e-3,
            driven_inertia_kg_m2=0.05, driver_bore_mm=30.0, driven_bore_mm=45.0,
        )  # fmt: skip
        g = stage_gears(m, "g12")
        assert (g.mass_pinion_kg, g.mass_gear_kg) == (2.5, 9.0)
        assert (g.inertia_pinion_kg_m2, g.inertia_gear_kg_m2) == (3.0e-3, 0.05)
        assert (g.bore_radius_pinion_m, g.bore_radius_gear_m) == pytest.approx((0.015, 0.0225))
        # the other stage keeps its defaults
        assert stage_gears(m, "g34") == stage_gears(RIG, "g34")

    def test_addendum_sets_the_contact_ratio(self):
        # eps = [sqrt(r_ap^2 - r_bp^2) + sqrt(r_ag^2 - r_bg^2) - a sin(alpha)] / p_b with the
        # tip radii r_a = m (z / 2 + addendum): a longer addendum, a longer path of contact
        for add in (1.0, 1.2):
            m = rig_with("g12", addendum_coef=add, dedendum_coef=1.4)
            g = stage_gears(m, "g12")
            mod, alpha = g.module_m, g.pressure_angle_rad
            zp, zg = g.teeth_pinion, g.teeth_gear
            rp, rg = mod * zp / 2, mod * zg / 2
            rbp, rbg = rp * math.cos(alpha), rg * math.cos(alpha)
            eps = (
                math.sqrt((rp + add * mod) ** 2 - rbp**2)
                + math.sqrt((rg + add * mod) ** 2 - rbg**2)
                - (rp + rg) * math.sin(alpha)
            ) / (math.pi * mod * math.cos(alpha))
            assert mesh_geometry(g).contact_ratio == pytest.approx(eps, rel=1e-9)

    def test_stage_keys_survive_machine_to_toml(self):
        m = rig_with("g56", addendum_coef=0.9, driven_mass_kg=12.0, driver_bore_mm=20.0)
        assert machine_from_dict(tomllib.loads(machine_to_toml(m))) == m

    def test_youngs_modulus_scales_the_tvms(self):
        # every compliance of the energy method (bending, shear, axial, fillet foundation,
        # Hertz) goes as 1 / E at a fixed Poisson's ratio
        half = stage_gears(rig_with("g34", helix_angle_deg=0.0, youngs_modulus_gpa=103.0), "g34")
        full = stage_gears(rig_with("g34", helix_angle_deg=0.0), "g34")
        assert full.youngs_modulus_pa == 2.06e11 and full.poisson == 0.3  # steel, Table 3
        np.testing.assert_allclose(
            mesh_stiffness_table(half).stiffness_n_m,
            0.5 * mesh_stiffness_table(full).stiffness_n_m,
            rtol=1e-12,
        )

    def test_mirror_defaults_to_every_other_stage_and_can_be_set(self):
        tp, _, _, _ = train_model(RIG)
        assert [s.mirror for s in tp.stages] == [False, True, False, True]
        tp, _, _, _ = train_model(rig_with("g34", mirror=False))
        assert [s.mirror for s in tp.stages] == [False, False, False, True]
