"""The Docker deployment in ``docker/``: compose file, Dockerfile, Zenoh configs, .dockerignore.

No Docker engine is needed. ``docker compose config`` (Compose v2) validates and normalises
the compose file where the CLI plugin is installed, and skips elsewhere. Everything else is
read in Python, always: the plant's topology (a pinned router reachable only inside the
compose network, every clearmon process a client of it, two monitors on disjoint key
expressions with a volume each, the API published on 127.0.0.1 only), every clearmon command
line parsed by clearmon's own argument parser, and the Zenoh files loaded by Zenoh itself.
``tests/test_scaleout.py`` runs the same topology as processes.
"""

from __future__ import annotations

import fnmatch
import json
import os
import re
import shlex
import shutil
import subprocess
import tomllib
from pathlib import Path
from typing import Any

import pytest
import yaml
import zenoh

from clearmon.cli import build_parser
from schemas import keys
from schemas.machine import load_machine
from service.zenoh_io import TransportOptions, build_config

REPO = Path(__file__).resolve().parents[1]
DOCKER = REPO / "docker"
COMPOSE = DOCKER / "compose.yaml"
DOCKERFILE = DOCKER / "Dockerfile"
ROUTER = "tcp/router:7447"
CLIENT_CONFIG_IN_IMAGE = "/etc/clearmon/zenoh-client.json5"
PACKAGES = ("clearmon", "schemas", "service", "simulator", "dashboard_api")


def interpolate(value: Any) -> Any:
    """Replace ``${VAR:-default}`` by its default and ``$$`` by ``$``, as compose would."""
    if isinstance(value, str):
        value = re.sub(r"\$\{[A-Z0-9_]+:-([^}]*)\}", r"\1", value)
        return value.replace("$$", "$")
    if isinstance(value, list):
        return [interpolate(v) for v in value]
    if isinstance(value, dict):
        return {k: interpolate(v) for k, v in value.items()}
    return value


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    doc = yaml.safe_load(COMPOSE.read_text())  # resolves the x-clearmon anchor and merge keys
    return interpolate(doc)


def clearmon_services(compose: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Services that run the clearmon image."""
    return {
        name: svc
        for name, svc in compose["services"].items()
        if svc.get("image", "").startswith("clearmon:")
    }


def argv(svc: dict[str, Any]) -> list[str]:
    """The clearmon arguments a service runs (through the ``sh -c`` of the one-shot synth too)."""
    cmd = svc["command"]
    if svc.get("entrypoint") == ["/bin/sh", "-c"]:
        (script,) = cmd
        words = shlex.split(script)
        return words[words.index("clearmon") + 1 :]
    assert "entrypoint" not in svc
    return list(cmd)


def parse(svc: dict[str, Any]):
    return build_parser().parse_args(argv(svc))


def of_command(compose: dict[str, Any], command: str) -> dict[str, Any]:
    return {
        name: parse(svc)
        for name, svc in clearmon_services(compose).items()
        if parse(svc).command == command
    }


# ---- the compose file ---------------------------------------------------------------------------
class TestTopology:
    def test_services(self, compose):
        assert set(compose["services"]) == {
            "router",
            "synth",
            "simulator-gearbox",
            "simulator-spur",
            "monitor-gearbox",
            "monitor-spur",
            "api",
        }
        assert set(clearmon_services(compose)) == set(compose["services"]) - {"router"}

    def test_router_is_pinned_and_internal(self, compose):
        router = compose["services"]["router"]
        assert re.fullmatch(r"eclipse/zenoh:1\.10\.\d+", router["image"]), router["image"]
        assert "ports" not in router  # nothing published on the host
        assert router["networks"] == ["plant"]
        assert compose["networks"]["plant"] == {"internal": True}
        (mount,) = router["volumes"]
        src, dst, mode = mount.split(":")
        assert (DOCKER / src).resolve() == DOCKER / "zenoh-router.json5" and mode == "ro"
        assert router["command"] == ["-c", dst]

    def test_every_clearmon_process_is_a_client_of_the_router(self, compose):
        for name, svc in clearmon_services(compose).items():
            args = parse(svc)
            if args.command == "synth":
                continue  # writes files only
            assert args.mode == "client", name
            assert args.connect == [ROUTER], name
            assert args.listen == [], name
            assert args.zenoh_config == CLIENT_CONFIG_IN_IMAGE, name
            assert svc["networks"][0] == "plant", name

    def test_only_the_api_is_published_and_on_loopback(self, compose):
        published = {n: s["ports"] for n, s in compose["services"].items() if "ports" in s}
        assert list(published) == ["api"]
        for port in published["api"]:
            assert port.startswith("127.0.0.1:"), port
        api = compose["services"]["api"]
        assert set(api["networks"]) == {"plant", "edge"}
        args = parse(api)
        # bound to all interfaces of its container: a token is then mandatory
        assert args.host == "0.0.0.0" and not args.allow_insecure and args.token is None
        raw = yaml.safe_load(COMPOSE.read_text())["services"]["api"]["environment"]
        assert raw["CLEARMON_API_TOKEN"].startswith("${CLEARMON_API_TOKEN:?")
        test = " ".join(api["healthcheck"]["test"])
        assert f"http://127.0.0.1:{args.port}/healthz" in test

    def test_monitors_are_sharded_by_key_expression(self, compose):
        monitors = of_command(compose, "monitor")
        assert len(monitors) == 2
        exprs = {n: zenoh.KeyExpr(a.sensors) for n, a in monitors.items()}
        a, b = exprs.values()
        assert not a.intersects(b), "the two shards overlap"
        ids = [a.monitor_id for a in monitors.values()]
        assert len(set(ids)) == 2
        # every sensor of every simulated machine is watched by exactly one monitor
        for sim in of_command(compose, "simulate").values():
            machine = load_machine(sim.machine)
            for sensor in machine.sensors:
                key = zenoh.KeyExpr(keys.frames(machine.machine, sensor.id))
                owners = [
                    n
                    for n, e in exprs.items()
                    if e.includes(key) and monitors[n].machine == machine.machine
                ]
                assert len(owners) == 1, (machine.machine, sensor.id, owners)

    def test_each_monitor_logs_to_its_own_named_volume(self, compose):
        monitors = of_command(compose, "monitor")
        used = []
        for name, args in monitors.items():
            (mount,) = compose["services"][name]["volumes"]
            volume, target = mount.split(":")[:2]
            assert target == str(args.log_dir), name
            assert volume in compose["volumes"], name
            used.append(volume)
        assert len(set(used)) == len(used)

    def test_dataset_is_synthesized_once_before_the_replay(self, compose):
        (synth,) = of_command(compose, "synth").values()
        svc = compose["services"]["simulator-gearbox"]
        sim = parse(svc)
        assert sim.source == "dataset" and sim.dataset == synth.out
        assert svc["depends_on"]["synth"] == {"condition": "service_completed_successfully"}
        assert compose["services"]["synth"]["restart"] == "no"
        assert svc["restart"] == "on-failure"  # one replay, not one per restart
        (mount,) = svc["volumes"]
        assert mount.endswith(":ro") and str(synth.out).startswith(mount.split(":")[1])
        assert load_machine(synth.machine).machine == load_machine(sim.machine).machine

    def test_machines_exist(self, compose):
        for svc in clearmon_services(compose).values():
            machine = getattr(parse(svc), "machine", None)
            if machine is not None:
                load_machine(machine)  # a preset inside the image

    def test_clearmon_services_are_hardened(self, compose):
        for name, svc in clearmon_services(compose).items():
            assert svc["read_only"] is True and "/tmp" in svc["tmpfs"], name
            assert svc["cap_drop"] == ["ALL"], name
            assert "no-new-privileges:true" in svc["security_opt"], name
            assert svc["build"] == {"context": "..", "dockerfile": "docker/Dockerfile"}, name


# ---- Zenoh configuration files ------------------------------------------------------------------
def _get(cfg: zenoh.Config, key: str) -> Any:
    return json.loads(cfg.get_json(key))


class TestZenohConfigs:
    def test_router_config(self):
        cfg = zenoh.Config.from_file(str(DOCKER / "zenoh-router.json5"))
        assert _get(cfg, "mode") == "router"
        assert _get(cfg, "listen/endpoints") == ["tcp/0.0.0.0:7447"]
        assert _get(cfg, "scouting/multicast/enabled") is False
        assert _get(cfg, "scouting/gossip/enabled") is False

    def test_client_config_with_the_flags_of_the_compose_file(self):
        opts = TransportOptions(
            mode="client", connect=(ROUTER,), config_file=str(DOCKER / "zenoh-client.json5")
        )
        cfg = build_config(opts)
        assert _get(cfg, "mode") == "client"
        assert _get(cfg, "connect/endpoints") == [ROUTER]
        assert _get(cfg, "listen/endpoints") == []
        assert _get(cfg, "connect/timeout_ms") == -1  # wait for the router at start
        assert _get(cfg, "scouting/multicast/enabled") is False
        assert _get(cfg, "scouting/gossip/enabled") is False


# ---- Dockerfile and .dockerignore ---------------------------------------------------------------
def _instructions() -> list[tuple[str, str]]:
    text = DOCKERFILE.read_text().replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def _ignored(rel: str) -> bool:
    """Whether ``.dockerignore`` excludes the path (its patterns as used here: no ``!``)."""
    patterns = [
        p.strip()
        for p in (REPO / ".dockerignore").read_text().splitlines()
        if p.strip() and not p.startswith("#")
    ]
    assert not any(p.startswith("!") for p in patterns)
    parts = Path(rel).parts
    for p in patterns:
        p = p.rstrip("/")
        if p.startswith("**/"):
            if any(fnmatch.fnmatch(part, p[3:]) for part in parts):
                return True
        elif any(fnmatch.fnmatch("/".join(parts[: i + 1]), p) for i in range(len(parts))):
            return True
    return False


class TestDockerfile:
    def test_base_user_entrypoint(self):
        ins = _instructions()
        froms = [rest for word, rest in ins if word == "FROM"]
        args = dict(rest.split("=", 1) for word, rest in ins if word == "ARG" and "=" in rest)
        bases = {args.get(f.split()[0].strip("${}"), f.split()[0]) for f in froms}
        assert bases == {"python:3.11-slim-bookworm"}
        users = [rest for word, rest in ins if word == "USER"]
        assert users and users[-1].split(":")[0] not in {"root", "0"}
        assert [rest for word, rest in ins if word == "ENTRYPOINT"] == ['["clearmon"]']

    def test_copied_files_exist_and_are_in_the_context(self):
        copies = [rest.split() for word, rest in _instructions() if word == "COPY"]
        sources = [c[:-1] for c in copies if not c[0].startswith("--from")]
        for srcs in sources:
            for src in srcs:
                assert (REPO / src).exists(), src
                assert not _ignored(src), f"{src} is excluded by .dockerignore"
        assert ["docker/zenoh-client.json5", CLIENT_CONFIG_IN_IMAGE] in copies
        copied = {s for srcs in sources for s in srcs}
        assert set(PACKAGES) <= {s.rstrip("/").split("/")[0] for s in copied}

    def test_dockerignore_keeps_data_and_environments_out(self):
        for rel in (
            ".venv/bin/python",
            ".git/HEAD",
            "tests/test_deploy.py",
            "clearmon-data/x",
            "service/__pycache__/x.pyc",
            "a/b/run.mcap",
        ):
            assert _ignored(rel), rel

    def test_package_data_reaches_the_image(self):
        """The image installs a wheel: every non-Python file of a package must be package data."""
        meta = tomllib.loads((REPO / "pyproject.toml").read_text())
        data = meta["tool"]["setuptools"].get("package-data", {})
        missing = []
        for pkg in PACKAGES:
            for path in sorted((REPO / pkg).rglob("*")):
                rel = path.relative_to(REPO)
                if path.is_dir() or path.suffix in {".py", ".pyc"} or "__pycache__" in rel.parts:
                    continue
                owners = [p for p in data if Path(*p.split(".")) in rel.parents]
                ok = any(
                    fnmatch.fnmatch(str(rel.relative_to(Path(*o.split(".")))), g)
                    for o in owners
                    for g in data[o]
                )
                if not ok:
                    missing.append(str(rel))
        assert not missing, f"not in [tool.setuptools.package-data] of pyproject.toml: {missing}"


# ---- docker compose config (Compose v2), where installed ----------------------------------------
def _compose_v2() -> list[str]:
    if shutil.which("docker") is None:
        pytest.skip("docker CLI not installed")
    r = subprocess.run(["docker", "compose", "version"], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip("the docker compose plugin (Compose v2) is not installed")
    return ["docker", "compose", "-f", str(COMPOSE)]


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("CLEARMON_", "COMPOSE_"))}
    for k in ("SYNTH_RECORDS", "REPLAY_RATE"):
        env.pop(k, None)
    return {**env, **extra}


@pytest.mark.may_skip  # no Docker engine or compose plugin in CI
class TestComposeConfig:
    def test_config_validates_and_normalises(self, tmp_path):
        cmd = _compose_v2()
        r = subprocess.run(
            [*cmd, "config", "--format", "json"],
            capture_output=True,
            text=True,
            env=_env(CLEARMON_API_TOKEN="t0ken"),
            cwd=tmp_path,
            timeout=60,
        )
        assert r.returncode == 0, r.stderr
        cfg = json.loads(r.stdout)
        assert cfg["name"] == "clearmon-plant"
        services = cfg["services"]
        (port,) = services["api"]["ports"]
        assert port["host_ip"] == "127.0.0.1" and port["target"] == 8000
        assert port["published"] == "8000"
        assert services["api"]["environment"]["CLEARMON_API_TOKEN"] == "t0ken"
        assert "ports" not in services["router"]
        assert services["simulator-gearbox"]["depends_on"]["synth"]["condition"] == (
            "service_completed_successfully"
        )
        sim = services["simulator-gearbox"]["command"]
        assert sim[sim.index("--rate") + 1] == "60"  # the default of REPLAY_RATE
        assert services["router"]["volumes"][0]["source"] == str(DOCKER / "zenoh-router.json5")
        assert services["api"]["build"]["context"] == str(REPO)
        assert {v["name"] for v in cfg["volumes"].values()} == {
            "clearmon-plant_dataset",
            "clearmon-plant_mcap-gearbox",
            "clearmon-plant_mcap-spur",
        }

    def test_variables_are_interpolated(self, tmp_path):
        cmd = _compose_v2()
        env = _env(CLEARMON_API_TOKEN="x", CLEARMON_API_PORT="18080", REPLAY_RATE="max")
        r = subprocess.run(
            [*cmd, "config", "--format", "json"],
            capture_output=True,
            text=True,
            env=env,
            cwd=tmp_path,
            timeout=60,
        )
        assert r.returncode == 0, r.stderr
        services = json.loads(r.stdout)["services"]
        assert services["api"]["ports"][0]["published"] == "18080"
        sim = services["simulator-gearbox"]["command"]
        assert sim[sim.index("--rate") + 1] == "max"

    def test_token_is_required(self, tmp_path):
        cmd = _compose_v2()
        r = subprocess.run(
            [*cmd, "config", "-q"],
            capture_output=True,
            text=True,
            env=_env(),
            cwd=tmp_path,
            timeout=60,
        )
        assert r.returncode != 0
        assert "CLEARMON_API_TOKEN" in r.stderr
