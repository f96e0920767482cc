"""``service.security`` and ``clearmon deploy``: certificates, identities, ACL and configs.

Fast tests, no network beyond loopback listeners: the certificates chain to the CA with
the names and usages TLS needs; files holding secrets are private; the identities file is
validated with messages that name the rule; the access control has exactly the grants of
each role; the configs ``clearmon deploy config`` writes are accepted by Zenoh itself (a
listener's access control is checked when a session opens, so one is opened).
"""

from __future__ import annotations

import copy
import ipaddress
import json
import stat
import time
from pathlib import Path

import pytest
import zenoh
from _util import free_port, wait_for
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from clearmon.cli import main
from service.security.acl import access_control, grants
from service.security.certs import (
    CredentialsError,
    identity_files,
    load_ca,
    write_credentials,
)
from service.security.identities import (
    IdentitiesError,
    identities_to_toml,
    load_identities,
    make_identity,
)
from service.security.zenoh_config import (
    ConfigError,
    ProcessSpec,
    write_zenoh_config,
    zenoh_config,
)

PLANT = (
    make_identity("sim-a", "sensor", "rig-a", ["acc1", "acc2"]),
    make_identity("sim-b", "sensor", "rig-b"),
    make_identity("mon-a", "monitor", "rig-a"),
    make_identity("api", "api"),
)


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def read_config(path: Path) -> dict:
    return json.loads("\n".join(ln for ln in path.read_text().splitlines() if ln[:2] != "//"))


@pytest.fixture
def creds(tmp_path: Path) -> Path:
    d = tmp_path / "creds"
    write_credentials(d, [i.name for i in PLANT] + ["router"])
    return d


class TestCertificates:
    def test_chain_names_and_usages(self, creds: Path) -> None:
        ca_key, ca = load_ca(creds)
        f = identity_files(creds, "sim-a")
        cert = x509.load_pem_x509_certificate(f.certificate.read_bytes())
        cert.verify_directly_issued_by(ca)  # raises if not signed by the CA
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "sim-a"
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        assert san.get_values_for_type(x509.DNSName) == ["localhost"]
        assert san.get_values_for_type(x509.IPAddress) == [ipaddress.ip_address("127.0.0.1")]
        eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert set(eku) == {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH}
        assert cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca is False
        assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca is True
        assert ca_key.public_key() == ca.public_key()

    def test_secrets_are_private(self, creds: Path) -> None:
        assert mode(creds) == 0o700
        assert mode(creds / "ca.key") == 0o600
        for name in ("sim-a", "router"):
            f = identity_files(creds, name)
            assert mode(f.key) == 0o600 and mode(f.password) == 0o600
            assert mode(f.certificate) == 0o644
            assert len(f.read_password()) == 32
        pw = {identity_files(creds, i.name).read_password() for i in PLANT}
        assert len(pw) == len(PLANT)  # one password each

    def test_reissue_keeps_ca_and_password_and_replaces_the_certificate(self, creds: Path):
        f = identity_files(creds, "sim-a")
        ca_before, pw_before = (creds / "ca.pem").read_bytes(), f.read_password()
        cert_before = f.certificate.read_bytes()
        write_credentials(creds, ["sim-a"], ["gw.plant.local", "10.0.0.7"])
        assert (creds / "ca.pem").read_bytes() == ca_before
        assert f.read_password() == pw_before
        assert f.certificate.read_bytes() != cert_before
        cert = x509.load_pem_x509_certificate(f.certificate.read_bytes())
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        assert san.get_values_for_type(x509.DNSName) == ["gw.plant.local"]
        assert san.get_values_for_type(x509.IPAddress) == [ipaddress.ip_address("10.0.0.7")]

    @pytest.mark.parametrize(
        ("names", "hosts", "match"),
        [
            ([], ["localhost"], "at least one identity"),
            (["a", "a"], ["localhost"], "duplicate"),
            (["bad name"], ["localhost"], "must be 1-64 characters"),
            (["../x"], ["localhost"], "must be 1-64 characters"),
            (["a"], ["no spaces here"], "neither an IP address nor a DNS name"),
        ],
    )
    def test_errors(self, tmp_path: Path, names, hosts, match) -> None:
        with pytest.raises(CredentialsError, match=match):
            write_credentials(tmp_path / "c", names, hosts)
        assert not (tmp_path / "c").exists()  # nothing written


class TestIdentities:
    def test_round_trip(self, tmp_path: Path) -> None:
        f = tmp_path / "plant.toml"
        f.write_text(identities_to_toml(PLANT))
        assert tuple(load_identities(f)) == PLANT

    @pytest.mark.parametrize(
        ("text", "match"),
        [
            ('[[identity]]\nname = "s"\nrole = "sensor"\n', "a sensor identity needs a machine"),
            (
                '[[identity]]\nname = "a"\nrole = "api"\nmachine = "m"\n',
                "covers every machine",
            ),
            ('[[identity]]\nname = "a"\nrole = "boss"\n', "identity 'a': role"),
            ('[[identity]]\nname = "a"\nrole = "api"\npasword = "x"\n', "pasword"),
            (
                '[[identity]]\nname = "m"\nrole = "monitor"\nmachine = "m"\nsensors = ["a"]\n',
                "only a sensor identity has 'sensors'",
            ),
            ('[[identity]]\nname = "a"\nrole = "api"\n' * 2, "listed twice"),
            ("[users]\n", "unknown top-level keys"),
            ("", "no \\[\\[identity\\]\\] table"),
            ("[[identity]\n", "plant.toml"),
        ],
    )
    def test_errors_name_the_rule(self, tmp_path: Path, text: str, match: str) -> None:
        f = tmp_path / "plant.toml"
        f.write_text(text)
        with pytest.raises(IdentitiesError, match=match):
            load_identities(f)


class TestAccessControl:
    def test_sensor_may_put_its_own_frames_only(self) -> None:
        assert grants(PLANT[0]) == [
            ("ingress", ("put",), ("clearmon/rig-a/acc1/frames", "clearmon/rig-a/acc2/frames")),
            ("egress", ("declare_subscriber",), ("clearmon/rig-a/*/frames",)),
        ]
        assert grants(PLANT[1])[0] == ("ingress", ("put",), ("clearmon/rig-b/*/frames",))

    def test_monitor_publishes_only_its_machine_and_id(self) -> None:
        puts = [kes for flow, msgs, kes in grants(PLANT[2]) if flow == "ingress" and "put" in msgs]
        assert puts == [("clearmon/rig-a/*/indicators", "clearmon/rig-a/@status/mon-a")]
        ingress = {m for flow, msgs, _ in grants(PLANT[2]) if flow == "ingress" for m in msgs}
        assert ingress == {
            "declare_subscriber",
            "put",
            "declare_queryable",
            "reply",
            "liveliness_token",
        }

    def test_api_never_sends_data(self) -> None:
        ingress = {m for flow, msgs, _ in grants(PLANT[3]) if flow == "ingress" for m in msgs}
        assert ingress == {
            "declare_subscriber",
            "query",
            "declare_liveliness_subscriber",
            "liveliness_query",
        }

    def test_block(self) -> None:
        acl = access_control(PLANT, mtls=True)
        assert acl["enabled"] is True and acl["default_permission"] == "deny"
        assert {s["id"]: s for s in acl["subjects"]}["sim-a"] == {
            "id": "sim-a",
            "usernames": ["sim-a"],
            "cert_common_names": ["sim-a"],
            "link_protocols": ["tls"],
        }
        assert all(r["permission"] == "allow" for r in acl["rules"])
        assert len({r["id"] for r in acl["rules"]}) == len(acl["rules"])
        assert "cert_common_names" not in access_control(PLANT, mtls=False)["subjects"][0]
        with pytest.raises(ValueError, match="at least one identity"):
            access_control((), mtls=True)


class TestZenohConfig:
    def test_client_config(self, creds: Path) -> None:
        cfg = zenoh_config(ProcessSpec("sensor", "sim-a", creds, machine="rig-a"))
        assert cfg["mode"] == "client"
        assert cfg["connect"]["endpoints"] == ["tls/127.0.0.1:7447"]
        assert cfg["connect"]["timeout_ms"] == -1 and cfg["listen"]["endpoints"] == []
        assert cfg["scouting"]["multicast"]["enabled"] is False
        assert cfg["scouting"]["gossip"]["enabled"] is False
        tls = cfg["transport"]["link"]["tls"]
        assert tls["root_ca_certificate"] == str((creds / "ca.pem").resolve())
        assert tls["enable_mtls"] is True and tls["verify_name_on_connect"] is True
        assert tls["connect_certificate"] == str((creds / "sim-a.pem").resolve())
        usr = cfg["transport"]["auth"]["usrpwd"]
        assert usr == {"user": "sim-a", "password": (creds / "sim-a.password").read_text().strip()}
        assert "access_control" not in cfg
        zenoh.Config.from_json5(json.dumps(cfg))  # Zenoh accepts it

    def test_paths_as_mounted(self, creds: Path) -> None:
        cfg = zenoh_config(
            ProcessSpec("api", "api", creds, credentials_as="/etc/clearmon/tls", mtls=False)
        )
        tls = cfg["transport"]["link"]["tls"]
        assert tls == {
            "root_ca_certificate": "/etc/clearmon/tls/ca.pem",
            "enable_mtls": False,
            "verify_name_on_connect": True,
            "close_link_on_expiration": True,
        }

    @pytest.mark.parametrize(
        ("spec", "match"),
        [
            (
                dict(role="sensor", name="sim-a", machine="m", connect=("tcp/10.0.0.1:7447",)),
                "is not TLS",
            ),
            (dict(role="router", name="router"), "give the identities"),
            (dict(role="api", name="api", identities=PLANT), "does not listen"),
            (dict(role="sensor", name="sim-a"), "needs a machine"),
            (dict(role="api", name="nobody"), "nobody.pem missing"),
        ],
    )
    def test_errors(self, creds: Path, spec: dict, match: str) -> None:
        with pytest.raises((ConfigError, CredentialsError), match=match):
            zenoh_config(ProcessSpec(credentials=creds, **spec))

    def test_listener_opens_with_its_access_control(self, creds: Path) -> None:
        """Zenoh validates the ACL when the session opens: the listener must open."""
        ep = f"tls/127.0.0.1:{free_port()}"
        cfg = zenoh_config(ProcessSpec("router", "router", creds, listen=(ep,), identities=PLANT))
        assert cfg["mode"] == "router"
        assert cfg["transport"]["auth"]["usrpwd"]["dictionary_file"].endswith("router.users")
        # the dictionary is written by write_zenoh_config; a session needs it on disk
        (creds / "router.users").write_text(
            "".join(f"{i.name}:{identity_files(creds, i.name).read_password()}\n" for i in PLANT)
        )
        s = zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))
        s.close()


class TestCommand:
    def test_certs_then_configs(self, tmp_path: Path, capsys) -> None:
        d = tmp_path / "creds"
        assert main(["deploy", "certs", "--out", str(d), "--names", "router,sim-a,api"]) == 0
        plant = tmp_path / "plant.toml"
        plant.write_text(identities_to_toml([PLANT[0], PLANT[3]]))
        ep = f"tls/127.0.0.1:{free_port()}"
        out = tmp_path / "router.json5"
        argv = ["deploy", "config", "--role", "router", "--name", "router", "--certs", str(d)]
        assert main([*argv, "--listen", ep, "--users", str(plant), "--out", str(out)]) == 0
        assert mode(out) == 0o600 and mode(d / "router.users") == 0o600
        lines = (d / "router.users").read_text().splitlines()
        assert [ln.split(":")[0] for ln in lines] == ["sim-a", "api"]
        assert lines[0].split(":", 1)[1] == (d / "sim-a.password").read_text().strip()
        cfg = read_config(out)
        assert [s["id"] for s in cfg["access_control"]["subjects"]] == ["sim-a", "api"]
        assert out.read_text().startswith("// Zenoh config of router 'router'")
        s = zenoh.open(zenoh.Config.from_file(str(out)))
        s.close()
        sim = tmp_path / "sim.json5"
        argv = ["deploy", "config", "--role", "sensor", "--name", "sim-a", "--certs", str(d)]
        flags = ["--machine", "rig-a", "--sensors", "acc1,acc2", "--connect", ep]
        assert main([*argv, *flags, "--out", str(sim)]) == 0
        assert read_config(sim)["connect"]["endpoints"] == [ep]
        zenoh.Config.from_file(str(sim))

    def test_refusals_exit_2(self, tmp_path: Path, capsys) -> None:
        d = tmp_path / "creds"
        assert main(["deploy", "certs", "--out", str(d), "--names", "bad name"]) == 2
        assert "must be 1-64 characters" in capsys.readouterr().err
        assert main(["deploy", "certs", "--out", str(d), "--names", "api"]) == 0
        argv = ["deploy", "config", "--role", "api", "--name", "api", "--certs", str(d)]
        out = str(tmp_path / "api.json5")
        assert main([*argv, "--connect", "tcp/127.0.0.1:7447", "--out", out]) == 2
        assert "is not TLS" in capsys.readouterr().err
        assert not Path(out).exists()


class TestBench:
    @pytest.mark.parametrize("link", ["tcp-noshm", "tls"])
    def test_ingest_over_each_link_delivers_every_frame(self, link: str) -> None:
        """``bench_transport``'s secured link (and its TCP baseline) carries every frame."""
        import sys

        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the bench/ package
        from bench.bench_transport import monitor_ingest

        r = monitor_ingest(2, 1.0, indicators=False, link=link)
        assert r["link"] == link and r["frames"] == 20 and not r["dropped"], r
        assert r["frames_per_s"] > 0


def test_server_side_tls_only_still_authenticates_and_filters(creds: Path) -> None:
    """``--no-mtls``: clients show no certificate, but a password is still required and the
    access control (matching user names only) still drops a sensor's foreign frames."""
    ep = f"tls/127.0.0.1:{free_port()}"
    spec = ProcessSpec("router", "router", creds, listen=(ep,), identities=PLANT, mtls=False)
    write_zenoh_config(spec, creds.parent / "router.json5")
    lis_cfg = read_config(creds.parent / "router.json5")
    assert "cert_common_names" not in lis_cfg["access_control"]["subjects"][0]
    got: list[str] = []
    listener = zenoh.open(zenoh.Config.from_json5(json.dumps(lis_cfg)))
    try:
        listener.declare_subscriber("clearmon/**", lambda s: got.append(str(s.key_expr)))
        sim = zenoh_config(
            ProcessSpec("sensor", "sim-a", creds, machine="rig-a", connect=(ep,), mtls=False)
        )
        assert "connect_certificate" not in sim["transport"]["link"]["tls"]
        bad = copy.deepcopy(sim)
        bad["transport"]["auth"]["usrpwd"]["password"] = "guess"
        bad["connect"]["timeout_ms"] = 1000
        with pytest.raises(zenoh.ZError):
            zenoh.open(zenoh.Config.from_json5(json.dumps(bad)))
        s = zenoh.open(zenoh.Config.from_json5(json.dumps(sim)))
        try:
            for key in ("clearmon/rig-b/acc1/frames", "clearmon/rig-a/acc1/frames"):
                s.put(key, b"x")
            assert wait_for(lambda: got, 5.0)
            time.sleep(0.3)
        finally:
            s.close()
        assert got == ["clearmon/rig-a/acc1/frames"]
    finally:
        listener.close()
