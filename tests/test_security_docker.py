"""The secured compose plant: ``docker/secure-setup.sh`` and ``docker/compose.secure.yaml``.

No Docker engine is needed. The setup script runs as documented (into a temporary folder,
``CLEARMON_SECRETS``); then, read in Python: every service of the override mounts the CA, its
own key, certificate and Zenoh config and no other identity's key; every file a config
refers to is mounted where it refers to it; commands are those of ``compose.yaml`` without
transport flags (the mounted file decides), parsed by clearmon's own parser; the router's
access control covers exactly ``docker/plant-identities.toml``. Last, the generated configs
run: with their paths and host names mapped onto this machine, the router's config opens a
router, the gearbox monitor's config subscribes, the gearbox simulator's frames reach it and
the spur simulator's forged gearbox frames do not.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import zenoh
from _util import free_port, wait_for

from clearmon.cli import build_parser
from schemas import keys
from service.security.identities import load_identities

yaml = pytest.importorskip("yaml")

REPO = Path(__file__).resolve().parents[1]
DOCKER = REPO / "docker"
IN_IMAGE = "/etc/clearmon/zenoh-client.json5"
TRANSPORT_FLAGS = ("--mode", "client", "--connect", "tcp/router:7447")


def read_config(path: Path) -> dict[str, Any]:
    return json.loads("\n".join(ln for ln in path.read_text().splitlines() if ln[:2] != "//"))


#: ``clearmon`` for the setup script: the real ``deploy`` subcommand and nothing else (the full
#: command loads every subcommand, ~2 s each of the script's eight calls).
SHIM = """#!{python}
import argparse, sys
from clearmon.commands import deploy
parser = argparse.ArgumentParser(prog="clearmon")
deploy.add_arguments(parser.add_subparsers(dest="command", required=True).add_parser("deploy"))
sys.exit(deploy.run(parser.parse_args()))
"""


@pytest.fixture(scope="module")
def secrets(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("secrets")
    bin_dir = tmp_path_factory.mktemp("bin")
    (bin_dir / "clearmon").write_text(SHIM.format(python=sys.executable))
    (bin_dir / "clearmon").chmod(0o755)
    env = {
        **os.environ,
        "CLEARMON_SECRETS": str(out),
        "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
    }
    r = subprocess.run(
        ["sh", str(DOCKER / "secure-setup.sh")], capture_output=True, text=True, env=env
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert (out / "router.json5").is_file() and (out / "api.json5").is_file(), r.stdout
    return out


@pytest.fixture(scope="module")
def merged() -> dict[str, dict[str, Any]]:
    """compose.yaml with compose.secure.yaml applied as compose merges them (for these keys:
    command and healthcheck replaced, volumes merged by container path)."""
    base = yaml.safe_load((DOCKER / "compose.yaml").read_text())["services"]
    over = yaml.safe_load((DOCKER / "compose.secure.yaml").read_text())["services"]
    out = {}
    for name, svc in base.items():
        svc = dict(svc)
        o = over.get(name, {})
        assert set(o) <= {"command", "volumes", "healthcheck"}, (name, set(o))
        for key in ("command", "healthcheck"):
            if key in o:
                svc[key] = o[key]
        vols = {v.split(":")[1]: v for v in svc.get("volumes", [])}
        vols.update({v.split(":")[1]: v for v in o.get("volumes", [])})
        svc["volumes"] = list(vols.values())
        svc["_base_command"] = base[name].get("command")
        out[name] = svc
    return out


def mounts(svc: dict[str, Any]) -> dict[str, str]:
    """Container path -> host path relative to docker/, of the service's bind mounts."""
    return {v.split(":")[1]: v.split(":")[0] for v in svc["volumes"] if v.startswith("./")}


def referenced_files(cfg: dict[str, Any]) -> set[str]:
    tls = cfg["transport"]["link"]["tls"]
    files = {v for k, v in tls.items() if k.endswith(("_certificate", "_key"))}
    files.add(tls["root_ca_certificate"])
    dictionary = cfg["transport"]["auth"]["usrpwd"].get("dictionary_file")
    return files | ({dictionary} if dictionary else set())


IDENTITIES = {i.name: i for i in load_identities(DOCKER / "plant-identities.toml")}
CLIENTS = sorted(IDENTITIES)  # every identity is a compose service of the same name


class TestOverride:
    def test_every_connecting_service_has_an_identity(self, merged) -> None:
        connecting = {
            n for n, s in merged.items() if "--zenoh-config" in (s["_base_command"] or [])
        }
        assert connecting == set(IDENTITIES)

    @pytest.mark.parametrize("name", CLIENTS)
    def test_service_runs_its_own_config(self, merged, secrets, name: str) -> None:
        svc, ident = merged[name], IDENTITIES[name]
        args = build_parser().parse_args(svc["command"])
        assert args.zenoh_config == IN_IMAGE
        assert args.mode is None and args.connect == [] and args.listen == []
        want = [w for w in svc["_base_command"] if w not in TRANSPORT_FLAGS]
        if name == "api":
            i = want.index("--zenoh-config")
            tls = [
                "--tls-cert",
                "/etc/clearmon/tls/api.pem",
                "--tls-key",
                "/etc/clearmon/tls/api.key",
            ]
            want[i:i] = tls
        assert svc["command"] == want
        if ident.role == "monitor":
            assert args.monitor_id == name
        if ident.role in ("monitor", "sensor"):
            assert args.machine == ident.machine
        m = mounts(svc)
        assert m[IN_IMAGE] == f"./secrets/{name}.json5"
        cfg = read_config(secrets / f"{name}.json5")
        assert cfg["mode"] == "client" and cfg["connect"]["endpoints"] == ["tls/router:7447"]
        assert cfg["transport"]["auth"]["usrpwd"]["user"] == name
        assert cfg["transport"]["link"]["tls"]["enable_mtls"] is True
        for f in referenced_files(cfg):
            assert f in m, (name, f, m)
            assert (secrets / m[f].removeprefix("./secrets/")).is_file(), m[f]
        keys_mounted = {Path(p).name for p in m.values() if p.endswith(".key")}
        assert keys_mounted == {f"{name}.key"}, (name, keys_mounted)

    def test_router_admits_exactly_the_plant(self, merged, secrets) -> None:
        svc = merged["router"]
        m = mounts(svc)
        assert m["/etc/zenoh/router.json5"] == "./secrets/router.json5"
        cfg = read_config(secrets / "router.json5")
        assert cfg["mode"] == "router" and cfg["listen"]["endpoints"] == ["tls/0.0.0.0:7447"]
        for f in referenced_files(cfg):
            assert f in m, (f, m)
        acl = cfg["access_control"]
        assert acl["default_permission"] == "deny"
        assert {s["id"] for s in acl["subjects"]} == set(IDENTITIES)
        users = (secrets / "tls" / "router.users").read_text().split()
        assert sorted(u.split(":")[0] for u in users) == sorted(IDENTITIES)

    def test_api_probe_speaks_https(self, merged) -> None:
        probe = " ".join(merged["api"]["healthcheck"]["test"])
        assert "https://127.0.0.1:8000/healthz" in probe
        assert "cafile='/etc/clearmon/tls/ca.pem'" in probe


def on_this_host(cfg: dict[str, Any], secrets: Path, port: int) -> dict[str, Any]:
    """The container's config with its mounts and host names mapped onto this machine."""
    text = json.dumps(cfg)
    for prefix in ("/etc/zenoh/tls", "/etc/clearmon/tls"):
        text = text.replace(prefix, str(secrets / "tls"))
    text = text.replace("tls/router:7447", f"tls/127.0.0.1:{port}")
    text = text.replace("tls/0.0.0.0:7447", f"tls/127.0.0.1:{port}")
    out = json.loads(text)
    out["connect"]["timeout_ms"] = (
        5000 if out["mode"] == "client" else out["connect"].get("timeout_ms", 0)
    )
    return out


def test_generated_configs_run(secrets: Path) -> None:
    port = free_port()

    def open_(name: str) -> zenoh.Session:
        cfg = on_this_host(read_config(secrets / f"{name}.json5"), secrets, port)
        return zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))

    got: list[str] = []
    router = open_("router")
    try:
        mon = open_("monitor-gearbox")
        mon.declare_subscriber(
            keys.frames("huddersfield-2stage", "*"), lambda s: got.append(s.payload.to_bytes())
        )
        time.sleep(0.3)
        for name, payload in (("simulator-spur", b"forged"), ("simulator-gearbox", b"genuine")):
            s = open_(name)
            try:
                pub = s.declare_publisher(keys.frames("huddersfield-2stage", "acc1"))
                if name == "simulator-gearbox":
                    assert wait_for(lambda p=pub: p.matching_status.matching, 5.0)
                pub.put(payload)
                time.sleep(0.5)
            finally:
                s.close()
        assert wait_for(lambda: got, 5.0)
        time.sleep(0.3)
        assert got == [b"genuine"]
        mon.close()
    finally:
        router.close()


@pytest.mark.may_skip  # no Docker engine or compose plugin in CI
def test_docker_compose_accepts_the_override(tmp_path: Path) -> None:
    if shutil.which("docker") is None:
        pytest.skip("docker CLI not installed")
    if subprocess.run(["docker", "compose", "version"], capture_output=True).returncode != 0:
        pytest.skip("the docker compose plugin (Compose v2) is not installed")
    cmd = ["docker", "compose", "-f", str(DOCKER / "compose.yaml")]
    cmd += ["-f", str(DOCKER / "compose.secure.yaml"), "config", "--format", "json"]
    env = {**os.environ, "CLEARMON_API_TOKEN": "t0ken"}
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp_path, timeout=60)
    assert r.returncode == 0, r.stderr
    services = json.loads(r.stdout)["services"]
    assert "--tls-cert" in services["api"]["command"]
    targets = {v["target"] for v in services["monitor-gearbox"]["volumes"]}
    assert IN_IMAGE in targets and "/var/lib/clearmon/logs" in targets


def test_the_commands_of_docs_deploy_md_run(tmp_path: Path) -> None:
    """``docs/deploy.md``'s "The commands": steps 1-3 run as written (in a temporary folder);
    the command lines of step 4 parse, and every file they name was written."""
    text = (REPO / "docs" / "deploy.md").read_text()
    block = text.split("### The commands", 1)[1].split("```bash\n", 1)[1].split("```", 1)[0]
    setup, run = block.split("# 4.", 1)
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "clearmon").write_text(SHIM.format(python=sys.executable))
    (bin_dir / "clearmon").chmod(0o755)
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}"}
    r = subprocess.run(
        ["sh", "-eu", "-c", setup], capture_output=True, text=True, env=env, cwd=tmp_path
    )
    assert r.returncode == 0, r.stdout + r.stderr
    lines = run.replace("\\\n", " ").splitlines()[1:]
    commands = [shlex.split(ln) for ln in lines if ln.strip()]
    assert [c[0] for c in commands] == ["zenohd", "clearmon", "clearmon", "clearmon"]
    assert commands[0] == ["zenohd", "-c", "router.json5"]
    for words in commands[1:]:
        args = build_parser().parse_args(words[1:])
        assert (tmp_path / args.zenoh_config).is_file(), words
        for f in (getattr(args, "tls_cert", None), getattr(args, "tls_key", None)):
            assert f is None or (tmp_path / f).is_file(), f
    router = read_config(tmp_path / "router.json5")
    assert {s["id"] for s in router["access_control"]["subjects"]} == {
        "sim-gearbox",
        "monitor-gearbox",
        "api",
    }
    for name in ("router", "sim-gearbox", "monitor-gearbox", "api"):
        zenoh.Config.from_file(str(tmp_path / f"{name}.json5"))  # Zenoh accepts each file
    sim = read_config(tmp_path / "sim-gearbox.json5")
    assert sim["connect"]["endpoints"] == ["tls/router.plant.local:7447"]
