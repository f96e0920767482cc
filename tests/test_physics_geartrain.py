"""The lumped model generalised to gear trains (``simulator.physics.geartrain``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from clearmon.cli import main
from schemas.machine import load_machine
from simulator.machine_model import train_model
from simulator.physics import GearboxParams, InvalidParameterError, simulate
from simulator.physics.geartrain import TrainParams, TrainStage, paper_train, simulate_train

M = load_machine("huddersfield-2stage")


class TestPaperSpurIsASpecialCase:
    @pytest.mark.parametrize("clearance_m", [0.0, 20e-6])
    def test_equals_the_14_dof_model(self, clearance_m):
        # Two identical bearings per shaft move alike, so the train is the 14-DOF model.
        p = GearboxParams()
        a = simulate(p, clearance_m=clearance_m, duration_s=0.3, cage_phase_rad=0.3)
        b = simulate_train(paper_train(p), clearance_m, duration_s=0.3, cage_phase_rad=0.3)
        for col_a, col_b in ((0, 0), (0, 1), (1, 2), (1, 3)):
            err = np.max(np.abs(a.accel[:, col_a] - b.accel[:, col_b]))
            assert err < 1e-8 * np.std(a.accel[:, col_a])
        assert b.mesh_hz[0] == pytest.approx(625.0)
        assert b.bpfo_hz[0] == pytest.approx(89.41558441558442)


@pytest.fixture(scope="module")
def run():
    tp, rpm, _, _ = train_model(M)
    return tp, simulate_train(tp, 18e-6, duration_s=1.0, speed_rpm=rpm, torque_nm=60.0)


class TestHuddersfield:
    def test_layout(self, run):
        tp, r = run
        assert tp.n_shafts == 5 and len(tp.bearings) == 6
        assert [(s.driver, s.driven, s.mirror) for s in tp.stages] == [
            (0, 1, False), (1, 2, True), (2, 3, False), (3, 4, True),
        ]  # fmt: skip
        np.testing.assert_allclose(r.mesh_hz, [846.72, 200.133818, 200.133818, 723.560727])
        f = M.frequencies()
        np.testing.assert_allclose(
            r.shaft_hz, [f.shafts_hz[s] for s in ("sh1", "sh2", "sh3", "sh4", "sh5")]
        )

    def test_mean_mesh_forces_carry_the_torque(self, run):
        # Output 60 N m on sh5 through r_b = m z cos(20 deg) / 2 of each gear, back to the input:
        # the mean dynamic mesh force of each stage is its static force within 2 %.
        tp, r = run
        f = [60.0 / tp.stages[3].gears.base_radius_gear_m]
        for st_prev, st in zip(tp.stages[:0:-1], tp.stages[-2::-1], strict=True):
            f.append(f[-1] * st_prev.gears.base_radius_pinion_m / st.gears.base_radius_gear_m)
        f = f[::-1]
        np.testing.assert_allclose(r.mesh_force_n.mean(axis=0), f, rtol=0.02)

    def test_every_bearing_responds(self, run):
        _, r = run
        assert np.all(np.std(r.accel, axis=0) > 0.05)  # m/s^2: every housing is loaded


class TestErrors:
    def test_not_a_chain(self):
        g = GearboxParams().gears
        tp = TrainParams(n_shafts=3, stages=(TrainStage(1, 2, g),), bearings=())
        with pytest.raises(InvalidParameterError, match="chain"):
            simulate_train(tp, 0.0, duration_s=0.01)

    def test_out_of_range(self):
        with pytest.raises(InvalidParameterError, match="clearance_m"):
            simulate_train(paper_train(), 1e-3, duration_s=0.01)


class TestCli:
    def test_coupled_run_of_a_machine(self, tmp_path, capsys):
        out = tmp_path / "h.npy"
        args = ["physics", "--machine", "huddersfield-2stage", "--duration-s", "0.2"]
        assert (
            main([*args, "--clearance-um", "18,18,15,15,18,18", "--out", str(out), "--json"]) == 0
        )
        doc = json.loads(capsys.readouterr().out)
        assert doc["model"] == "coupled" and doc["columns"] == ["B1", "B2", "B3", "B4", "B5", "B6"]
        assert doc["clearance_um"] == [18.0, 18.0, 15.0, 15.0, 18.0, 18.0]
        assert doc["frequencies_hz"]["meshes"]["g12"] == pytest.approx(846.72)
        assert np.load(out).shape == (4096, 6)
        assert main([*args, "--clearance-um", "1,2", "--json"]) == 2
        assert "one value or 6" in capsys.readouterr().err
