"""The id grammar (``schemas.ids``) and every place that applies it: the machine config, the
frame header, the API's path and query parameters, the Zenoh client and a plant's identities."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from dashboard_api.app import create_app
from dashboard_api.settings import Settings
from schemas.frames import BadIdentifier, encode_frame
from schemas.ids import MACHINE_ID_CHARS, MAX_ID_LENGTH, PART_ID_CHARS, is_machine_id, is_part_id
from schemas.machine import machine_from_dict
from service.security.certs import CredentialsError, check_name
from service.security.identities import Identity

REPO = Path(__file__).resolve().parents[1]
ID_CLASSES = (MACHINE_ID_CHARS, PART_ID_CHARS)

MACHINES_OK = ["m", "demo-rig", "paper_spur", "a" * MAX_ID_LENGTH]
MACHINES_BAD = ["", "Demo", "a.b", "a/b", "a*", "@status", "a" * (MAX_ID_LENGTH + 1), "rig\n"]
PARTS_OK = ["B1", "acc1.x", "s-1_a", "A" * MAX_ID_LENGTH]
PARTS_BAD = ["", "a/b", "**", "$*", "@alive", "a b", "A" * (MAX_ID_LENGTH + 1), "B1\n"]


class TestGrammar:
    @pytest.mark.parametrize("text", MACHINES_OK)
    def test_machine_ids(self, text: str) -> None:
        assert is_machine_id(text)

    @pytest.mark.parametrize("text", MACHINES_BAD)
    def test_not_machine_ids(self, text: str) -> None:
        assert not is_machine_id(text)

    @pytest.mark.parametrize("text", PARTS_OK + MACHINES_OK)
    def test_part_ids(self, text: str) -> None:
        assert is_part_id(text)

    @pytest.mark.parametrize("text", PARTS_BAD)
    def test_not_part_ids(self, text: str) -> None:
        assert not is_part_id(text)


def _machine(machine: str, sensor: str = "acc1") -> dict:
    return {
        "machine": machine,
        "reference_speed_rpm": 1500,
        "reference_shaft": "in",
        "bearings": [
            {"id": "B1", "shaft": "in", "n_balls": 9, "ball_diameter_mm": 7.9,
             "pitch_diameter_mm": 38.5, "carrier_band_hz": [500, 1000]},
        ],
        "sensors": [{"id": sensor, "sample_rate_hz": 5120}],
    }  # fmt: skip


def _api() -> TestClient:
    """The API without its start-up (no Zenoh session): ids are checked before any query."""
    return TestClient(create_app(Settings()), base_url="http://127.0.0.1")


class TestEveryPlaceAppliesIt:
    @pytest.mark.parametrize("machine", MACHINES_OK)
    def test_machine_config_accepts(self, machine: str) -> None:
        assert machine_from_dict(_machine(machine)).machine == machine

    @pytest.mark.parametrize("machine", MACHINES_BAD)
    def test_machine_config_rejects(self, machine: str) -> None:
        with pytest.raises(Exception, match="machine"):
            machine_from_dict(_machine(machine))

    @pytest.mark.parametrize("sensor", PARTS_BAD)
    def test_machine_config_rejects_sensor(self, sensor: str) -> None:
        with pytest.raises(Exception, match="id"):
            machine_from_dict(_machine("m", sensor))

    @pytest.mark.parametrize(("machine", "sensor"), [(m, "acc1") for m in MACHINES_BAD[1:]]
                             + [("m", s) for s in PARTS_BAD[1:]])  # fmt: skip
    def test_frames_reject(self, machine: str, sensor: str) -> None:
        with pytest.raises(BadIdentifier, match="must match"):
            encode_frame(machine, sensor, 0, 0, 1000.0, np.zeros(4, np.float32))

    def test_frames_accept_the_longest(self) -> None:
        raw = encode_frame("a" * 64, "A" * 64, 0, 0, 1000.0, np.zeros(4, np.float32))
        assert b"a" * 64 + b"A" * 64 in raw

    @pytest.mark.parametrize("machine", ["Demo", "rig%0A", "a" * 65, "%2A"])
    def test_api_paths_are_unknown(self, machine: str) -> None:
        r = _api().get(f"/api/machines/{machine}/bearings/B1/health")
        assert r.status_code == 404, r.text

    @pytest.mark.parametrize("bearing", ["B1%0A", "A" * 65, "%2A%2A"])
    def test_api_bearing_query_is_checked(self, bearing: str) -> None:
        r = _api().get(f"/api/machines/m/events?bearing={bearing}")
        assert r.status_code == 422, r.text

    @pytest.mark.parametrize("machine", MACHINES_BAD[1:])
    def test_identity_machine(self, machine: str) -> None:
        with pytest.raises(ValidationError):
            Identity(name="m", role="monitor", machine=machine)

    @pytest.mark.parametrize("sensor", PARTS_BAD)
    def test_identity_sensors(self, sensor: str) -> None:
        with pytest.raises(ValidationError, match="sensor id"):
            Identity(name="s", role="sensor", machine="m", sensors=(sensor,))

    @pytest.mark.parametrize("name", ["", ".hidden", "-x", "a/b", "n" * 65, "name\n"])
    def test_identity_names(self, name: str) -> None:
        with pytest.raises(CredentialsError, match="identity name"):
            check_name(name)
        assert check_name("n" * 64) == "n" * 64


def _string_constants(tree: ast.AST) -> list[str]:
    docstrings = {
        id(n.body[0].value)
        for n in ast.walk(tree)
        if isinstance(n, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
        and n.body
        and isinstance(n.body[0], ast.Expr)
    }
    return [
        n.value
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docstrings
    ]


def test_the_grammar_is_written_once():
    """No module but ``schemas/ids.py`` spells an id character class in code (docs may); other
    rules (indicator names, static file names) have their own classes."""
    spelled = []
    for pkg in ("schemas", "service", "simulator", "dashboard_api", "clearmon", "bench"):
        for f in sorted((REPO / pkg).rglob("*.py")):
            if f == REPO / "schemas" / "ids.py":
                continue
            for s in _string_constants(ast.parse(f.read_text(encoding="utf-8"))):
                if any(f"[{c}]" in s or f"[^{c}]" in s for c in ID_CLASSES):
                    spelled.append(f"{f.relative_to(REPO)}: {s!r}")
    assert spelled == []
