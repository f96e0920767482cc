"""``clearmon physics``: one run to a .npy file, --json, and clear errors with exit code 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from clearmon.cli import main

BASE = ["physics", "--duration-s", "0.1", "--fs", "20480"]


def test_writes_npy_and_json(tmp_path, capsys):
    out = tmp_path / "x.npy"
    code = main([*BASE, "--clearance-um", "30", "--out", str(out), "--seed", "3", "--json"])
    assert code == 0
    x = np.load(out)
    assert x.shape == (2048, 2)
    assert np.all(np.isfinite(x)) and x.std() > 0.1  # m/s^2
    doc = json.loads(capsys.readouterr().out)
    assert doc["clearance_um"] == pytest.approx([30.0, 30.0])
    assert doc["frequencies_hz"]["mesh_hz"] == pytest.approx(625.0)
    assert doc["frequencies_hz"]["shaft1"]["bpfo_hz"] == pytest.approx(89.4156, abs=1e-3)
    assert doc["columns"] == ["housing_x_shaft1", "housing_x_shaft2"]
    assert doc["seed"] == 3 and len(doc["cage_phase_rad"]) == 2


def test_seed_sets_cage_position(tmp_path):
    paths = [tmp_path / f"{k}.npy" for k in range(3)]
    for p, seed in zip(paths, (1, 1, 2), strict=True):
        assert main([*BASE, "--out", str(p), "--seed", str(seed)]) == 0
    a, b, c = (np.load(p) for p in paths)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_per_shaft_clearance_and_options(tmp_path, capsys):
    code = main(
        [*BASE, "--clearance-um", "10,40", "--spall-width-mm", "20", "--rpm", "1200",
         "--torque-nm", "40", "--json"]
    )  # fmt: skip
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["clearance_um"] == pytest.approx([10.0, 40.0])
    assert doc["frequencies_hz"]["mesh_hz"] == pytest.approx(500.0)
    assert doc["out"] is None


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--machine", "cwru-de", "--json"], "--machine"),
        (["--machine", "no-such-machine", "--json"], "--machine"),
        (["--machine", "huddersfield-2stage", "--stage", "g99", "--json"], "--stage"),
        (
            ["--machine", "huddersfield-2stage", "--stage", "g56", "--bearing", "B1", "--json"],
            "--bearing",
        ),
        (["--stage", "g12", "--json"], "--stage"),
        (["--clearance-um", "-5", "--json"], "--clearance-um"),
        (["--clearance-um", "abc", "--json"], "--clearance-um"),
        (["--clearance-um", "1,2,3", "--json"], "--clearance-um"),
        (["--spall-width-mm", "55", "--json"], "--spall-width-mm"),
        (["--fs", "0", "--json"], "--fs"),
        (["--rpm", "-1", "--json"], "--rpm"),
        (["--torque-nm", "nan", "--json"], "--torque-nm"),
        ([], "--out"),
        (["--out", "/nonexistent-dir/x.npy"], "--out"),
    ],
)
def test_bad_values_exit_2_with_one_line(extra, needle, capsys):
    code = main([*BASE, *extra])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("clearmon physics: error:") and needle in err


def test_stage_model_of_a_geared_machine(capsys):
    # huddersfield-2stage, stage g34 (13/59 teeth, driven by sh2 at 15.39 Hz) seen from B5
    # (6207 on sh3, the driven shaft): mesh 13 x 15.3949 = 200.13 Hz; B5's BPFO from its
    # geometry at the driven speed, 9/2 x 3.392 x (1 - 11.1125/53.5) = 12.09 Hz.
    args = [*BASE, "--machine", "huddersfield-2stage", "--stage", "g34", "--bearing", "B5"]
    assert main([*args, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert (doc["stage"], doc["bearing"]) == ("g34", "B5")
    assert doc["speed_rpm"] == pytest.approx(1036.8 * 49 / 55, rel=1e-9)
    assert doc["frequencies_hz"]["mesh_hz"] == pytest.approx(200.1338, abs=1e-3)
    bpfo = 4.5 * (1036.8 / 60 * 49 / 55 * 13 / 59) * (1 - 11.1125 / 53.5)
    assert doc["frequencies_hz"]["shaft2"]["bpfo_hz"] == pytest.approx(bpfo, rel=1e-9)


def test_argparse_type_error_exits_2():
    with pytest.raises(SystemExit) as exc:
        main([*BASE, "--duration-s", "long"])
    assert exc.value.code == 2
