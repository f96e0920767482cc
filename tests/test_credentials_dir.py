"""``clearmon deploy certs`` writes keys only into a directory that is the user's alone, through
temporary files created exclusively: a planted link is never followed, a directory others may
read or write (or a link to one) is refused with exit 2, naming the directory and the rule."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from clearmon.cli import main
from service.security.certs import CredentialsError, write_credentials


def mode(p: Path) -> int:
    return stat.S_IMODE(p.lstat().st_mode)


def certs(out: Path, *names: str) -> int:
    return main(["deploy", "certs", "--out", str(out), "--names", ",".join(names) or "sim-a"])


class TestTemporaryFiles:
    def test_a_planted_link_at_the_temporary_path_is_not_followed(self, tmp_path, capsys):
        creds = tmp_path / "creds"
        creds.mkdir(mode=0o700)
        victim = tmp_path / "victim.txt"
        victim.write_text("someone else's file\n")
        victim.chmod(0o644)
        for planted in ("ca.key.tmp", "sim-a.key.tmp", "sim-a.password.tmp"):
            (creds / planted).symlink_to(victim)
        assert certs(creds, "sim-a") == 0
        assert victim.read_text() == "someone else's file\n" and mode(victim) == 0o644
        for f in ("ca.key", "sim-a.key", "sim-a.password"):
            p = creds / f
            assert p.is_file() and not p.is_symlink() and mode(p) == 0o600, f
        assert b"PRIVATE KEY" in (creds / "sim-a.key").read_bytes()
        assert not list(creds.glob("*.tmp"))  # the links were removed, not their targets

    def test_a_planted_file_at_the_temporary_path_is_replaced(self, tmp_path):
        creds = tmp_path / "creds"
        creds.mkdir(mode=0o700)
        (creds / "sim-a.key.tmp").write_text("stale\n")
        (creds / "sim-a.key.tmp").chmod(0o666)
        write_credentials(creds, ["sim-a"])
        assert mode(creds / "sim-a.key") == 0o600 and not (creds / "sim-a.key.tmp").exists()


class TestDirectory:
    def test_a_fresh_directory_is_created_0700(self, tmp_path):
        old = os.umask(0)  # even without a umask to help
        try:
            assert certs(tmp_path / "a" / "creds", "sim-a") == 0
        finally:
            os.umask(old)
        assert mode(tmp_path / "a" / "creds") == 0o700
        assert mode(tmp_path / "a" / "creds" / "sim-a.key") == 0o600

    @pytest.mark.parametrize("perm", [0o777, 0o755, 0o750, 0o701])
    def test_a_directory_others_may_reach_is_refused(self, tmp_path, capsys, perm):
        creds = tmp_path / "shared"
        creds.mkdir()
        creds.chmod(perm)
        assert certs(creds, "sim-a") == 2
        err = capsys.readouterr().err
        assert f"{creds}: has mode {perm:04o}: group or others may read or write it" in err
        assert "must be a directory of yours with mode 0700" in err
        assert list(creds.iterdir()) == []  # nothing written

    def test_a_link_to_a_directory_is_refused(self, tmp_path, capsys):
        real = tmp_path / "real"
        real.mkdir(mode=0o700)
        link = tmp_path / "creds"
        link.symlink_to(real)
        assert certs(link, "sim-a") == 2
        assert f"{link}: is a symbolic link: refused" in capsys.readouterr().err
        assert list(real.iterdir()) == []
        with pytest.raises(CredentialsError, match="symbolic link"):
            write_credentials(link, ["sim-a"])

    def test_an_existing_0700_directory_is_reused(self, tmp_path):
        creds = tmp_path / "creds"
        first = write_credentials(creds, ["sim-a"])["sim-a"]
        password = first.read_password()
        again = write_credentials(creds, ["sim-a"])["sim-a"]
        assert again.read_password() == password and mode(creds) == 0o700
